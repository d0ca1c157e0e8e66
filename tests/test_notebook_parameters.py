"""Tests of replication.tools.notebook.check_parameters (the papermill parameter guard)."""

import pytest

from replication.tools.notebook import check_parameters

OWN = "episodes = 10  # count\nrate = 0.5\nname = 'x'\nflag = True\n"


def namespace(**values):
    ns = {"episodes": 10, "rate": 0.5, "name": "x", "flag": True}
    ns.update(values)
    return ns


def test_defaults_pass_without_injection():
    assert check_parameters(namespace(), history=["import x", OWN, "check"]) == namespace()


def test_injected_known_parameters_pass():
    injected = "# Parameters\nepisodes = 3\nrate = 1\n"
    ns = namespace(episodes=3, rate=1)
    assert check_parameters(ns, history=[OWN, injected, "check"])["episodes"] == 3


def test_unknown_parameter_is_named():
    injected = "# Parameters\nepisode = 3\n"
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['episode'\]"):
        check_parameters(namespace(episode=3), history=[OWN, injected, "check"])


@pytest.mark.parametrize("name, value", [("episodes", "10"), ("flag", 1), ("rate", "fast"),
                                          ("episodes", 2.5)])
def test_wrong_type_is_named(name, value):
    injected = f"# Parameters\n{name} = {value!r}\n"
    with pytest.raises(ValueError, match=f"parameter {name}="):
        check_parameters(namespace(**{name: value}), history=[OWN, injected, "check"])


def test_misplaced_guard_is_reported():
    with pytest.raises(ValueError, match="right after"):
        check_parameters({}, history=["check"])
    with pytest.raises(ValueError, match="assigns no parameters"):
        check_parameters({}, history=["print(1)", "check"])


def test_a_rule_names_the_parameter_its_bound_and_why():
    from replication.tools.notebook import check_rules

    base = {"runs": 2, "episodes": 10, "k": 5, "references": ["box"], "mode": "reference",
            "env_id": "highway-fast-v0"}
    check_rules(base, "02_highway")
    with pytest.raises(ValueError, match=r"runs=1 is below its minimum 2: intervals"):
        check_rules({**base, "runs": 1}, "02_highway")
    with pytest.raises(ValueError, match=r"episodes=4 is below its minimum 5"):
        check_rules({**base, "episodes": 4}, "02_highway")
    with pytest.raises(ValueError, match=r"references=\['pooled'\] must start with 'box'"):
        check_rules({**base, "references": ["pooled"]}, "02_highway")
    with pytest.raises(ValueError, match=r"references=\['box', 'box'\] must be distinct"):
        check_rules({**base, "references": ["box", "box"]}, "02_highway")
    with pytest.raises(ValueError, match=r"mode='tsne' must be one of"):
        check_rules({**base, "mode": "tsne"}, "02_highway")


def test_bounds_may_name_other_parameters_or_compute_from_them():
    from replication.tools.notebook import check_rules, smallest

    base = {"episodes": 30, "k": 10, "max_embedded": 10, "reference_states": 10}
    with pytest.raises(ValueError, match="episodes=25 is not a multiple of k=10"):
        check_rules({**base, "episodes": 25}, "00_apc")
    low = smallest("04_beyond", {"tasks": ["mountaincar"], "env_steps": 900})
    assert low["k_steps"] == 201 and low["env_steps"] == 201 and low["runs"] == 2
    assert smallest("04_beyond", {"tasks": ["acrobot"]})["k_steps"] == 501


def test_a_declaration_beside_a_parameter_gives_its_rule_and_scales(tmp_path, monkeypatch):
    import json

    from replication.tools import notebook

    cell = ('runs = 50  # seeds; the paper: 50  {quick: 4, tiny: 2, min: 2, max: len(SEEDS), '
            'why: "intervals: need 2"}\n'
            'k = 100  # batch  {min: 1}\n'
            'episodes = 1000  # per run  {min: k, multiple_of: "k"}\n'
            'mode = "a"  # {choices: ("a", "b")}\n')
    nb = {"cells": [{"cell_type": "code", "metadata": {"tags": ["parameters"]},
                     "source": cell}]}
    (tmp_path / "09_x.ipynb").write_text(json.dumps(nb))
    monkeypatch.setattr("replication.experiment.paths.NOTEBOOKS", tmp_path)
    monkeypatch.setattr(notebook, "bound_names", lambda: {"SEEDS": range(50), "len": len})
    assert notebook.scale_values("09_x", "quick") == {"runs": 4}
    assert notebook.scale_values("09_x", "tiny") == {"runs": 2}
    rules = notebook.rules("09_x")
    assert rules["runs"].maximum == 50 and rules["runs"].why == "intervals: need 2"
    assert rules["mode"].choices == ("a", "b")
    with pytest.raises(ValueError, match=r"runs=1 is below its minimum 2: intervals: need 2"):
        notebook.check_rules({"runs": 1, "k": 10, "episodes": 20, "mode": "a"}, "09_x")
    with pytest.raises(ValueError, match="episodes=25 is not a multiple of k=10"):
        notebook.check_rules({"runs": 2, "k": 10, "episodes": 25, "mode": "a"}, "09_x")
    assert notebook.smallest("09_x", {})["episodes"] == 1
    nb["cells"][0]["source"] = "runs = 5  # {minimum: 2}\n"
    (tmp_path / "09_x.ipynb").write_text(json.dumps(nb))
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['minimum'\]"):
        notebook.declarations("09_x")


def test_the_parameter_guard_names_no_notebook():
    """Rules, smoke and test values live in the notebooks: no string in the guard's code (its
    docstrings aside) is a notebook's name."""
    import ast
    import re

    from replication.experiment.paths import REPO

    tree = ast.parse((REPO / "replication" / "tools" / "notebook.py").read_text())
    docstrings = {id(node.body[0].value) for node in ast.walk(tree)
                  if isinstance(node, (ast.Module, ast.FunctionDef, ast.ClassDef)) and node.body
                  and isinstance(node.body[0], ast.Expr)}
    names = [node.value for node in ast.walk(tree) if isinstance(node, ast.Constant)
             and isinstance(node.value, str) and id(node) not in docstrings]
    assert names and not [n for n in names if re.match(r"\d\d_[a-z]", n)]
