"""Exact accelerated rewrites of other libraries' code: openTSNE's Barnes-Hut descent compiled
(`tsne_descent`), and numba loops for the DQN's Adam step and CartPole's vector step (`kernels`).
Each computes the same bits as the code it replaces, and is tested against it."""
