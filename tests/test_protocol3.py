"""The highway protocol: fixed before its runs, its endpoints, its table."""

import json

import numpy as np
import pandas as pd
import pytest

from replication import protocol, protocol2, protocol3
from replication.analysis import render, stats, verdict3
from replication.analysis.learners import TUNING_SEEDS
from replication.experiment.config import TrainConfig
from replication.experiment.paths import NOTEBOOKS


def test_the_fixed_protocol_uses_seeds_no_earlier_study_used():
    assert protocol3.PROTOCOL3.confirmatory and len(protocol3.SEEDS) == 20
    highway_exploratory = set(range(10))  # 02_highway: seeds 0-9
    used = (set(protocol.CONFIRMATORY_SEEDS) | set(protocol.EXPLORATORY_SEEDS)
            | set(TUNING_SEEDS) | set(protocol2.SEEDS) | highway_exploratory)
    assert not set(protocol3.SEEDS) & used
    assert not protocol3.PROTOCOL3.scaled(seeds=protocol3.SEEDS[:10]).confirmatory
    with pytest.raises(ValueError, match="early_episodes=300 must lie in"):
        protocol3.PROTOCOL3.scaled(early_episodes=300)


def test_the_runs_are_highways_recipe_with_steps_recorded_and_greedy_checkpoints():
    config = protocol3.PROTOCOL3.train_config("coverage")
    default = TrainConfig.default("highway", "coverage")
    assert config.dqn == default.dqn and config.starts == default.starts
    assert (config.env_id, config.episodes, config.k) == ("highway-fast-v0", 300, 50)
    assert config.record_steps and config.eval_every == 50 and config.eval_episodes == 10
    maps = protocol3.PROTOCOL3.balanced_maps()
    assert [m.reference_seed for m in maps] == [0, 1, 2]
    assert all(m.reference == "pooled" and m.pooled_methods == protocol3.METHODS for m in maps)
    assert protocol3.PROTOCOL3.agent_apc().min_step == protocol3.MIN_STEP == 10


def test_the_notebooks_defaults_are_the_fixed_protocol():
    from replication.experiment.confirmatory3 import notebook_protocol3
    from replication.tools.notebook import _literal_defaults, _parameters_cell

    defaults = _literal_defaults(_parameters_cell("07_highway_verdict"))
    assert notebook_protocol3(defaults) == protocol3.PROTOCOL3
    small = notebook_protocol3({**defaults, "runs": 10, "map_seeds": 1})
    assert small.seeds == protocol3.SEEDS[:10] and small.map_seeds == (0,)


def test_the_notebook_redefines_no_endpoint_or_seed():
    cells = json.loads((NOTEBOOKS / "07_highway_verdict.ipynb").read_text())["cells"]
    code = "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")
    for e in protocol3.ENDPOINTS:
        assert f'"{e.key}"' not in code
    assert "range(300" not in code


def test_greedy_halves_split_the_fresh_episodes_at_early_episodes():
    greedy = pd.DataFrame({"seed": [1] * 8, "episode": [50, 50, 100, 100, 150, 150, 200, 200],
                           "eval": [0, 1] * 4, "return": [99.0, 1, 99, 3, 99, 5, 99, 7]})
    halves = verdict3.greedy_halves(greedy, selection=1, early=100)
    assert halves.loc[1].tolist() == [2.0, 6.0]  # (1 + 3) / 2 early, (5 + 7) / 2 late: no 99
    with pytest.raises(ValueError, match="no fresh episodes"):
        verdict3.greedy_halves(greedy, selection=2, early=100)


def _study(n: int, effect: float):
    g = np.random.default_rng(7)
    seeds = list(range(300, 300 + n))
    per_seed = {m: pd.DataFrame({e.key: 100 + shift + g.normal(0, 5, n)
                                 for e in protocol3.ENDPOINTS}, index=pd.Index(seeds, name="seed"))
                for m, shift in (("baseline", 0.0), ("coverage", effect), ("uniform", effect))}
    return per_seed, protocol3.PROTOCOL3.scaled(seeds=tuple(seeds), permutations=2000,
                                                 resamples=500)


def test_rows_are_every_endpoint_times_three_comparisons_holm_within_families():
    per_seed, p = _study(12, 20.0)
    rows = verdict3.rows(per_seed, p)
    assert [(r.endpoint, (r.method, r.control)) for r in rows] == [
        (e.key, pair) for e in protocol3.ENDPOINTS for pair in protocol3.COMPARISONS]
    for family in protocol3.FAMILIES:
        members = [r for r in rows if r.claim == family]
        assert [r.p_holm for r in members] == pytest.approx(
            list(stats.holm([r.p for r in members])))
    assert all(r.protocol == 3 and r.paper is None and not r.confirmatory for r in rows)
    by = {(r.endpoint, r.control): r.sign for r in rows if r.method == "coverage"}
    assert by[("apc_balanced", "baseline")] == "sign replicates"
    assert by[("reward", "uniform")] == "sign not established"
    said = render.protocol3_plain(rows)
    assert said.startswith("(Exploratory rows.)") and "holds here on both measures" in said
    assert "the RRT adds no coverage we could show" in said
    # each endpoint's name is followed by a colon and its verdict, never run into it
    names = [e.name for e in protocol3.ENDPOINTS if e.key not in ("apc_balanced", "agent_apc")]
    assert all(f"{name}: " in said.lower() for name in names)
    assert f"from step {protocol3.MIN_STEP}: " in said and "balanced maps: " in said
    table = render.protocol3_markdown(rows, "note")
    assert table.startswith("**Not the highway protocol as fixed**")
    assert table.count("\n| 3 | highway: ") == len(rows)


def test_the_committed_table_is_rebuilt_from_the_committed_evidence_byte_for_byte():
    from replication.analysis import evidence
    from replication.experiment.paths import FIGURES

    table, said = evidence.rebuild3(FIGURES)
    assert table == (FIGURES / "protocol3.md").read_text()
    assert said == (FIGURES / "protocol3_plain.md").read_text()


def test_the_committed_runs_are_the_fixed_protocol_at_the_codes_config_hashes():
    from replication.experiment.paths import FIGURES

    rows = json.loads((FIGURES / "protocol3_rows.json").read_text())
    assert rows["confirmatory"] and all(r["confirmatory"] for r in rows["rows"])
    assert rows["train_config_hashes"] == {m: protocol3.PROTOCOL3.train_config(m).hash
                                           for m in protocol3.METHODS}
    per_seed = pd.read_csv(FIGURES / "protocol3_per_seed.csv")
    assert sorted(per_seed["seed"].unique()) == list(protocol3.SEEDS)
    assert per_seed.groupby("method").size().to_dict() == {m: 20 for m in protocol3.METHODS}
    maps = pd.read_csv(FIGURES / "protocol3_balanced.csv")
    assert sorted(maps["map"].unique()) == list(protocol3.PROTOCOL3.map_seeds)
    sidecar = json.loads((FIGURES / "protocol3_per_seed.json").read_text())
    assert sidecar["git_dirty"] is False  # from a clean commit
