"""Environments: everything that differs between CartPole, highway-env, MountainCar and Acrobot.

`adapters` owns each env's start-state rules (the box, the abstraction, how a start is applied);
`highway` the highway-env subclasses that place starts, and their exact fast paths; `tasks` runs N
envs side by side for the lockstep learner; `wrappers` is the start loop for one gymnasium env;
`rollouts` the random-policy samples; `greedy` the common greedy evaluation; `sb3` APC of a
stable-baselines3 model.
"""
