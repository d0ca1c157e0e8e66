"""Environments by name: one `EnvSpec` holds everything that differs between them.

``TrainConfig.env`` names a registered spec: how to make one env and its start-state adapter
(reference rollouts), the vectorized task the lockstep learner trains on, the training defaults
of each method, the longest episode, greedy play (or none) and the env ids it accepts. The
engine, the APC pass and the configs ask the spec and never branch on an env's name, so a new
env is one `register_env` call (`tests/test_env_registry.py` registers a toy env and sweeps it).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Callable

from replication.envs.adapters import CLASSIC_IDS, HIGHWAY_IDS
from replication.validation import Registry

__all__ = ["EnvSpec", "register_env", "env_spec", "envs", "make_task", "NO_EPISODE_LIMIT",
           "HIGHWAY_RRT_STEP", "ZOO", "ZOO_STEPS", "zoo_dqn"]

NO_EPISODE_LIMIT = 10**6
"""The episode count of a step-budget run: more than any budget here allows, so only the env
steps bind."""

HIGHWAY_RRT_STEP = 0.5
"""RRT step (box-normalized) in highway's 9-D box, from `benchmarks/rrt_step.py`: the smallest
step whose tree of 430 nodes (the exploring episodes of 1000) spreads within 1 % of the best
(``benchmarks/rrt_step_result.md``). CartPole keeps 0.1 (every step from 0.1 up spreads the 2-D
tree alike)."""


@dataclass(frozen=True)
class EnvSpec:
    """What makes one environment trainable and measurable here.

    Example:

        >>> from replication.experiment.registries import env_spec
        >>> spec = env_spec("cartpole")  # an EnvSpec: how to make the env, its task, its defaults
        >>> spec.longest_episode
        500
    """

    make: Callable[[str | None], tuple[Any, Any]]
    """``(env_id) -> (gymnasium env, start-state adapter)``: one env, for reference rollouts."""
    task: Callable[[list[int], str | None], Any]
    """``(seeds, env_id) -> Task``: one sub-env per seed for the lockstep learner
    (`replication.envs.tasks`)."""
    longest_episode: int
    """The time limit of its episodes, in steps (a ``k_steps`` batch must outlast it)."""
    defaults: Callable[[str], dict] = lambda method: {}
    """``(method) -> TrainConfig field values`` that differ from `TrainConfig`'s defaults."""
    greedy: Callable[..., Any] | None = None
    """``(stacked params, snapshots, episodes per snapshot) -> returns`` of the common greedy
    evaluation (`replication.envs.greedy`), with an ``env_id`` argument where `env_ids` is not
    empty; None where it is not implemented."""
    env_ids: tuple[str, ...] = ()
    """The values ``TrainConfig.env_id`` may take (empty: the env ignores it)."""


_ENVS = Registry("env")


def register_env(name: str, spec: EnvSpec) -> None:
    """Make `name` a value of ``TrainConfig.env``; a name is registered once.

    Example:

        >>> from replication.experiment.registries import env_spec, envs, register_env
        >>> register_env("my-cartpole", env_spec("cartpole"))  # any EnvSpec, under a new name
        >>> "my-cartpole" in envs()
        True
    """
    _ENVS.add(name, spec)


def envs() -> tuple[str, ...]:
    """The registered envs' names.

    Example:

        >>> from replication.experiment.registries import envs
        >>> envs()[:4]
        ('cartpole', 'highway', 'mountaincar', 'acrobot')
    """
    return _ENVS.names()


def env_spec(name: str) -> EnvSpec:
    """The registered env `name`, or a ValueError naming the registered ones.

    Example:

        >>> from replication.experiment.registries import env_spec
        >>> env_spec("highway").env_ids
        ('highway-fast-v0', 'highway-v0')
    """
    return _ENVS.lookup(name)


def make_task(env: str, seeds: list[int], env_id: str | None = None) -> Any:
    """The vectorized task of the registered `env` for `seeds`."""
    return env_spec(env).task(list(seeds), env_id)


# ----------------------------------------------------------------------------- the four envs


def _cartpole_make(env_id: str | None) -> tuple[Any, Any]:
    from replication.envs.adapters import make_cartpole

    return make_cartpole()


def _cartpole_task(seeds: list[int], env_id: str | None) -> Any:
    from replication.envs.tasks import CartPoleTask

    return CartPoleTask(seeds)


def _cartpole_greedy(params: Any, taken: list[dict], n: int) -> Any:
    from replication.envs.greedy import cartpole_returns

    return cartpole_returns(params, taken, n)


def _highway_defaults(method: str) -> dict:
    """highway-env's documented SB3 DQN recipe (MLP 256x256, lr 5e-4, buffer 15000, learning
    starts 200, batch 32, gamma 0.8, train every step, target update every 50), the RRT step of
    its 9-D box, and no greedy evaluation by default (`eval_every` turns it on: 10 episodes
    every 50 cost about a fifth of training)."""
    from replication.dqn import DQNConfig
    from replication.methods import CoverageParams

    dqn = DQNConfig(hidden=(256, 256), learning_rate=5e-4, buffer_size=15_000,
                    learning_starts=200, batch_size=32, gamma=0.8, train_freq=1,
                    gradient_steps=1, target_update_interval=50, exploration_steps=2_000)
    out: dict = {"dqn": dqn, "eval_every": 0}
    if method == "coverage":
        out["starts"] = CoverageParams(rrt_step=HIGHWAY_RRT_STEP)
    return out


