"""The notebooks as JupyterLab users run them: widget progress bars, the project's kernel."""

import json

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
