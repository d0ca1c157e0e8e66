"""What the fourth study added to the engine, each usable alone: the best network's weights
(`TrainConfig.keep_best`), each state's own episode (`record_episodes`), greedy rollouts from
held-out starts with what they cover (`evaluation.held_out`), the T curve
(`studies.measures.t_curve`), a greedy area under a fixed step budget, and APC at several cell
sides from the same per-batch fits."""

import numpy as np
import pandas as pd
import pytest
import torch

from replication.analysis.endpoints import greedy_auc_budget
from replication.experiment.config import CoverageConfig, TrainConfig
from replication.experiment.engine import run_sweep
from replication.experiment.evaluation import evaluate_run, held_out
from replication.experiment.measure import final_apc
from replication.experiment.results import load, load_coverage
from replication.experiment.store import RunStore
from replication.experiment.training import best_snapshots
from replication.studies.measures import t_curve

UNIT = np.array([0.24, 0.5, 0.021, 0.5])
PAIRS = {"x": ("s0", "start_x"), "theta": ("s2", "start_theta")}


def test_record_episodes_without_steps_and_keep_best_without_a_cadence_are_refused():
    with pytest.raises(ValueError, match="record_episodes=True needs record_steps=True"):
        TrainConfig(record_episodes=True)
    with pytest.raises(ValueError, match="keep_best=3 must lie in"):
        TrainConfig(eval_every=0, keep_best=3)
    with pytest.raises(ValueError, match="keep_best=11 must lie in"):
        TrainConfig(eval_episodes=10, keep_best=11)


def test_the_best_snapshot_is_the_first_with_the_highest_selection_score():
    taken = [{"index": 0, "episode": e, "steps": 10 * e, "params": [torch.full((1, 1), e)]}
             for e in (1, 2, 3)]
    greedy = [{"index": 0, "episode": e, "steps": 10 * e, "eval": j, "return": r}
              for e, rs in ((1, [5.0, 0.0]), (2, [9.0, 0.0]), (3, [9.0, 99.0])) for j, r in
              enumerate(rs)]
    best = best_snapshots(taken, greedy, selection=1)  # eval 1 (99) is fresh: it never chooses
    assert best[0][0].item() == 2.0
    assert best_snapshots(taken, greedy, selection=0) == {}


def test_a_seed_never_evaluated_keeps_its_final_weights_as_its_best(tmp_path):
    from replication.dqn import DQNConfig

    config = TrainConfig(method="baseline", episodes=2, k=1, states_per_batch=20, eval_every=0,
                         eval_every_steps=10_000, eval_episodes=2, keep_best=1,
                         dqn=DQNConfig(learning_starts=20))
    run_sweep([config], [3, 4], coverage=None, root=tmp_path, workers=1, progress=False)
    store = RunStore.of(tmp_path, config)
    final, best = store.networks(), store.networks("best")
    assert sorted(best) == [3, 4]
    assert all(torch.equal(final[s][p], best[s][p]) for s in (3, 4) for p in final[s])


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    from replication.dqn import DQNConfig

    root = tmp_path_factory.mktemp("runs")
    config = TrainConfig(method="coverage", episodes=16, k=8, states_per_batch=150,
                         eval_every=0, eval_every_steps=100, eval_episodes=4, keep_best=2,
                         record_steps=True, record_episodes=True,
                         dqn=DQNConfig(learning_starts=50, exploration_steps=300,
                                       buffer_size=1_000, target_update_interval=50))
    run_sweep([config], [3, 4, 5], coverage=None, root=root, workers=1, progress=False)
    return root, config


def test_each_state_carries_its_own_episode_within_its_batch(trained):
    root, config = trained
    tables = load(root, config, seeds=[3, 4, 5])
    states = tables.states
    assert {"step", "state_episode"} <= set(states.columns)
    batch_first = states["episode"] - config.k + 1  # a batch holds episodes (last - k, last]
    assert ((states["state_episode"] >= batch_first)
            & (states["state_episode"] <= states["episode"])).all()
    starts = states[states["step"] == 0].merge(tables.episodes, left_on=["seed", "state_episode"],
                                               right_on=["seed", "episode"])
    assert np.allclose(starts["s0"], starts["start_x"], atol=1e-6)  # step 0 is its start
    assert np.allclose(starts["s2"], starts["start_theta"], atol=1e-6)


def test_the_store_gives_the_final_and_the_best_networks_apart(trained):
    root, config = trained
    store = RunStore.of(root, config)
    final, best = store.networks(), store.networks("best")
    assert sorted(final) == sorted(best) == [3, 4, 5]
    assert set(final[3]) == set(best[3]) == {"p0", "p1", "p2", "p3", "p4", "p5"}
    with pytest.raises(ValueError, match="choose 'final' or 'best'"):
        store.networks("worst")


