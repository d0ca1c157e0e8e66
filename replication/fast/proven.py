"""What each exact rewrite was proven against, and the switch that turns them all off.

Each rewrite computes the same bits as another library's code, proven by tests against one
installed version of it (and, for the compiled t-SNE descent, one architecture: the openTSNE
wheel's machine code was read to replicate its fused multiply-adds). After an upgrade a rewrite
would keep running and only a test run would show that it drifted, so `enabled` checks, once per
rewrite, that the installed version (and architecture) is the proven one; otherwise the caller
falls back to the library's own code, with one `RewriteWarning` naming the version.
``COVERAGE_DRL_NO_REWRITES=1`` turns every rewrite off (the results must not change: they are
exact; `tests/test_proven.py` checks a sweep's stored bytes both ways).
"""

from __future__ import annotations

import os
import platform
import warnings
from dataclasses import dataclass
from importlib import metadata

__all__ = ["PROVEN", "SWITCH", "Proof", "enabled", "RewriteWarning"]

SWITCH = "COVERAGE_DRL_NO_REWRITES"
"""Set to 1 to run every library's own code instead of our exact rewrites of it."""


class RewriteWarning(UserWarning):
    """A rewrite is off because the installed library is not the version it was proven against."""


@dataclass(frozen=True)
class Proof:
    """One rewrite: the distribution and version (and architecture) its tests prove it against."""

    package: str
    """The distribution whose code it replaces (as pip names it)."""
    version: str
    """The version its equality tests were run against."""
    what: str
    """What it replaces, for the warning."""
    architecture: str | None = None
    """The machine architecture it was proven on, where the replaced code is compiled for one."""


PROVEN = {
    "tsne_descent": Proof("openTSNE", "1.0.4", "openTSNE's Barnes-Hut gradient descent "
                          "(replication.fast.tsne_descent)", architecture="x86_64"),
    "highway": Proof("highway-env", "1.12.1", "highway-env's road, vehicles and kinematic "
                     "observation (replication.fast.highway)"),
    "cartpole_step": Proof("gymnasium", "1.4.0", "CartPoleVectorEnv.step "
                           "(replication.fast.gymnasium.cartpole_vector_step)"),
    "adam": Proof("torch", "2.13.0", "torch's Adam arithmetic "
                  "(replication.fast.kernels.adam, in dqn_step)"),
    "backward": Proof("torch", "2.13.0", "autograd's backward of the DQN "
                      "(replication.fast.kernels.dqn_step, aten op signatures)"),
    "knn_tree": Proof("scikit-learn", "1.9.1", "openTSNE's neighbour query in reference "
                      "placement (replication.fast.neighbors; reads scikit-learn's private "
                      "_fit_method)"),
}
"""rewrite -> what it was proven against."""

_DECIDED: dict[str, bool] = {}


def _installed(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def enabled(name: str) -> bool:
    """Whether rewrite `name` (a key of `PROVEN`) runs: not switched off (`SWITCH`), and the
    installed package and architecture are the proven ones (decided once per process; a
    mismatch warns once, naming the versions)."""
    if os.environ.get(SWITCH, "") not in ("", "0"):
        return False
    if name not in _DECIDED:
        proof = PROVEN[name]
        installed, machine = _installed(proof.package), platform.machine()
        # a local build label (torch's "+cpu") names the build, not other code
        public = installed.split("+")[0] if installed else None
        ok = public == proof.version and proof.architecture in (None, machine)
        if not ok:
            found = f"{proof.package} {installed}" + (f" on {machine}" if proof.architecture
                                                       else "")
            warnings.warn(f"replication: {proof.what} was proven against {proof.package} "
                          f"{proof.version}" + (f" on {proof.architecture}" if proof.architecture
                                                else "") + f", found {found}: running the "
                          "library's own code instead (same results, slower)", RewriteWarning,
                          stacklevel=2)
        _DECIDED[name] = ok
    return _DECIDED[name]
