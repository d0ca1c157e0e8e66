"""Does numba-compiled scalar math round as numpy's does in highway-env's step?
``python benchmarks/compiled_math.py [--inputs 20000]``.

The premise of a compiled traffic step (issue 50 §1, `benchmarks/highway_profile.py`): every
elementary function highway-env's vehicles call per step (``np.arctan``, ``np.tan``,
``np.cos``, ``np.sin``, ``np.arcsin``, ``np.power`` with exponents 4 and 2, ``np.sqrt``) gives
the same bits compiled by numba as numpy gives on a Python float (what highway-env passes it)
and on an array. Counted on random inputs in this process (numpy's pinned loops,
`replication.experiment.codepaths.PINNED`) and in a child process without
``NPY_DISABLE_CPU_FEATURES`` (numpy free to take its AVX-512 loops where the CPU has them).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import numba
import numpy as np

FUNCTIONS = ("arctan", "tan", "cos", "sin", "arcsin", "power(x, 4)", "power(x, 2)", "sqrt")


@numba.njit(cache=False)
def _compiled(x, out):
    for i in range(x.shape[0]):
        v = x[i]
        out[0, i] = np.arctan(v)
        out[1, i] = np.tan(v)
        out[2, i] = np.cos(v)
        out[3, i] = np.sin(v)
        out[4, i] = np.arcsin(min(max(v, -1.0), 1.0))
        out[5, i] = np.power(abs(v), 4.0)
        out[6, i] = np.power(v, 2)
        out[7, i] = np.sqrt(abs(v))


def _numpy(x: np.ndarray) -> list:
    return [np.arctan(x), np.tan(x), np.cos(x), np.sin(x), np.arcsin(np.clip(x, -1.0, 1.0)),
            np.power(np.abs(x), 4.0), np.power(x, 2), np.sqrt(np.abs(x))]


def differ(n: int) -> dict[str, list[int]]:
    """function -> [compiled != numpy scalar, compiled != numpy array, array != scalar]."""
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.normal(size=n // 2), rng.uniform(-1, 1, size=n // 4),
                        40 * rng.normal(size=n - n // 2 - n // 4)])
    compiled = np.empty((len(FUNCTIONS), n))
    _compiled(x, compiled)
    arrays = _numpy(x)
    scalars = np.array([[float(a) for a in _numpy(np.float64(v))] for v in x]).T
    return {f: [int((compiled[k] != scalars[k]).sum()), int((compiled[k] != arrays[k]).sum()),
                int((arrays[k] != scalars[k]).sum())] for k, f in enumerate(FUNCTIONS)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--inputs", type=int, default=20000, help="random inputs per function")
    parser.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.inputs < 4:
        parser.error(f"--inputs must be at least 4, got {args.inputs}")
    if args.json:
        print(json.dumps(differ(args.inputs)))
        return
    from replication.experiment.provenance import run_header

    env = {k: v for k, v in os.environ.items() if k != "NPY_DISABLE_CPU_FEATURES"}
    free = json.loads(subprocess.run([sys.executable, __file__, "--inputs", str(args.inputs),
                                      "--json"], env=env, check=True, capture_output=True,
                                     text=True).stdout)
    pinned = differ(args.inputs)
    print(run_header(" ".join(["python benchmarks/compiled_math.py", *sys.argv[1:]])))
    print(f"{args.inputs} random inputs per function; numba {numba.__version__}, numpy "
          f"{np.__version__}; `NPY_DISABLE_CPU_FEATURES` here: "
          f"`{os.environ.get('NPY_DISABLE_CPU_FEATURES', '')}`.\n")
    print("| function | compiled vs numpy's scalar, pinned | compiled vs numpy's array, pinned "
          "| compiled vs numpy's scalar / array, unpinned | numpy's array vs its scalar, "
          "unpinned |")
    print("|---|---|---|---|---|")
    for f in FUNCTIONS:
        p, u = pinned[f], free[f]
        print(f"| `{f}` | {p[0]} | {p[1]} | {u[0]} / {u[1]} | {u[2]} |")
    print("\nInputs that round differently, of each function's inputs. Zero in the first two "
          "columns is what a compiled step needs; it then holds only under the pins, which "
          "the step would have to check at run time as `_dot_is_plain` does for the dot.")


if __name__ == "__main__":
    main()
