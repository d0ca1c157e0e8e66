"""The fourth study (`replication.studies.policy_coverage`) as fixed before its runs: its
learner, its runs' settings, its power table."""

import pandas as pd

from replication.experiment.paths import FIGURES
from replication.studies import policy_coverage, study_spec
from replication.studies.tuning import CANDIDATES

STUDY = study_spec("policy_coverage")


def test_the_runs_are_the_tuned_learner_with_steps_episodes_and_the_best_network_kept():
    config = STUDY.settings.train_config("coverage")
    assert config.dqn == CANDIDATES[policy_coverage.LEARNER]
    assert config.record_steps and config.record_episodes and config.episodes == 1000
    assert (config.eval_every, config.eval_every_steps, config.eval_episodes,
            config.keep_best) == (0, 5000, 20, 10)
    assert STUDY.settings.coverage().per_batch_cell_sizes == (0.25, 0.5, 1.0)


def test_the_committed_power_table_is_what_the_code_computes_from_the_earlier_studies():
    inputs = {name: pd.read_csv(FIGURES / f"studies/{name}/per_seed.csv") for name in STUDY.inputs}
    table = policy_coverage.power_markdown(
        policy_coverage.power_rows(inputs, 50),
        "figures/studies/cartpole/per_seed.csv, figures/studies/agent_coverage/per_seed.csv")
    assert (FIGURES / "studies/policy_coverage/power.md").read_text() == table


def test_the_learner_is_the_tuning_choice_committed_before_the_study():
    from replication.studies import tuning

    table = pd.read_csv(FIGURES / "studies/policy_coverage/tuning.csv")
    chosen, stable, _ = tuning.choose(table)
    assert chosen == policy_coverage.LEARNER and not stable  # named as the best, not stable
    assert sorted(table["seed"].unique()) == list(tuning.TUNING_SEEDS)
    assert (FIGURES / "studies/policy_coverage/tuning.md").read_text() == tuning.choice_markdown(
        table)
    assert set(tuning.EXCLUDED) == {"zoo recipe", "PPO"}


def test_a_stable_candidate_is_chosen_first_in_order_and_ties_go_to_the_higher_median():
    from replication.studies import tuning

    names = list(tuning.CANDIDATES)
    rows = [{"candidate": n, "seed": s, "final_greedy": 500.0 if (i == 3 and s < 8) else 100.0}
            for i, n in enumerate(names) for s in range(10)]
    chosen, stable, _ = tuning.choose(pd.DataFrame(rows))
    assert (chosen, stable) == (names[3], True)
    rows = [{"candidate": n, "seed": s, "final_greedy": (480.0 if s < 5 else 10.0 * (i + 1))}
            for i, n in enumerate(names) for s in range(10)]
    chosen, stable, _ = tuning.choose(pd.DataFrame(rows))
    assert (chosen, stable) == (names[-1], False)  # equal shares: the highest median wins
