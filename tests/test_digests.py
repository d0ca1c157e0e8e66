"""The cross-machine check: the reference computation (`replication.tools.digests`) gives the digests
committed from the developers' machine, and the pinned code paths are what hold them."""

import json
import os
import re
import subprocess
import sys
import warnings

import pytest

from replication.experiment import codepaths
from replication.tools.digests import REFERENCE, compute, first_difference
from replication.experiment.paths import REPO

COMMITTED = json.loads(REFERENCE.read_text())
FAST = ("mountaincar/baseline", "highway/coverage")

# Another value of each pinned variable that every x86-64 CPU allows, and whether changing it
# changes a stored byte of the fast parts, compared with the same parts computed on this machine
# under the pinned values (never with another machine's digests). OpenBLAS computes highway-env's
# geometry and t-SNE's initialization; MKL reaches no stored number (the DQN's products and square
# roots are `replication.matmul`'s), nor do ATen's, numba's and oneDNN's kernels (all the ops they
# run are exact in any vector width): they are pinned so that none can start to. numpy's own
# choice ("": nothing disabled) no longer moves a stored byte either, AVX-512 or not: the float64
# ``power`` and ``arcsin`` whose AVX-512 SVML loops round otherwise (they moved highway's states)
# are now `replication.fast.traffic`'s calls of the C library; numpy stays pinned so that
# highway-env's own code, the exactness tests' reference, rounds as those calls do.
OTHER = {"MKL_CBWR": ("COMPATIBLE", False), "OPENBLAS_CORETYPE": ("Prescott", True),
         "ATEN_CPU_CAPABILITY": ("default", False), "NUMBA_CPU_NAME": ("generic", False),
         "ONEDNN_MAX_CPU_ISA": ("SSE41", False), "NPY_DISABLE_CPU_FEATURES": ("", False)}


def _fast_digests(**env):
    out = subprocess.run([sys.executable, "-W", "ignore", "-m", "replication.tools.digests",
                          *[a for p in FAST for a in ("--only", p)]], cwd=REPO, check=True,
                         capture_output=True, text=True, env={**os.environ, **env})
    return json.loads(out.stdout)


def test_the_reference_computation_gives_the_committed_digests(tmp_path):
    got = compute(root=tmp_path)
    differs = first_difference(COMMITTED["digests"], got)
    assert differs is None, (
        f"{differs} differs from the committed digest: this machine does not reproduce the "
        f"developers' bytes.\n  committed on: {COMMITTED['machine']}\n  this machine: "
        f"{codepaths.machine()}")


def test_every_pinned_variable_is_covered_and_set():
    assert set(OTHER) == set(codepaths.PINNED)
    if codepaths.supported():
        assert {k: os.environ.get(k) for k in codepaths.PINNED} == codepaths.PINNED


def test_numpy_runs_no_loop_above_the_avx2_level():
    if not codepaths.supported():
        pytest.skip("no code path is pinned on this CPU")
    disabled = set(codepaths.PINNED["NPY_DISABLE_CPU_FEATURES"].split(","))
    in_effect = codepaths.machine()["numpy_simd"]
    assert "X86_V3" in in_effect and not disabled & set(in_effect), in_effect


@pytest.fixture(scope="module")
def fast_digests():
    """The fast parts' digests on this machine under the pinned values (``None``) and with each
    pinned variable of `OTHER` at its other value, each in a fresh process, as many at once as
    there are cores (each process computes on one thread)."""
    from concurrent.futures import ThreadPoolExecutor

    runs = {None: codepaths.PINNED, **{name: {name: value} for name, (value, _) in OTHER.items()}}
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        futures = {name: pool.submit(_fast_digests, **env) for name, env in runs.items()}
    return {name: future.result() for name, future in futures.items()}


@pytest.mark.parametrize("name", sorted(OTHER))
def test_changing_a_pinned_variable_by_hand_changes_the_digests_it_holds(name, fast_digests):
    value, holds = OTHER[name]
    got, pinned_here = fast_digests[name], fast_digests[None]
    changed = [k for k in got if got[k] != pinned_here[k]]
    assert bool(changed) == holds, (name, value, changed)


def test_the_makefile_exports_the_pinned_values():
    text = (REPO / "Makefile").read_text()
    exported = dict(re.findall(r"^export (\w+) \?= (\S+)$", text, re.M))
    assert exported == codepaths.PINNED


def _import_after(first: str, **env) -> str:
    clean = {k: v for k, v in os.environ.items() if k not in codepaths.PINNED}
    out = subprocess.run([sys.executable, "-c", f"import {first}; import replication"], cwd=REPO,
                         capture_output=True, text=True, env={**clean, **env})
    return out.stderr


def test_a_library_imported_first_is_named_with_what_to_do_in_one_line():
    said = _import_after("numpy")
    (line,) = [l for l in said.splitlines() if "CodePathWarning" in l]
    assert "numpy was imported before replication, so OPENBLAS_CORETYPE=Haswell, " in line
    assert "NPY_DISABLE_CPU_FEATURES" in line and line.endswith("import replication first")
    assert "MKL" not in said and "ATEN" not in said and len(line) < 300


def test_a_pin_that_still_decides_a_byte_set_otherwise_is_kept_and_named():
    said = _import_after("os", NUMBA_CPU_NAME="generic")
    assert "the environment sets NUMBA_CPU_NAME=generic (pinned: haswell): unset it" in said


def test_torchs_pins_no_longer_decide_a_byte_and_are_not_warned_about():
    # the DQN's products have an order of their own (replication.matmul): the MKL branch does
    # not reach a stored number (the probe's line is the same under AVX2 and COMPATIBLE)
    assert set(codepaths.DECIDES_BYTES) < set(codepaths.PINNED)
    said = _import_after("os", MKL_CBWR="COMPATIBLE", ATEN_CPU_CAPABILITY="default")
    assert "CodePathWarning" not in said


def test_pinning_sets_what_is_unset_and_warns_once(monkeypatch):
    for name in codepaths.PINNED:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(codepaths, "supported", lambda: True)
    monkeypatch.setattr(codepaths.pin, "_warned", False, raising=False)
    monkeypatch.setattr(codepaths, "LOADS", {k: "no_such_module" for k in codepaths.PINNED})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert codepaths.pin() == []
    assert {k: os.environ[k] for k in codepaths.PINNED} == codepaths.PINNED


def test_a_cpu_without_avx2_pins_nothing_and_says_so(monkeypatch):
    for name in codepaths.PINNED:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(codepaths, "supported", lambda: False)
    monkeypatch.setattr(codepaths.pin, "_warned", False, raising=False)
    with pytest.warns(codepaths.CodePathWarning, match="no code path is pinned"):
        problems = codepaths.pin()
    assert problems and not any(k in os.environ for k in codepaths.PINNED)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        codepaths.pin()  # once only
