"""The learners study's plan and how its runs are scheduled (`replication.analysis.learners`)."""

import pytest

import replication.experiment.engine as engine
from replication.analysis import learners
from replication.experiment import learner_sweeps


@pytest.mark.parametrize("n_learners, runs, workers, expected", [
    (5, 10, 2, 10),   # the search: one chunk of 10 seeds per candidate, five chunks on two cores
    (4, 30, 2, 30),   # the grid: one chunk per grid point
    (1, 30, 2, 15),   # one learner alone (the zoo preset): its runs over both cores
    (1, 30, 1, 30),
    (3, 7, 4, 4),     # fewer learners than workers: each split in ceil(4 / 3) = 2
])
def test_learner_chunk_size(n_learners, runs, workers, expected):
    assert learner_sweeps.learner_chunk_size(n_learners, runs, workers) == expected


@pytest.mark.parametrize("bad", [0, -1, 2.5, True])
def test_learner_chunk_size_refuses_bad_counts(bad):
    with pytest.raises((TypeError, ValueError), match="learners must be"):
        learner_sweeps.learner_chunk_size(bad, 10, 2)


def test_studies_with_the_same_seeds_and_budget_train_together(monkeypatch, tmp_path):
    calls = []
    monkeypatch.setattr(engine, "run_sweep", lambda configs, seeds, **kw: calls.append(
        (list(seeds), kw["chunk_size"], len(configs))))
    plan = learners.study_plan("double", paper_runs=4, main_runs=3, grid_runs=2)
    methods = ("baseline", "coverage", "uniform")
    shape = {"episodes": 1000, "eval_every": 50, "step_eval_every": 20}
    configs = {s.label: {m: s.train_config(m, **shape) for m in methods} for s in plan}
    learner_sweeps.train_studies(plan, configs, tmp_path, workers=2)
    # paper episodes (4 seeds) alone; classic + stable (3 seeds, 100k steps) together; the zoo
    # preset (2 seeds, its own 50k budget) alone; the four grid points (2 seeds, 100k) together
    assert calls == [
        ([0, 1, 2, 3], 6, 3), ([0, 1, 2], 9, 6), ([0, 1], 3, 3), ([0, 1], 6, 12)]


def test_train_learners_needs_the_same_methods_for_every_learner(tmp_path):
    plan = learners.study_plan("double", paper_runs=2, main_runs=2, grid_runs=2)
    a, b = plan[1], plan[2]
    shape = {"episodes": 1000, "eval_every": 50, "step_eval_every": 20}
    configs = {a.label: {"baseline": a.train_config("baseline", **shape)},
               b.label: {m: b.train_config(m, **shape) for m in ("baseline", "coverage")}}
    with pytest.raises(ValueError, match="same methods"):
        learner_sweeps.train_learners(configs, [0, 1], tmp_path, workers=2)


def test_study_plan_keeps_the_chosen_grid_points_in_their_order():
    plan = learners.study_plan("double", paper_runs=2, main_runs=2, grid_runs=2,
                               grid_points=["target 2000", "lr 5e-4"])
    grid = learners.grid()
    assert [s.label for s in plan[-2:]] == ["target 2000", "lr 5e-4"]
    assert plan[-2].dqn == grid["target 2000"] and plan[-1].dqn == grid["lr 5e-4"]
    full = learners.study_plan("double", paper_runs=2, main_runs=2, grid_runs=2)
    assert [s.label for s in full[-4:]] == list(grid)


@pytest.mark.parametrize("points", [["lr 1e-3"], ["lr 5e-4", "lr 5e-4"]])
def test_study_plan_refuses_unknown_or_repeated_grid_points(points):
    with pytest.raises(ValueError, match="grid_points must be distinct names"):
        learners.study_plan("double", paper_runs=2, main_runs=2, grid_runs=2, grid_points=points)
