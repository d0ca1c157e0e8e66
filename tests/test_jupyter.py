"""The notebooks as JupyterLab users run them: widget progress bars, the project's kernel."""

import json
import os
import signal

import nbformat

from replication.tools.reproduce import execute_notebook


def test_tqdm_auto_draws_widget_bars_in_the_kernel_without_a_tqdm_warning(tmp_path):
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(
        "import warnings\n"
        "from tqdm import TqdmWarning\n"
        "warnings.simplefilter('error', TqdmWarning)  # tqdm.auto without ipywidgets fails\n"
        "from tqdm.auto import tqdm\n"
        "bar = tqdm(range(3))\n"
        "list(bar)\n"
        "import tqdm.notebook\n"
        "print(isinstance(bar, tqdm.notebook.tqdm))")]
    nb.metadata["kernelspec"] = {"name": "coverage-drl", "display_name": "Python (coverage-drl)",
                                 "language": "python"}
    source, out = tmp_path / "bars.ipynb", tmp_path / "bars.out.ipynb"
    nbformat.write(nb, source)
    execute_notebook(source, {}, out)
    outputs = json.loads(out.read_text())["cells"][0]["outputs"]
    printed = "".join("".join(o.get("text", "")) for o in outputs if o.get("name") == "stdout")
    assert printed.strip() == "True"  # the notebook (widget) bar, not the text fallback
    assert any("application/vnd.jupyter.widget-view+json" in o.get("data", {}) for o in outputs)


def test_make_lab_serves_the_notebooks_as_any_user_through_jupyterlabs_api(tmp_path):
    """`make lab` as this user (root in CI), headless: its server answers JupyterLab's contents
    API with the verdict notebook."""
    import socket
    import subprocess
    import time
    import urllib.request

    from replication.experiment.paths import REPO

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    token = "coverage-drl-test"
    args = (f"--no-browser --port={port} --ServerApp.ip=127.0.0.1 "
            f"--IdentityProvider.token={token} --ServerApp.open_browser=False")
    proc = subprocess.Popen(["make", "-s", "lab", f"LAB_ARGS={args}"], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True, env={**os.environ, "HOME": str(tmp_path)})
    url = f"http://127.0.0.1:{port}/api/contents/05_verdict.ipynb?token={token}&content=0"
    try:
        deadline, answer = time.time() + 180, None  # a loaded CI machine starts it slowly
        while time.time() < deadline and proc.poll() is None:
            try:
                with urllib.request.urlopen(url, timeout=5) as response:
                    answer = json.loads(response.read())
                break
            except OSError:
                time.sleep(0.5)
        assert answer is not None, f"no answer from make lab (exit {proc.poll()})"
        assert answer["type"] == "notebook" and answer["name"] == "05_verdict.ipynb"
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        output = proc.communicate(timeout=30)[0]
    assert f"http://127.0.0.1:{port}/lab" in output  # the URL, printed for the user
