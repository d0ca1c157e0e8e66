"""One numerical code path on every x86-64 CPU with AVX2 and FMA, and a record of the machine.

The libraries under the stored numbers choose their kernels by the CPU they find: MKL (torch's
matrix products), ATen's own vectorized kernels, oneDNN, OpenBLAS (numpy's and scipy's, under
t-SNE's initialization and neighbour search), numpy's own ufunc loops (on an AVX-512 CPU its
float64 ``exp``, ``log``, ``power``, ``arctan2``, ``arcsin`` and ``tan`` take Intel SVML kernels
that round otherwise than the AVX2 loops; highway-env's kinematics call them) and numba's
compile target. Kernels for other instruction sets round differently, and DQN turns a last-bit
difference into other episodes, so the same seed gave other numbers on another CPU. `pin`
fixes every one of them to its AVX2 code path through the variables of `PINNED`, which each
library reads once, when it loads:
`replication` calls it on import, before it loads any of them, and `make` exports the same
values, so notebooks, the CLI, pools and dask workers started from it compute alike.

Limits: the guarantee covers x86-64 CPUs with AVX2 and FMA (Intel documents MKL's AVX2 branch
for its own CPUs; on an AMD EPYC its default path was measured to be that branch). On a CPU
without them, or another architecture, nothing is pinned (the pinned kernels would not run there)
and results are valid but not byte-identical to the committed ones; `pin` says so once.
"""

from __future__ import annotations

import os
import platform
import sys
import warnings
from typing import Any

__all__ = ["PINNED", "UNPINNED_ENV", "pin", "machine", "supported", "cpu_flags",
           "CodePathWarning"]

UNPINNED_ENV = "COVERAGE_DRL_UNPINNED"
"""Set to 1 to leave every library on the path it picks for this CPU (to measure what the
pinning costs, `benchmarks/codepaths.py`); results then differ from the committed ones."""

PINNED = {
    "MKL_CBWR": "AVX2",
    "ATEN_CPU_CAPABILITY": "avx2",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
    "OPENBLAS_CORETYPE": "Haswell",
    "NUMBA_CPU_NAME": "haswell",
    "NPY_DISABLE_CPU_FEATURES": "X86_V4,AVX512_ICL,AVX512_SPR",
}
"""variable -> the value that selects the AVX2 (Haswell) code path of its library. For numpy:
its dispatch targets above the AVX2 level (x86-64-v3), as numpy 2.4 names them (a target the
CPU lacks is ignored), so its ufuncs stay on their X86_V3 loops."""

LOADS = {"MKL_CBWR": "torch", "ATEN_CPU_CAPABILITY": "torch", "ONEDNN_MAX_CPU_ISA": "torch",
         "OPENBLAS_CORETYPE": "numpy", "NUMBA_CPU_NAME": "numba",
         "NPY_DISABLE_CPU_FEATURES": "numpy"}
"""variable -> the module whose import reads it (after that, setting it changes nothing)."""

DECIDES_BYTES = ("OPENBLAS_CORETYPE", "NUMBA_CPU_NAME", "NPY_DISABLE_CPU_FEATURES")
"""The pins that still decide a stored byte: OpenBLAS (t-SNE's initialization and neighbour
search), numba's target (the compiled kernels of `replication.fast`) and numpy's ufunc loops
(highway-env's own code where the rewrites do not apply, and its equality with the rewrites,
which call the C library's functions as the pinned loops do). Torch's three (MKL, ATen, oneDNN) are set too but no longer decide
one: the DQN's products and square root have a fixed order of their own (`replication.matmul`,
checked by ``tests/test_digests.py``), so one of them set otherwise or too late is not warned
about."""

REQUIRED_FLAGS = ("avx2", "fma")


class CodePathWarning(UserWarning):
    """The pinned code paths are not (all) in effect: results may differ from the committed ones."""


def cpu_flags() -> set[str]:
    """The CPU's feature flags (``/proc/cpuinfo``; empty where it cannot be read)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def supported() -> bool:
    """Whether this is an x86-64 CPU with AVX2 and FMA, where the pinned paths run."""
    return platform.machine() in ("x86_64", "AMD64") and set(REQUIRED_FLAGS) <= cpu_flags()


def pin() -> list[str]:
    """Set each variable of `PINNED` that is unset, before its library loads; return (and warn
    once with) what is not in effect: a CPU without AVX2/FMA, a variable the environment sets to
    another value (kept: the user or the machine chose it), or one whose library was imported
    before `replication`."""
    if os.environ.get(UNPINNED_ENV, "") not in ("", "0"):
        problems = [f"{UNPINNED_ENV} is set: no code path is pinned"]
    elif not supported():
        problems = [f"this CPU ({platform.machine()}) lacks {'/'.join(REQUIRED_FLAGS)}: no code "
                    "path is pinned, so results are valid but not byte-identical to the "
                    "committed ones"]
    else:
        problems = _pin_each()
    if problems and not getattr(pin, "_warned", False):
        pin._warned = True  # type: ignore[attr-defined]
        warnings.warn("results may differ from the committed ones: " + "; ".join(problems),
                      CodePathWarning, stacklevel=2)
    return problems


def _pin_each() -> list[str]:
    """Set every unset variable of `PINNED` whose library is not loaded yet; what of
    `DECIDES_BYTES` is not in effect, one phrase per cause."""
    overridden, late = [], {}
    for name, value in PINNED.items():
        current = os.environ.get(name)
        if current is None and LOADS[name] not in sys.modules:
            os.environ[name] = value
        elif name not in DECIDES_BYTES or current == value:
            continue
        elif current is not None:
            overridden.append(f"{name}={current} (pinned: {value})")
        else:
            late.setdefault(LOADS[name], []).append(f"{name}={value}")
    problems = [f"{module} was imported before replication, so {', '.join(names)} cannot take "
                f"effect: import replication first" for module, names in late.items()]
    if overridden:
        problems.append(f"the environment sets {', '.join(overridden)}: unset it")
    return problems


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _numpy_simd() -> list[str]:
    """The dispatch targets numpy's ufunc loops use here (its baseline, then those in effect;
    what ``np.show_runtime`` reports), or [] where this numpy does not say."""
    try:
        from numpy._core import _multiarray_umath as umath

        return [*umath.__cpu_baseline__,
                *(f for f in umath.__cpu_dispatch__ if umath.__cpu_features__.get(f))]
    except (ImportError, AttributeError):
        return []


def machine() -> dict[str, Any]:
    """What computed a result: the CPU, its relevant ISA flags, the pinned variables in effect,
    each BLAS library with the kernel it uses (threadpoolctl), numpy's SIMD targets, torch's
    kernel capability and build, and the thread counts."""
    import threadpoolctl
    import torch

    flags = cpu_flags()
    blas = [{k: info.get(k) for k in ("internal_api", "prefix", "version", "architecture",
                                      "num_threads")}
            for info in threadpoolctl.threadpool_info()]
    return {"cpu": _cpu_model(), "architecture": platform.machine(),
            "isa": sorted(f for f in flags if f in ("sse4_2", "avx", "avx2", "fma", "avx512f",
                                                     "avx512_vnni", "avx512_bf16"))
            if flags else [], "cores": os.cpu_count(),
            "pinned": {name: os.environ.get(name) for name in PINNED},
            "blas": blas, "numpy_simd": _numpy_simd(),
            "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "torch_threads": torch.get_num_threads(),
            "mkl": torch.backends.mkl.is_available()}


if __name__ == "__main__":  # the pinned variables as VAR=value words, for `env $(...) command`
    print(" ".join(f"{name}={value}" for name, value in PINNED.items()))
