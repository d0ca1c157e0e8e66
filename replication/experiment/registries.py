"""Everything a user registers, in one place and one idiom: environments, learners and start
methods, each with ``register_<kind>(name, ...)``, ``<kind>_spec(name)`` (a ValueError names the
registered ones) and ``<kind>s()`` (every registered name).

The registries themselves live beside what they register (`replication.envs.registry`,
`replication.experiment.lockstep`, `replication.methods`); this module is their front door, so a
toy env, learner or start method plugs in without a library edit::

    from replication.experiment.registries import register_env, register_learner, register_method
"""

from __future__ import annotations

from replication.envs.registry import EnvSpec, env_spec, envs, register_env
from replication.experiment.lockstep import LearnerSpec, learner_spec, learners, register_learner
from replication.methods import Method
from replication.methods import method as method_spec
from replication.methods import register as register_method
from replication.methods import registered as methods

__all__ = ["EnvSpec", "register_env", "env_spec", "envs",
           "LearnerSpec", "register_learner", "learner_spec", "learners",
           "Method", "register_method", "method_spec", "methods"]
