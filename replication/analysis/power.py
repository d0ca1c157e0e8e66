"""Power of the second protocol, written before its runs from the first study's per-seed values.

For each endpoint and comparison of `replication.protocol2`: the smallest true effect a
two-sided paired test at n seeds detects with probability 0.8 at the strictest Holm level of
its family (alpha / m, the level the smallest p must pass), from the sd of the per-seed
differences of the first study's closest endpoint (``figures/verdict_per_seed.csv``). The first
study used the classic DQN and counted every state; so these are planning numbers, and the table
says which first-study endpoint stands in for each (`replication.analysis.render.power_markdown`).
"""

from __future__ import annotations

import pandas as pd

from replication.analysis import stats
from replication.protocol2 import ALPHA, COMPARISONS, ENDPOINTS, FAMILIES

__all__ = ["ANALOGUE", "POWER", "power_rows"]

ANALOGUE = {"agent_lattice": "lattice", "agent_apc": "apc_per_batch", "reward": "reward",
            "greedy_best": "greedy_best", "greedy_final": "greedy_best"}
"""The first study's per-seed column whose variance stands in for each new endpoint."""

POWER = 0.8
"""The probability of detecting the effect that the table gives."""


def power_rows(first_study: pd.DataFrame, n: int) -> list[dict]:
    """One row per endpoint and comparison: the first study's stand-in, its control mean, the
    sd of its paired differences, and the minimum detectable effect at `n` seeds (in the
    endpoint's unit and in percent of the control mean). `first_study`: the first study's
    per-seed evidence (columns method, seed and the endpoints)."""
    family_size = {f: sum(e.claim == f for e in ENDPOINTS) * len(COMPARISONS) for f in FAMILIES}
    rows = []
    for e in ENDPOINTS:
        column = ANALOGUE[e.key]
        alpha = ALPHA / family_size[e.claim]
        for treatment, control in COMPARISONS:
            t, c = (first_study[first_study["method"] == m].set_index("seed")[column]
                    for m in (treatment, control))
            difference = (t - c.reindex(t.index)).dropna()
            sd = float(difference.std(ddof=1))
            mde = stats.minimum_detectable_effect(sd, n, alpha, POWER)
            rows.append({"endpoint": e.key, "comparison": f"{treatment} vs {control}",
                         "stand-in": column, "control mean": float(c.mean()),
                         "sd of differences": sd, "alpha": alpha, "seeds": n,
                         "detectable": mde, "detectable %": 100 * mde / abs(float(c.mean()))})
    return rows
