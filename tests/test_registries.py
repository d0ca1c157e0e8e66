"""The registries' front door: one idiom for envs, learners and start methods."""

import pytest

from replication.experiment import registries


def test_every_kind_has_register_spec_and_listing():
    for kind in ("env", "learner", "method"):
        assert callable(getattr(registries, f"register_{kind}"))
        assert callable(getattr(registries, f"{kind}_spec"))
        assert callable(getattr(registries, f"{kind}s"))
    assert "cartpole" in registries.envs() and "dqn" in registries.learners()
    assert {"baseline", "coverage", "uniform", "dessca"} <= set(registries.methods())


def test_a_start_method_registered_at_the_front_door_is_a_config_value():
    from replication.experiment.config import TrainConfig

    registries.register_method("registries-toy", lambda params, adapter, seeds: None)
    assert "registries-toy" in registries.methods()
    assert registries.method_spec("registries-toy").params is not None
    assert TrainConfig(method="registries-toy").method == "registries-toy"
    with pytest.raises(ValueError, match="registries-nope"):
        registries.method_spec("registries-nope")
