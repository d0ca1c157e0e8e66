"""The API reference (`make site`: ``site/api/``, pdoc): every public name of the modules it
documents has an example, and every example runs as printed (doctests, in a process of their
own: some examples register plug-ins)."""

import importlib
import inspect
import subprocess
import sys

from replication.experiment.paths import REPO
from replication.tools.site import API


def _public(module_name: str) -> list[tuple[str, object]]:
    module = importlib.import_module(module_name)
    return [(n, getattr(module, n)) for n in module.__all__
            if inspect.isclass(getattr(module, n)) or inspect.isfunction(getattr(module, n))]


def test_every_public_name_of_the_reference_has_an_example():
    missing = [f"{m}.{n}" for m in API for n, obj in _public(m) if ">>> " not in (obj.__doc__ or "")]
    assert not missing, f"public names without an example: {missing}"


def test_every_example_of_the_reference_runs_as_printed():
    modules = sorted({inspect.getmodule(obj).__name__ for m in API for _, obj in _public(m)})
    code = ("import doctest, importlib, sys, warnings\nimport replication\n"
            "warnings.simplefilter('ignore')\nfailed = 0\n"
            f"for name in {modules!r}:\n"
            "    result = doctest.testmod(importlib.import_module(name), optionflags="
            "doctest.ELLIPSIS)\n    failed += result.failed\nsys.exit(1 if failed else 0)\n")
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                          text=True, timeout=900)
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-2000:]
