"""Tests of replication.notebook.check_parameters (the papermill parameter guard)."""

import pytest

from replication.notebook import check_parameters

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