def test_held_out_rollouts_play_evaluate_runs_episodes_and_a_seed_ignores_its_company(trained):
    root, config = trained
    returns, cells = held_out(root, config, [3, 4, 5], UNIT, episodes=3, grid=2,
                              factors=(1.0, 2.0))
    plain = evaluate_run(root, config, [3, 4, 5], episodes=3, grid=2)
    assert np.array_equal(returns["return"].to_numpy(), plain["return"].to_numpy())
    alone, alone_cells = held_out(root, config, [4], UNIT, episodes=3, grid=2, factors=(1.0, 2.0))
    assert np.array_equal(alone["return"].to_numpy(),
                          returns[returns["seed"] == 4]["return"].to_numpy())
    assert alone_cells.equals(cells[cells["seed"] == 4].reset_index(drop=True))
    wide = cells.pivot(index="seed", columns="factor", values="cells")
    assert (wide[2.0] <= wide[1.0]).all() and (wide[1.0] >= 1).all()  # coarser: fewer cells


def test_the_t_curve_counts_the_same_number_of_states_and_start_correlation_is_one_at_zero():
    g = np.random.default_rng(0)
    n = 600
    states = pd.DataFrame({"seed": 1, "episode": 100, "s0": g.normal(size=n),
                           "s1": g.normal(size=n), "s2": g.normal(size=n), "s3": g.normal(size=n),
                           "step": np.tile(np.arange(30), n // 30),
                           "state_episode": np.repeat(np.arange(1, n // 30 + 1), 30)})
    first = states[states["step"] == 0]
    episodes = pd.DataFrame({"seed": 1, "episode": first["state_episode"].to_numpy(),
                             "start_x": first["s0"].to_numpy(),
                             "start_theta": first["s2"].to_numpy()})
    curve = t_curve(states, episodes, np.ones(4), (0, 10, 25), 100, PAIRS)
    assert curve["states"].tolist() == [100, 100, 100]
    assert curve.loc[0, "r_x"] == pytest.approx(1.0) and curve.loc[0, "r_theta"] == pytest.approx(1.0)
    assert abs(curve.loc[1, "r_x"]) < 0.6  # independent draws: no correlation with the start
    few = t_curve(states, episodes, np.ones(4), (28,), 100, PAIRS)
    assert few.loc[0, "states"] == 40  # fewer than asked: all of them, and it says so
    with pytest.raises(ValueError, match="record_episodes=True"):
        t_curve(states.drop(columns="state_episode"), episodes, np.ones(4), (0,), 10, {})


def test_the_greedy_area_holds_the_last_checkpoint_to_the_budget_and_cuts_at_it():
    greedy = pd.DataFrame({"seed": [1] * 6, "episode": [5, 5, 9, 9, 12, 12],
                           "steps": [100, 100, 200, 200, 300, 300], "eval": [0, 1] * 3,
                           "return": [0.0, 10, 0, 20, 0, 40]})
    assert greedy_auc_budget(greedy, 1, 200).loc[1] == pytest.approx(15.0)
    assert greedy_auc_budget(greedy, 1, 250).loc[1] == pytest.approx((15 * 100 + 25 * 50) / 150)
    assert greedy_auc_budget(greedy, 1, 500).loc[1] == pytest.approx(
        (15 * 100 + 30 * 100 + 40 * 200) / 400)  # held at 40 after its last checkpoint
    with pytest.raises(ValueError, match="first checkpoint"):
        greedy_auc_budget(greedy, 1, 50)


def test_other_cell_sides_from_the_same_fits_leave_the_primary_apc_unchanged(trained):
    root, config = trained
    plain = CoverageConfig(cell_size=2.0, modes=("per-batch",), per_batch_fit_states=100,
                           embedding_seeds=())
    both = CoverageConfig(cell_size=2.0, modes=("per-batch",), per_batch_fit_states=100,
                          embedding_seeds=(), per_batch_cell_sizes=(1.0,))
    alone = CoverageConfig(cell_size=1.0, modes=("per-batch",), per_batch_fit_states=100,
                           embedding_seeds=())
    for measure in (plain, both, alone):
        run_sweep([config], [3, 4], coverage=measure, root=root, workers=1, progress=False)
    got = load_coverage(root, config, both, [3, 4])
    with pytest.raises(ValueError, match="give cell_size"):
        final_apc(got, "per-batch")
    assert final_apc(got, "per-batch", 2.0).equals(
        final_apc(load_coverage(root, config, plain, [3, 4]), "per-batch"))
    assert final_apc(got, "per-batch", 1.0).equals(
        final_apc(load_coverage(root, config, alone, [3, 4]), "per-batch"))
