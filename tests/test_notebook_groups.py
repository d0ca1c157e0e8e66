"""``make test`` runs the notebooks on several workers without a study reading a half-written input."""

from notebook_groups import groups


def test_a_notebook_and_every_one_it_reads_share_a_group_named_by_the_first():
    stems = ["00_apc", "05_verdict", "06_agent_coverage", "07_highway_verdict",
             "08_policy_coverage", "09_highway_budget"]
    depends = {"06_agent_coverage": ("05_verdict",), "09_highway_budget": ("07_highway_verdict",),
               "08_policy_coverage": ("05_verdict", "06_agent_coverage")}
    assert groups(stems, depends) == {
        "00_apc": "00_apc", "05_verdict": "05_verdict", "06_agent_coverage": "05_verdict",
        "08_policy_coverage": "05_verdict", "07_highway_verdict": "07_highway_verdict",
        "09_highway_budget": "07_highway_verdict"}


def test_chains_join_through_a_notebook_read_by_two():
    assert groups(["a", "b", "c"], {"c": ("b",), "b": ("a",)}) == {"a": "a", "b": "a", "c": "a"}
    assert groups(["a", "b", "c"], {"a": ("c",), "b": ("c",)}) == {"a": "a", "b": "a", "c": "a"}


def test_a_notebook_outside_this_run_links_nothing():
    assert groups(["a", "c"], {"c": ("b",), "b": ("a",)}) == {"a": "a", "c": "c"}
