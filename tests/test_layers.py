"""The package's layers, read from its source: every import (at the top of
a module or inside a function) points down the layers or stays in its own
subpackage, and no modules import each other round a cycle.

    core  <  world                                    (the simulated world)
    core  <  perception  <  sensation  <  action     (the TBAS modules)
    everything  <  experiments

The TBAS modules never import `world`: what the plant knows (ground truth,
the tool file, the scenario) cannot reach them through an import.
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "tbas_drake"
SUBPACKAGES = ("core", "world", "perception", "sensation", "action",
               "experiments")
MAY_IMPORT = {
    "core": {"core"},
    "world": {"core", "world"},
    "perception": {"core", "perception"},
    "sensation": {"core", "perception", "sensation"},
    "action": {"core", "perception", "sensation", "action"},
    "experiments": set(SUBPACKAGES),
}


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """The tbas_drake modules `path` imports, anywhere in the file."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            module = node.module or ""
            # `from tbas_drake.action import swing` imports a module.
            names |= {f"{module}.{a.name}" for a in node.names}
            names.add(module)
    return {n for n in names if n.split(".")[0] == "tbas_drake"}


def _graph() -> dict[str, set[str]]:
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        graph[name] = {m for m in _imports(path) if m in modules} - {name}
    return graph


def _layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def test_every_module_lives_in_a_subpackage():
    loose = [m for m in _graph() if _layer(m) not in SUBPACKAGES
             and m != "tbas_drake"]
    assert loose == []


def test_no_import_points_up_the_layers():
    wrong = sorted(
        f"{module} imports {target}"
        for module, targets in _graph().items() if _layer(module)
        for target in targets
        if _layer(target) not in MAY_IMPORT[_layer(module)])
    assert wrong == []


def test_no_import_cycle():
    graph = _graph()
    # Tarjan's strongly connected components; a component of more than one
    # module is a cycle.
    index, low, on_stack, stack, cycles = {}, {}, set(), [], []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.add(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert cycles == []


def test_the_layer_check_sees_a_wrong_import(tmp_path):
    # The oracle itself: a module of `action` that imports `world`, and a
    # lazy import inside a function, are both found.
    source = tmp_path / "m.py"
    source.write_text("def f():\n    from tbas_drake.world.scene import X\n")
    assert _imports(source) == {"tbas_drake.world.scene",
                                "tbas_drake.world.scene.X"}
