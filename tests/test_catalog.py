"""Start control for any supported gymnasium env (`replication.envs.catalog`): every reset shows
the start it was given, and an adapter that returns anything else is refused by name."""

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from replication.envs.adapters import ClassicControlAdapter
from replication.envs.catalog import (StartMismatch, adapter_for, check_reset, make_env,
                                      register_adapter, supported)
from replication.envs.wrappers import StartStateWrapper
from replication.starts import StartStateSelector, UniformStartSelector

MADE: dict = {}


def made(env_id: str):
    """One env and its adapter per id, for the whole module (MuJoCo compiles its model once)."""
    if env_id not in MADE:
        MADE[env_id] = make_env(env_id)
    return MADE[env_id]


def test_every_classic_control_env_and_three_mujoco_envs_are_supported():
    assert {"CartPole-v1", "Pendulum-v1", "MountainCar-v0", "MountainCarContinuous-v0",
            "Acrobot-v1", "InvertedPendulum-v5", "Hopper-v5", "HalfCheetah-v5"} <= set(supported())


@pytest.mark.parametrize("env_id", supported())
@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_the_first_observation_after_reset_shows_the_proposed_start(env_id, data):
    env, adapter = made(env_id)
    fractions = data.draw(st.lists(st.floats(0.0, 1.0), min_size=len(adapter.low),
                                   max_size=len(adapter.low)))
    start = adapter.low + np.array(fractions) * (adapter.high - adapter.low)
    wrapped = StartStateWrapper(env, UniformStartSelector(adapter.low, adapter.high, seed=0),
                                adapter)
    obs, info = wrapped.reset(seed=data.draw(st.integers(0, 2**16)),
                              options={"start_state": start})
    assert env.observation_space.contains(obs)
    assert np.allclose(adapter.abstraction(obs), start, atol=1e-5) or any(
        getattr(adapter, "periodic", ()))  # angles: compared on the circle by check_reset
    check_reset(env, adapter, obs, info["start_state"])


def test_an_adapter_that_returns_the_state_is_refused_naming_the_env_and_the_shapes():
    env = gym.make("Pendulum-v1")
    good = adapter_for(env)

    class StateNotObservation(ClassicControlAdapter):
        @staticmethod
        def observation(env):  # the bug a user met: Pendulum's 2-D state, not its 3-D obs
            return np.asarray(env.unwrapped.state, dtype=np.float32)

    broken = StateNotObservation(*[getattr(good, f) for f in good.__dataclass_fields__])
    wrapped = StartStateWrapper(env, StartStateSelector(good.low, good.high, root=good.root,
                                                        seed=0), broken)
    with pytest.raises(StartMismatch, match=r"Pendulum-v1: the observation after reset "
                                            r"\(shape \(2,\)"):
        wrapped.reset(seed=0)


def test_an_adapter_that_does_not_apply_its_start_is_refused_naming_the_component():
    env, good = make_env("MountainCar-v0")

    class Ignores(ClassicControlAdapter):
        def reset(self, env, start, *, seed=None, options=None):
            obs, info = env.reset(seed=seed)
            return obs, {**info, "start_state": np.asarray(start, dtype=np.float64)}

    lazy = Ignores(*[getattr(good, f) for f in good.__dataclass_fields__])
    wrapped = StartStateWrapper(env, StartStateSelector(good.low, good.high, root=good.root,
                                                        seed=0), lazy)
    with pytest.raises(StartMismatch, match="MountainCar-v0: the observation after reset "
                                            "shows position="):
        wrapped.reset(seed=0, options={"start_state": np.array([0.3, 0.05])})


def test_an_unsupported_env_names_the_supported_ones_and_the_way_in():
    with pytest.raises(ValueError, match=r"no start-state adapter for 'FrozenLake-v1'.*"
                                         r"register_adapter"):
        adapter_for("FrozenLake-v1")
    with pytest.raises(ValueError, match="registered already"):
        register_adapter("CartPole-v1", lambda env: None)


def test_the_engines_classic_tasks_point_to_the_catalog_for_other_envs():
    from replication.envs.adapters import make_classic

    with pytest.raises(ValueError, match=r"make_env\('Pendulum-v1'\)"):
        make_classic("Pendulum-v1")


def test_mujoco_starts_set_the_joints_and_keep_the_envs_own_noise_elsewhere():
    env, adapter = made("Hopper-v5")
    first, _ = adapter.reset(env, adapter.root, seed=1)
    second, _ = adapter.reset(env, adapter.root, seed=2)
    assert np.allclose(adapter.abstraction(first), adapter.root)
    assert not np.allclose(first, second)  # the other joints and the velocities: the env's draw
    assert adapter.offset == 1  # Hopper leaves its x position out of the observation
