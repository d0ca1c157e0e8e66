"""The package's import graph has no cycle (deferred imports inside functions count too)."""

import ast

from replication.experiment.paths import REPO


def imports() -> dict[str, set[str]]:
    """module -> the `replication` modules it imports, anywhere in its source."""
    out = {}
    for path in sorted((REPO / "replication").rglob("*.py")):
        name = ".".join(path.relative_to(REPO).with_suffix("").parts).removesuffix(".__init__")
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                deps.add(node.module)
                deps.update(f"{node.module}.{a.name}" for a in node.names)
            elif isinstance(node, ast.Import):
                deps.update(a.name for a in node.names)
        out[name] = deps
    return {m: {d for d in deps if d in out and d != m} for m, deps in out.items()}


def cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of `graph`, or None (depth-first search, colours white/grey/black)."""
    state: dict[str, int] = {}

    def visit(node: str, stack: list[str]) -> list[str] | None:
        state[node] = 1
        for dep in sorted(graph[node]):
            if state.get(dep) == 1:
                return stack[stack.index(dep):] + [dep]
            if dep not in state and (found := visit(dep, stack + [dep])):
                return found
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node, [node])):
            return found
    return None


def test_the_cycle_finder_finds_a_cycle():
    assert cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert cycle({"a": {"b"}, "b": set()}) is None


def test_the_package_has_no_import_cycle():
    # the package's __init__ only re-exports its core; an import of a submodule goes through it
    graph = {m: deps - {"replication"} for m, deps in imports().items() if m != "replication"}
    found = cycle(graph)
    assert found is None, " -> ".join(found)


def test_the_readme_map_lists_every_module():
    readme = (REPO / "README.md").read_text()
    modules = [p.relative_to(REPO).as_posix() for p in (REPO / "replication").rglob("*.py")
               if p.name not in ("__main__.py",) and not (p.name == "__init__.py"
                                                          and p.parent.name != "methods")]
    missing = [m for m in modules if f"`{m}`" not in readme]
    assert not missing, f"the README's map lacks {missing}"


def test_every_rewrite_a_fingerprinted_module_calls_is_fingerprinted_too():
    """A rewrite's code decides the bytes its caller stores: a result kind's fingerprint
    (`provenance.CODE`) holds every `replication.fast` module its modules import."""
    from replication.experiment.provenance import CODE

    graph = {m.removeprefix("replication."): {d.removeprefix("replication.") for d in deps}
             for m, deps in imports().items()}
    for kind, modules in CODE.items():
        called = {d for m in modules for d in graph[m] if d.startswith("fast.")}
        assert called - {"fast.proven"} <= set(modules), (kind, called - set(modules))


LAYERS = (
    ("foundation", ("seeding", "validation", "matmul")),
    ("fast", ("fast",)),
    ("core", ("coverage", "starts", "dqn")),
    ("envs, methods", ("envs", "methods")),
    ("experiment", ("experiment",)),
    ("analysis", ("analysis",)),
    ("studies", ("studies",)),
    ("tools", ("tools", "__main__")),
)
"""The package's layers, lowest first: a module imports only its own layer and those below.
The exact rewrites (`fast`) sit below the paper's core because the core calls their seams; a
study sits above the analysis: it declares configs (`experiment`), endpoints over the stored
tables and the statistics of its rows (`analysis`)."""


def layer(module: str) -> int:
    """The index in `LAYERS` of a `replication` module (dotted, with or without the prefix)."""
    top = module.removeprefix("replication.").split(".")[0]
    for index, (_, members) in enumerate(LAYERS):
        if top in members:
            return index
    raise KeyError(f"{module} is in no layer of LAYERS")


def upward(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    """Every import, at module level or inside a function, that points to a higher layer
    (the package root, which pins the code paths and re-exports the core, is exempt)."""
    return sorted((m, d) for m, deps in graph.items() if m != "replication"
                  for d in deps if d != "replication" and layer(d) > layer(m))


def test_the_layer_check_finds_an_upward_import():
    assert upward({"replication.coverage": {"replication.analysis.stats"},
                   "replication.analysis.stats": set()}) == [
        ("replication.coverage", "replication.analysis.stats")]
    assert upward({"replication.tools.cli": {"replication.coverage"}}) == []


def test_every_import_points_down_the_layers():
    found = upward(imports())
    assert not found, "imports up the layers: " + "; ".join(f"{m} -> {d}" for m, d in found)


def test_the_files_scheduled_first_are_test_files_of_the_suite():
    """`conftest.LONGEST_FIRST` names files that exist (a renamed one would silently lose its
    place at the head of the queue)."""
    from conftest import LONGEST_FIRST

    missing = [name for name in LONGEST_FIRST if not (REPO / "tests" / name).exists()]
    assert not missing, missing
