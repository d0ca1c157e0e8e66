"""The experiment engine: config -> plan -> train -> measure -> store.

`config` says what is trained and measured; `engine.run_sweep` plans what is missing, trains it
(`lockstep`), measures APC (`measure`) and merges it into the store (`store`), with provenance
(`provenance`: hashes, code fingerprints, atomic writes), folders (`paths`), the pinned numerical
code paths (`codepaths`) and the held-out evaluation of trained agents (`evaluation`).
"""
