"""The headline comparison, from stored results: pure functions, then markdown.

"At episode 1000" is defined as: APC after the last batch (episodes 901-1000 folded in), and the
reward per episode as the mean return of the last `last` episodes (901-1000) of each run.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from replication.stats import percent_increase, probability_of_improvement

__all__ = ["PAPER_CARTPOLE", "final_values", "headline", "headline_markdown"]

PAPER_CARTPOLE = {"apc": 19.5, "reward": 42.3}
"""The paper's reported increases (coverage vs original) at episode 1000, in percent."""


def final_values(episodes: pd.DataFrame, coverage: pd.DataFrame, mode: str,
                 cell_size: float, last: int = 100) -> pd.DataFrame:
    """Per seed: the final APC (`mode`, `cell_size`) and the mean return of the last `last`
    episodes. Columns seed, apc, reward."""
    top = episodes["episode"].max()
    reward = episodes[episodes["episode"] > top - last].groupby("seed")["return"].mean()
    cov = coverage[(coverage["mode"] == mode) & np.isclose(coverage["cell_size"], cell_size)]
    final = cov[cov["episode"] == cov["episode"].max()].set_index("seed")["apc"]
    out = pd.DataFrame({"apc": final, "reward": reward}).dropna()
    return out.rename_axis("seed").reset_index()


def headline(finals: dict[str, pd.DataFrame], control: str = "baseline") -> list[dict[str, Any]]:
    """Increase of APC and reward of every method over `control`, in percent, with bootstrap
    intervals and the probability of improvement. `finals`: method -> `final_values` frame."""
    rows = []
    base = finals[control]
    for method, frame in finals.items():
        if method == control:
            continue
        for metric in ("apc", "reward"):
            inc = percent_increase(frame[metric].to_numpy(), base[metric].to_numpy())
            rows.append({
                "method": method, "metric": metric, **inc,
                "treatment_mean": float(frame[metric].mean()),
                "control_mean": float(base[metric].mean()),
                "probability_of_improvement": probability_of_improvement(
                    frame[metric].to_numpy(), base[metric].to_numpy()),
            })
    return rows


def headline_markdown(tables: dict[str, list[dict[str, Any]]], paper: dict[str, float],
                      note: str) -> str:
    """A markdown table of `headline` rows per embedding mode, with the paper's numbers."""
    lines = ["| comparison | metric | APC mode | ours: increase [95 % CI] | P(improvement) | "
             "means (method / baseline) | runs | paper |", "|---|---|---|---|---|---|---|---|"]
    for position, (mode, rows) in enumerate(tables.items()):
        for r in rows:
            if r["metric"] == "reward" and position > 0:
                continue  # the reward does not depend on the APC mode: listed once
            metric = "APC" if r["metric"] == "apc" else "reward per episode"
            paper_value = f"+{paper[r['metric']]:.1f} %" if r["method"] == "coverage" else "—"
            mode_cell = mode if r["metric"] == "apc" else "—"
            lines.append(
                f"| {r['method']} vs baseline | {metric} | {mode_cell} | "
                f"{r['estimate']:+.1f} % [{r['low']:+.1f}, {r['high']:+.1f}] | "
                f"{r['probability_of_improvement']:.2f} | "
                f"{r['treatment_mean']:.4g} / {r['control_mean']:.4g} | "
                f"{r['n_treatment']} / {r['n_control']} | {paper_value} |")
    return "\n".join(lines) + "\n\n" + note + "\n"
