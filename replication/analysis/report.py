"""The headline comparison, from stored results: pure functions (its markdown and verdicts:
`replication.analysis.render`), and `publish_headline`, which writes both.

"At episode 1000" is defined as: APC after the last batch (episodes 901-1000 folded in), and the
reward per episode as the mean return of the last `last` episodes (901-1000) of each run.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from replication.coverage import MODES
from replication.analysis.render import headline_markdown
from replication.analysis.stats import mean_band, paired_effect, paired_percent_increase

__all__ = ["PAPER_CARTPOLE", "HEADLINE_COMPARISONS", "last_returns", "final_values", "headline",
           "headline_tables", "sensitivity_table", "reference_tables", "outside_table",
           "flag_outside", "fit_size_table", "publish_headline", "start_drift", "heldout_summary"]

PAPER_CARTPOLE = {"apc": 19.5, "reward": 42.3}
"""The paper's reported increases of coverage maximization over the original method on CartPole
at episode 1000, in percent (its abstract and Figure 3): the numbers every table compares with,
never ours."""


def last_returns(episodes: pd.DataFrame, last: int) -> pd.Series:
    """Per seed, the mean return of its last `last` episodes (seed -> return)."""
    ordered = episodes.sort_values(["seed", "episode"], kind="stable")
    return ordered.groupby("seed")["return"].agg(lambda r: r.iloc[-last:].mean())


def final_values(episodes: pd.DataFrame, coverage: pd.DataFrame, mode: str,
                 cell_size: float, last: int = 100) -> pd.DataFrame:
    """Per seed: the final APC (`mode`, `cell_size`: its last batch) and the mean return of its
    last `last` episodes. Columns seed, apc, reward; a run whose APC is undefined (no batch was
    large enough to embed) has NaN there, and the comparisons leave it out of that metric's pairs
    (`LEFT_OUT_WHY`)."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}: choose one of {MODES}")
    reward = last_returns(episodes, last)
    cov = coverage[(coverage["mode"] == mode) & np.isclose(coverage["cell_size"], cell_size)]
    # each run's last batch (step-budget runs end at different episodes)
    final = cov.sort_values(["seed", "episode"], kind="stable").groupby("seed")["apc"].agg(
        lambda a: a.iloc[-1])
    out = pd.DataFrame({"apc": final, "reward": reward}).dropna(how="all")
    return out.rename_axis("seed").reset_index()


HEADLINE_COMPARISONS = (("coverage", "baseline"), ("uniform", "baseline"), ("dessca", "baseline"),
               ("coverage", "uniform"), ("coverage", "dessca"))
"""(treatment, control) pairs of the headline: coverage vs uniform separates "the RRT helps" from
"any spread of starts helps"; coverage vs dessca compares it with the peer method."""


def headline(finals: dict[str, pd.DataFrame],
             comparisons: tuple = HEADLINE_COMPARISONS) -> list[dict[str, Any]]:
    """Increase of APC and reward of each (treatment, control) pair of `comparisons` present in
    `finals` (method -> `final_values` frame), in percent, paired by seed on the seeds both
    measured (`replication.analysis.stats.paired_effect`: a paired bootstrap from 10 pairs, the pairs'
    range below, no number without a pair), with the paired probability of improvement."""
    rows = []
    for method, control in comparisons:
        if method not in finals or control not in finals:
            continue
        t_frame, c_frame = finals[method].set_index("seed"), finals[control].set_index("seed")
        for metric in ("apc", "reward"):
            rows.append({"method": method, "control": control, "metric": metric,
                         **paired_effect(t_frame[metric], c_frame[metric])})
    return rows


def headline_tables(runs: dict, modes: tuple[str, ...], cell_size: float,
                    last: int) -> dict[str, list[dict]]:
    """`headline` rows per APC mode; `runs`: method -> `replication.experiment.results.RunTables`."""
    return {mode: headline({m: final_values(t.episodes, t.coverage, mode, cell_size, last=last)
                            for m, t in runs.items()}) for mode in modes}


def sensitivity_table(runs: dict, cell_sizes: list[float], last: int) -> list[dict]:
    """The APC increase over the baseline (reference mode) at each cell size."""
    rows = []
    for size in cell_sizes:
        for r in headline_tables(runs, ("reference",), size, last)["reference"]:
            if r["metric"] == "apc" and r["control"] == "baseline" and r["interval"] != "none":
                rows.append({"cell size": float(size), "method": r["method"],
                             "APC increase %": r["estimate"], "low": r["low"], "high": r["high"]})
    return rows


def flag_outside(tables: dict[str, list[dict]], outside: list[dict]) -> dict[str, list[dict]]:
    """`tables` (`reference_tables` output) with ``outside`` added to each reference-mode APC
    row: the larger mean share outside the map of the two compared methods (`outside_table`)."""
    share = {(r["reference"], r["method"]): r["mean share outside"] for r in outside}
    out = {}
    for label, rows in tables.items():
        reference = label.removeprefix("reference, ").removesuffix(" map")
        out[label] = [{**r, "outside": max(share.get((reference, r["method"]), 0.0),
                                           share.get((reference, r["control"]), 0.0))}
                      if r["metric"] == "apc" and label.startswith("reference") else r
                      for r in rows]
    return out


