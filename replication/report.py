"""The headline comparison, from stored results: pure functions, then markdown.

"At episode 1000" is defined as: APC after the last batch (episodes 901-1000 folded in), and the
reward per episode as the mean return of the last `last` episodes (901-1000) of each run.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from replication.coverage import MODES
from replication.stats import percent_increase, probability_of_improvement

__all__ = ["PAPER_CARTPOLE", "final_values", "headline", "headline_tables", "headline_markdown",
           "sensitivity_table", "compare_headlines", "reproduction_markdown"]

PAPER_CARTPOLE = {"apc": 19.5, "reward": 42.3}
"""The paper's reported increases (coverage vs original) at episode 1000, in percent."""


def final_values(episodes: pd.DataFrame, coverage: pd.DataFrame, mode: str,
                 cell_size: float, last: int = 100) -> pd.DataFrame:
    """Per seed: the final APC (`mode`, `cell_size`) and the mean return of the last `last`
    episodes. Columns seed, apc, reward. A run whose APC is undefined (no batch was large enough
    to embed) is left out."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}: choose one of {MODES}")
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


def headline_tables(runs: dict, modes: tuple[str, ...], cell_size: float,
                    last: int) -> dict[str, list[dict]]:
    """`headline` rows per APC mode; `runs`: method -> `replication.engine.RunTables`."""
    return {mode: headline({m: final_values(t.episodes, t.coverage, mode, cell_size, last=last)
                            for m, t in runs.items()}) for mode in modes}


def sensitivity_table(runs: dict, cell_sizes: list[float], last: int) -> list[dict]:
    """The APC increase over the baseline (reference mode) at each cell size."""
    rows = []
    for size in cell_sizes:
        for r in headline_tables(runs, ("reference",), size, last)["reference"]:
            if r["metric"] == "apc":
                rows.append({"cell size": float(size), "method": r["method"],
                             "APC increase %": r["estimate"], "low": r["low"], "high": r["high"]})
    return rows


def headline_markdown(tables: dict[str, list[dict[str, Any]]], note: str,
                      paper: dict[str, float] | None = None) -> str:
    """A markdown table of `headline` rows per embedding mode; a column with the paper's
    numbers (coverage rows) only when `paper` is given."""
    header = ["comparison", "metric", "APC mode", "ours: increase [95 % CI]", "P(improvement)",
              "means (method / baseline)", "runs"] + (["paper"] if paper else [])
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for position, (mode, rows) in enumerate(tables.items()):
        for r in rows:
            if r["metric"] == "reward" and position > 0:
                continue  # the reward does not depend on the APC mode: listed once
            cells = [f"{r['method']} vs baseline",
                     "APC" if r["metric"] == "apc" else "reward per episode",
                     mode if r["metric"] == "apc" else "—",
                     f"{r['estimate']:+.1f} % [{r['low']:+.1f}, {r['high']:+.1f}]",
                     f"{r['probability_of_improvement']:.2f}",
                     f"{r['treatment_mean']:.4g} / {r['control_mean']:.4g}",
                     f"{r['n_treatment']} / {r['n_control']}"]
            if paper:
                cells.append(f"+{paper[r['metric']]:.1f} %" if r["method"] == "coverage" else "—")
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n\n" + note + "\n"


def _keyed(tables: dict[str, list[dict]]) -> dict[tuple, dict]:
    """(method, metric, mode) -> row; the reward, the same in every mode's table, once."""
    out = {}
    for mode, rows in tables.items():
        for r in rows:
            out.setdefault((r["method"], r["metric"], mode if r["metric"] == "apc" else "—"), r)
    return out


def compare_headlines(committed: dict[str, list[dict]], fresh: dict[str, list[dict]]) -> list[dict]:
    """Each freshly measured headline number beside the committed one (rows of `headline` per
    mode); ``agrees`` is False when either estimate lies outside the other's interval (None:
    nothing committed to compare with)."""
    old = _keyed(committed)
    out = []
    for key, r in _keyed(fresh).items():
        c = old.get(key)
        agrees = None if c is None else bool(c["low"] <= r["estimate"] <= c["high"]
                                             and r["low"] <= c["estimate"] <= r["high"])
        out.append({"comparison": f"{key[0]} vs baseline", "metric": key[1], "mode": key[2],
                    "fresh": r, "committed": c, "agrees": agrees})
    return out


def reproduction_markdown(comparisons: dict[str, list[dict]], commit: str) -> str:
    """A table per experiment of `compare_headlines` rows, disagreements flagged."""
    fmt = lambda r: f"{r['estimate']:+.1f} % [{r['low']:+.1f}, {r['high']:+.1f}]"  # noqa: E731
    lines = [f"Reproduction report of `make reproduce` at commit `{commit[:12]}`: each headline "
             "number measured now beside the one committed before this run. **DIFFERS**: one "
             "estimate lies outside the other's 95 % interval.", ""]
    for experiment, rows in comparisons.items():
        lines += [f"**{experiment}**", "", "| comparison | metric | APC mode | committed | now | |",
                  "|---|---|---|---|---|---|"]
        for r in rows:
            committed = fmt(r["committed"]) if r["committed"] else "—"
            verdict = {True: "agrees", False: "**DIFFERS**", None: "new"}[r["agrees"]]
            lines.append(f"| {r['comparison']} | {r['metric']} | {r['mode']} | {committed} | "
                         f"{fmt(r['fresh'])} | {verdict} |")
        lines.append("")
    return "\n".join(lines)
