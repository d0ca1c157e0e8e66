"""Every notebook as its users run it: cell by cell in a kernel (``pytest --nbval-lax``), at the
smallest scale its guard accepts, beside the rest of the suite."""

import os
import subprocess
import sys

from replication.experiment.paths import REPO
from replication.tools.notebook import QUICK_ENV, SMALLEST


def test_every_notebook_runs_cell_by_cell_in_a_kernel_at_the_smallest_scale_its_guard_accepts():
    """nbval in a pytest of its own (its cells must share one kernel per notebook, which
    pytest-xdist would split) with ``COVERAGE_DRL_QUICK=smallest``: each declared minimum runs to
    the end, outputs into ``data/quick`` and ``figures/quick``; notebooks that read another's
    outputs come after it, in file order."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST_")}
    done = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider",
                           "-p", "no:xdist", "--nbval-lax", "--nbval-cell-timeout=600", "-q",
                           "notebooks/"], cwd=REPO, env={**env, QUICK_ENV: SMALLEST},
                          capture_output=True, text=True)
    assert done.returncode == 0, (done.stdout + done.stderr)[-20000:]
    assert " passed" in done.stdout and "no tests ran" not in done.stdout, done.stdout[-2000:]
