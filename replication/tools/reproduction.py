"""The reproduction report of `make reproduce`: each headline number measured now beside the
one committed before the run (`compare_headlines`), as markdown (`reproduction_markdown`),
written into ``figures/reproduction_report.md`` after a full paper-scale run (`write_report`)."""

from __future__ import annotations

import json
from pathlib import Path

from replication.analysis.render import interval_cell
from replication.experiment.paths import FIGURES, REPO

__all__ = ["compare_headlines", "reproduction_markdown", "HEADLINES", "committed_headlines",
           "write_report"]


def _keyed(tables: dict[str, list[dict]]) -> dict[tuple, dict]:
    """(comparison, metric, mode) -> row; the reward, the same in every mode's table, once."""
    out = {}
    for mode, rows in tables.items():
        for r in rows:
            name = f"{r['method']} vs {r.get('control', 'baseline')}"
            out.setdefault((name, r["metric"], mode if r["metric"] == "apc" else "—"), r)
    return out


def compare_headlines(committed: dict[str, list[dict]], fresh: dict[str, list[dict]],
                      same_definition: bool = True) -> list[dict]:
    """Each freshly measured headline number beside the committed one (rows of `headline` per
    mode); ``identical`` when estimate and interval are the same floats; ``agrees`` is False
    when either estimate lies outside the other's interval (None: nothing committed to compare
    with, no number on one side, or, with ``same_definition=False``, numbers committed under
    another definition -- other runs, episodes or env -- that a rerun is not expected to
    reproduce; ``other_definition`` then says so)."""
    old = _keyed(committed)
    out = []
    for key, r in _keyed(fresh).items():
        c = old.get(key)
        comparable = c is not None and same_definition and None not in (c["estimate"],
                                                                          r["estimate"])
        agrees = None if not comparable else bool(
            c["low"] <= r["estimate"] <= c["high"] and r["low"] <= c["estimate"] <= r["high"])
        identical = comparable and all(c[f] == r[f] for f in ("estimate", "low", "high"))
        out.append({"comparison": key[0], "metric": key[1], "mode": key[2], "fresh": r,
                    "committed": c, "agrees": agrees, "identical": identical,
                    "other_definition": c is not None and not same_definition})
    return out


def _machine_line(machine: dict | None) -> str:
    if not machine:
        return "not recorded"
    pinned = ", ".join(f"{k}={v}" for k, v in machine["pinned"].items() if v) or "none pinned"
    kernels = ", ".join(f"{b['internal_api']} {b.get('architecture') or ''}".strip()
                        for b in machine["blas"])
    return (f"{machine['cpu']} ({machine['cores']} cores; torch kernels "
            f"{machine['torch_cpu_capability']}; {kernels}; {pinned})")


def reproduction_markdown(comparisons: dict[str, list[dict]], commit: str,
                          machines: dict[str, dict] | None = None) -> str:
    """A table per experiment of `compare_headlines` rows, disagreements flagged; `machines`
    (``committed`` / ``now`` -> `replication.experiment.codepaths.machine` records) are named above it."""
    fmt = lambda r: (interval_cell(r) if r.get("interval") == "none" else  # noqa: E731
                     f"{r['estimate']:+.1f} % [{r['low']:+.1f}, {r['high']:+.1f}]")
    lines = [f"Reproduction report of `make reproduce` at commit `{commit[:12]}`: each headline "
             "number measured now beside the one committed before this run. **identical**: the "
             "same estimate and interval to the last bit. **DIFFERS**: one "
             "estimate lies outside the other's 95 % interval. *other definition*: the committed "
             "number was measured under other parameters (its table's definition line differs), "
             "so the two are shown, not compared.", ""]
    if machines:
        same = machines.get("committed") == machines.get("now")
        lines += [f"- committed numbers computed on: {_machine_line(machines.get('committed'))}",
                  "- numbers now computed on: " + ("the same machine" if same else
                                                  _machine_line(machines.get("now"))), ""]
    for experiment, rows in comparisons.items():
        lines += [f"**{experiment}**", "", "| comparison | metric | APC mode | committed | now | |",
                  "|---|---|---|---|---|---|"]
        for r in rows:
            committed = fmt(r["committed"]) if r["committed"] else "—"
            verdict = ("*other definition*" if r.get("other_definition") else
                       "**identical**" if r.get("identical") else
                       {True: "agrees", False: "**DIFFERS**", None: "new"}[r["agrees"]])
            lines.append(f"| {r['comparison']} | {r['metric']} | {r['mode']} | {committed} | "
                         f"{fmt(r['fresh'])} | {verdict} |")
        lines.append("")
    return "\n".join(lines)


HEADLINES = ("cartpole", "highway")
"""Experiments whose notebook writes ``figures/<name>_headline.json`` (rows per APC mode)."""


def committed_headlines() -> dict[str, dict]:
    """name -> the headline committed at HEAD (before this run rewrites it): its rows and its
    definition line."""
    import subprocess

    out = {}
    for name in HEADLINES:
        shown = subprocess.run(["git", "show", f"HEAD:figures/{name}_headline.json"], cwd=REPO,
                               capture_output=True, text=True)
        if shown.returncode == 0:
            out[name] = json.loads(shown.stdout)
    return out


def write_report(committed: dict[str, dict], figures: Path = FIGURES) -> dict:
    """Fresh headline numbers beside the committed ones: ``figures/reproduction_report.md``."""
    from replication.experiment.provenance import atomic_write, git_commit

    comparisons, machines = {}, {}
    for name in HEADLINES:
        path = figures / f"{name}_headline.json"
        if path.exists():
            fresh, before = json.loads(path.read_text()), committed.get(name, {})
            comparisons[name] = compare_headlines(
                before.get("rows", {}), fresh["rows"],
                same_definition=before.get("definition") == fresh.get("definition"))
            machines.setdefault("committed", before.get("machine"))
            machines.setdefault("now", fresh.get("machine"))
    atomic_write(figures / "reproduction_report.md", lambda tmp: Path(tmp).write_text(
        reproduction_markdown(comparisons, git_commit(), machines)))
    differs = [f"{n}: {r['comparison']} {r['metric']} {r['mode']}"
               for n, rows in comparisons.items() for r in rows if r["agrees"] is False]
    print("[reproduce] reproduction report: figures/reproduction_report.md; " +
          (f"{len(differs)} number(s) outside the committed interval: {differs}" if differs
           else "every number agrees with the committed one (or is new, or was committed under "
                "another definition)"))
    return {"differs": differs}
