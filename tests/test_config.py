"""The configs: overrides, seeds, validation of budgets and cadences, and the identity (hash)
that a field at its default leaves unchanged."""

import pytest
from hypothesis import given, strategies as st

from replication.dqn import DQNConfig
from replication.experiment.config import (CoverageConfig, TrainConfig, apply_overrides,
                                           parse_seeds, seeds_text)
from replication.methods import CoverageParams


def test_overrides_are_typed_and_checked():
    c = apply_overrides(TrainConfig(method="coverage"), ["episodes=20", "dqn.learning_rate=5e-4",
                                                         "dqn.hidden=32,32", "starts.sigma=0.1"])
    assert c.episodes == 20 and c.dqn.learning_rate == 5e-4 and c.dqn.hidden == (32, 32)
    assert c.starts == CoverageParams(sigma=0.1)
    with pytest.raises(ValueError, match="unknown field 'starts.sigma'"):
        apply_overrides(TrainConfig(method="baseline"), ["starts.sigma=0.1"])
    with pytest.raises(ValueError, match="unknown field 'dqn.lr'"):
        apply_overrides(TrainConfig(), ["dqn.lr=1"])
    with pytest.raises(ValueError, match="bad value for episodes"):
        apply_overrides(TrainConfig(), ["episodes=many"])
    with pytest.raises(ValueError, match="FIELD=VALUE"):
        apply_overrides(TrainConfig(), ["episodes"])
    with pytest.raises(ValueError, match="gamma"):
        apply_overrides(TrainConfig(), ["dqn.gamma=2"])


@given(st.sets(st.integers(0, 300), min_size=1))
def test_seeds_text_is_what_parse_seeds_reads_back(seeds):
    text = seeds_text(list(seeds))
    assert parse_seeds(text) == sorted(seeds)
    assert seeds_text([0, 1, 2, 5, 7, 8]) == "0-2,5,7-8"


def test_parse_seeds():
    assert parse_seeds("0-3") == [0, 1, 2, 3]
    assert parse_seeds("5,1,2-3") == [1, 2, 3, 5]
    for bad in ("3-1", "a", "", "-2"):
        with pytest.raises(ValueError, match="seed range"):
            parse_seeds(bad)


def test_highway_defaults_follow_highway_env_recipe():
    c = TrainConfig.default("highway", "coverage")
    assert c.dqn.hidden == (256, 256) and c.dqn.gamma == 0.8 and c.dqn.batch_size == 32
    assert TrainConfig.default("cartpole", "coverage").dqn == DQNConfig()


def test_unknown_reference_is_refused():
    with pytest.raises(ValueError, match="reference must be one of"):
        CoverageConfig(reference="mine")
    with pytest.raises(ValueError, match="pooled_methods"):
        CoverageConfig(reference="pooled", pooled_methods=("nope",))


def test_train_config_validates_the_budgets():
    with pytest.raises(ValueError, match="env_steps"):
        TrainConfig(env_steps=0)
    with pytest.raises(ValueError, match="eval_every"):
        TrainConfig(eval_every=-1)
    with pytest.raises(ValueError, match="eval_episodes"):
        TrainConfig(eval_episodes=0)
    with pytest.raises(ValueError, match="set one cadence"):
        TrainConfig(eval_every=5, eval_every_steps=100)


def test_the_step_cadences_leave_the_hash_of_configs_without_them_unchanged():
    from replication.experiment.config import as_dict
    from replication.experiment.provenance import config_hash

    data = as_dict(TrainConfig())
    del data["env_id"], data["eval_every_steps"], data["k_steps"], data["record_steps"]
    del data["record_episodes"], data["keep_best"]
    del data["dqn"]["sb3_target_order"]
    assert TrainConfig().hash == config_hash(data)
    sb3_order = TrainConfig(dqn=DQNConfig(sb3_target_order=True))
    assert sb3_order.hash != TrainConfig().hash
    assert TrainConfig(eval_every=0, eval_every_steps=100).hash != TrainConfig(eval_every=0).hash
    assert TrainConfig(k_steps=600).hash != TrainConfig().hash
    assert TrainConfig(record_steps=True).hash != TrainConfig().hash
    assert TrainConfig(record_steps=True, record_episodes=True).hash != TrainConfig(
        record_steps=True).hash
    assert TrainConfig(keep_best=5).hash != TrainConfig().hash


def test_a_field_declared_omit_at_default_leaves_the_hash_and_any_other_field_changes_it():
    import dataclasses

    from replication.experiment.config import OMIT_AT_DEFAULT, identity

    @dataclasses.dataclass(frozen=True)
    class Toy:
        a: int = 1
        b: int = dataclasses.field(default=0, metadata=OMIT_AT_DEFAULT)

    assert identity(Toy()) == {"a": 1} and identity(Toy(b=2)) == {"a": 1, "b": 2}
    omitted = {f.name for f in dataclasses.fields(TrainConfig) if f.metadata == OMIT_AT_DEFAULT}
    assert omitted == {"eval_every_steps", "k_steps", "record_steps", "record_episodes",
                       "keep_best"}
    assert "min_step" not in identity(CoverageConfig()) and "sb3_target_order" not in identity(
        TrainConfig())["dqn"]


def test_the_first_studys_committed_config_hashes_are_the_codes():
    import json

    from replication.experiment.paths import FIGURES
    from replication.studies import study_spec

    study = study_spec("cartpole")
    committed = json.loads((FIGURES / "studies/cartpole/rows.json").read_text())
    assert committed["train_config_hashes"] == {m: study.settings.train_config(m).hash
                                                for m in study.methods}
    # the hashes the first run recorded, before the studies were one declared object
    assert committed["train_config_hashes"] == {"baseline": "31510c8b8e47",
                                                "coverage": "1779aa515582",
                                                "uniform": "5b945f98490f"}


def test_errors_give_the_allowed_range_and_read_right():
    with pytest.raises(ValueError, match=r"DQNConfig.gamma=1.5 is out of range: it must be in "
                                         r"\[0, 1\]"):
        DQNConfig(gamma=1.5)
    with pytest.raises(ValueError, match=r"buffer_size=10 is out of range: it must be >= "
                                         r"batch_size \(64\)"):
        DQNConfig(buffer_size=10, batch_size=64)
    with pytest.raises(ValueError, match="'many' is not an int"):
        apply_overrides(TrainConfig(), ["episodes=many"])
    with pytest.raises(ValueError, match="'fast' is not a float"):
        apply_overrides(TrainConfig(), ["dqn.learning_rate=fast"])