def _highway_make(env_id: str | None) -> tuple[Any, Any]:
    from replication.envs.highway import make_highway

    return make_highway(env_id)


def _highway_greedy(params: Any, taken: list[dict], n: int, env_id: str) -> Any:
    from replication.envs.greedy import highway_returns

    return highway_returns(params, taken, n, env_id)


def _highway_task(seeds: list[int], env_id: str | None) -> Any:
    from replication.envs.tasks import HighwayTask

    return HighwayTask(seeds, env_id=env_id)


ZOO = {
    "cartpole": dict(hidden=(256, 256), learning_rate=2.3e-3, batch_size=64, buffer_size=100_000,
                     learning_starts=1000, gamma=0.99, target_update_interval=10, train_freq=256,
                     gradient_steps=128, exploration_final_eps=0.04),
    "mountaincar": dict(hidden=(256, 256), learning_rate=4e-3, batch_size=128, buffer_size=10_000,
                        learning_starts=1000, gamma=0.98, target_update_interval=600,
                        train_freq=16, gradient_steps=8, exploration_final_eps=0.07),
    "acrobot": dict(hidden=(256, 256), learning_rate=6.3e-4, batch_size=128, buffer_size=50_000,
                    learning_starts=0, gamma=0.99, target_update_interval=250, train_freq=4,
                    gradient_steps=4, exploration_final_eps=0.1),
}
"""The stable-baselines3 zoo's tuned DQN recipes (``hyperparams/dqn.yml`` at commit ce95481b of
DLR-RM/rl-baselines3-zoo), as `DQNConfig` fields: CartPole-v1 (MLP 256x256, 128 gradient steps
every 256 env steps, target update every 10 steps), MountainCar-v0 (8 gradient steps every 16 env
steps) and Acrobot-v1 (``gradient_steps: -1``: as many gradient steps as env steps collected,
4). Epsilon decays over `ZOO_EXPLORATION` of the budget `ZOO_STEPS`."""

ZOO_STEPS = {"cartpole": 50_000, "mountaincar": 120_000, "acrobot": 100_000}
"""The zoo's budgets in env steps (``n_timesteps``: 5e4, 1.2e5, 1e5)."""

ZOO_EXPLORATION = {"cartpole": 0.16, "mountaincar": 0.2, "acrobot": 0.12}
"""The zoo's ``exploration_fraction``: the share of the budget over which epsilon decays."""


def zoo_dqn(env: str) -> Any:
    """The zoo's DQN recipe for `env` (`ZOO`), epsilon decaying over its share of the budget."""
    from replication.dqn import DQNConfig

    if env not in ZOO:
        raise ValueError(f"the zoo has no DQN recipe for {env!r}: choose one of {sorted(ZOO)}")
    return DQNConfig(**ZOO[env], exploration_steps=int(ZOO_EXPLORATION[env] * ZOO_STEPS[env]))


def _classic_defaults(env: str) -> dict:
    """MountainCar and Acrobot: the zoo's recipe and budget (`zoo_dqn`), with a 64x64 network instead of 256x256 (and, for Acrobot, one
    gradient step every 4 env steps instead of 4) so that 10 seeds per method of 4 methods fit
    the time budget (a 256x256 update costs many times a 64x64 one, and the zoo's Acrobot recipe
    makes 1e5 of them per seed). ``04_beyond`` shows whether the smaller learner still learns at
    the zoo's budget. Greedy evaluation every 10,000 env steps, 10 episodes each: by steps, not
    episodes, because coverage's exploitation can move MountainCar's starts next to the flag,
    where its episodes last a few steps, and snapshots by episodes would multiply. States are
    stored every 5,000 env steps rather than every k episodes, for the same reason: by episodes
    that method would keep all its states and the others a subsample, and APC would favour it by
    sample size alone."""
    smaller = {"hidden": (64, 64)} if env == "mountaincar" else {"hidden": (64, 64),
                                                                   "gradient_steps": 1}
    return {"dqn": replace(zoo_dqn(env), **smaller), "env_steps": ZOO_STEPS[env], "episodes": NO_EPISODE_LIMIT, "k_steps": 5_000,
            "eval_every": 0, "eval_every_steps": 10_000, "eval_episodes": 10}


def _classic_spec(name: str) -> EnvSpec:
    def make(env_id: str | None) -> tuple[Any, Any]:
        from replication.envs.adapters import make_classic

        return make_classic(name)

    def task(seeds: list[int], env_id: str | None) -> Any:
        from replication.envs.tasks import ClassicTask

        return ClassicTask(name, seeds)

    def greedy(params: Any, taken: list[dict], n: int) -> Any:
        from replication.envs.greedy import classic_returns

        return classic_returns(name, params, taken, n)

    return EnvSpec(make, task, _time_limit(CLASSIC_IDS[name]),
                   lambda method: _classic_defaults(name), greedy)


def _time_limit(gym_id: str) -> int:
    import gymnasium

    return int(gymnasium.spec(gym_id).max_episode_steps)


register_env("cartpole", EnvSpec(_cartpole_make, _cartpole_task, _time_limit("CartPole-v1"),
                                 greedy=_cartpole_greedy))
register_env("highway", EnvSpec(_highway_make, _highway_task, 40, _highway_defaults,
                                greedy=_highway_greedy, env_ids=tuple(HIGHWAY_IDS)))
for _name in CLASSIC_IDS:
    register_env(_name, _classic_spec(_name))