def publish_headline(rows: dict[str, list[dict]], note: str, name: str, summaries: Path,
                     figures_dir: Path, provenance: dict, paper: dict[str, float] | None = None,
                     **extra: Any) -> str:
    """Write a headline (`reference_tables` rows per APC mode) where the pipeline reads it:
    ``summaries/headline.json`` (with `provenance` and `extra`), ``figures/<name>_headline.md``
    and ``figures/<name>_headline.json`` (the rows, their definition and the machine that
    computed them, which the reproduction report compares); return the markdown."""
    from replication.experiment.codepaths import machine
    from replication.experiment.provenance import atomic_write, write_json

    markdown = headline_markdown(rows, note, paper=paper)
    write_json(summaries / "headline.json", {**provenance, "rows": rows, "definition": note,
                                              **({"paper": paper} if paper else {}), **extra})
    atomic_write(figures_dir / f"{name}_headline.md",
                 lambda tmp: Path(tmp).write_text(markdown))
    write_json(figures_dir / f"{name}_headline.json",
               {"rows": rows, "definition": note, "machine": machine()})
    return markdown


def reference_tables(runs: dict[str, dict], cell_size: float, last: int) -> dict[str, list[dict]]:
    """Headline rows of reference mode under each reference map, then of per-batch mode (which
    uses no map) once. `runs`: reference name -> method -> `RunTables` measured under it."""
    out = {}
    for name, by_method in runs.items():
        rows = headline_tables(by_method, ("reference",), cell_size, last)["reference"]
        out[f"reference, {name} map"] = rows
    for by_method in runs.values():
        if all((t.coverage["mode"] == "per-batch").any() for t in by_method.values()):
            out["per-batch"] = headline_tables(by_method, ("per-batch",), cell_size, last)["per-batch"]
            break
    return out


def outside_table(runs: dict[str, dict]) -> list[dict]:
    """Per reference map and method: the mean share of stored states that lie outside the
    reference cloud (`ReferenceMap.outside_share`), over batches and seeds, with its maximum."""
    rows = []
    for name, by_method in runs.items():
        for method, tables in by_method.items():
            cov = tables.coverage
            share = cov.loc[cov["mode"] == "reference"].drop_duplicates(["seed", "episode"])
            rows.append({"reference": name, "method": method,
                         "mean share outside": float(share["outside"].mean()),
                         "max share outside": float(share["outside"].max())})
    return rows


def fit_size_table(frame: pd.DataFrame, control: str = "baseline") -> list[dict]:
    """Per fit size: the per-batch APC increase of every method over `control`, paired by seed,
    on each run's mean over its t-SNE seed variants; ``fit_noise`` is the mean absolute
    difference between a run's t-SNE variants (APC units), ``seconds_per_fit`` the mean cost."""
    rows = []
    for size, part in frame.groupby("fit_states", sort=True):
        per_run = part.groupby(["method", "seed"])["apc"].mean().unstack("method")
        noise = part.groupby(["method", "seed"])["apc"].agg(lambda a: a.max() - a.min()).mean()
        for method in [m for m in per_run.columns if m != control]:
            inc = paired_percent_increase(per_run[method].to_numpy(), per_run[control].to_numpy())
            rows.append({"fit states": int(size), "method": method, "control": control,
                         **inc, "fit_noise": float(noise),
                         "seconds_per_fit": float(part["seconds_per_fit"].mean())})
    return rows


def start_drift(episodes_by_method: dict[str, pd.DataFrame], names: tuple[str, ...],
                fraction: float = 0.2, angles: tuple[str, ...] = (), short: int = 5) -> list[dict]:
    """Where each method's starts drifted, and what that did to its episodes: per method, the
    mean over runs of the episodes a run finished, the mean episode length over its first and
    last `fraction` of episodes, the share of its last `fraction` that lasted at most `short`
    steps, and the mean start of each of `names` over the last `fraction` (for the components in
    `angles`, the mean absolute start: a mean angle near 0 can come from starts near +-pi).
    Answers: do a method's "best" starts make its episodes trivial, so that it makes many more
    of them in the same env steps?"""
    if not 0 < fraction <= 0.5:
        raise ValueError(f"fraction must lie in (0, 0.5], got {fraction}")
    if set(angles) - set(names):
        raise ValueError(f"angles {sorted(set(angles) - set(names))} are not among {names}")
    share, rows = f"{fraction:.0%}", []
    for method, episodes in episodes_by_method.items():
        per_seed = []
        for _, run in episodes.sort_values(["seed", "episode"]).groupby("seed", sort=True):
            n = max(1, int(len(run) * fraction))
            last = run.iloc[-n:]
            starts = [(last[f"start_{c}"].abs() if c in angles else last[f"start_{c}"]).mean()
                      for c in names]
            per_seed.append([len(run), run["length"].iloc[:n].mean(), last["length"].mean(),
                             (last["length"] <= short).mean(), *starts])
        means = np.mean(np.array(per_seed, dtype=np.float64), axis=0)
        rows.append({"method": method, "runs": len(per_seed), "episodes per run": float(means[0]),
                     f"length, first {share}": float(means[1]),
                     f"length, last {share}": float(means[2]),
                     f"share <= {short} steps, last {share}": float(means[3]),
                     **{(f"abs start {c}" if c in angles else f"start {c}") + f", last {share}":
                        float(v) for c, v in zip(names, means[4:])}})
    return rows


def heldout_summary(evaluations: dict[str, pd.DataFrame]) -> list[dict]:
    """Per method and kind of start: the mean greedy return over seeds (each seed's mean over its
    starts) with a 95 % percentile-bootstrap interval over seeds."""
    rows = []
    for method, ev in evaluations.items():
        for kind in ("default", "grid"):
            per_seed = ev[ev["kind"] == kind].groupby("seed")["return"].mean().to_numpy()
            band = mean_band(per_seed[:, None])
            rows.append({"method": method, "starts": kind, "mean return": float(band["mean"][0]),
                         "95 % CI low": float(band["low"][0]),
                         "95 % CI high": float(band["high"][0]), "runs": len(per_seed)})
    return rows
