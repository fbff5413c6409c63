"""The import graph of the kit: no circles, and no arrow pointing up the layers.

Layers, bottom to top: capture -> t2f -> sim / drivers -> the live app (sim.live).  A module
may import its own package and any lower layer; sim and drivers are siblings (only the live
app joins them); nothing outside t2f.cli imports the commands, except the live app.  Imports
inside functions count too: a lazy import is still an arrow.
"""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("capture", "t2f", "sim", "drivers")


def layer(module: str) -> int:
    if module == "sim.live" or module.startswith("sim.live."):
        return 3
    return {"capture": 0, "t2f": 1, "sim": 2, "drivers": 2}[module.split(".")[0]]


def import_graph() -> dict[str, set[str]]:
    mods = {}
    for p in ROOT.rglob("*.py"):
        rel = p.relative_to(ROOT)
        if rel.parts[0] not in PACKAGES:
            continue
        name = ".".join(rel.with_suffix("").parts)
        mods[name.removesuffix(".__init__")] = p
    graph = {}
    for name, p in mods.items():
        out = set()
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.Import):
                out.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                out.add(node.module)
                out.update(f"{node.module}.{a.name}" for a in node.names)
        graph[name] = {m for m in out if m in mods and m != name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def upward_arrows(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    bad = []
    for a, targets in graph.items():
        for b in targets:
            pa, pb = a.split(".")[0], b.split(".")[0]
            if layer(b) > layer(a) or (layer(b) == layer(a) and pa != pb):
                bad.append((a, b))
            elif b.startswith("t2f.cli") and not a.startswith("t2f.cli") and layer(a) < 3:
                bad.append((a, b))                   # a library reaching into a command
    return sorted(bad)


def test_the_import_graph_has_no_circles():
    assert cycles(import_graph()) == []


def test_no_module_imports_a_higher_layer():
    g = import_graph()
    assert len(g) > 100                          # the real tree was read
    assert upward_arrows(g) == []


def test_the_checker_sees_a_circle_and_an_upward_arrow():
    g = {"capture.a": {"t2f.b"}, "t2f.b": {"t2f.c"}, "t2f.c": {"t2f.b"}, "t2f.evaluation.x": {"t2f.cli.y"},
         "t2f.cli.y": set(), "sim.live.cli": {"drivers.z", "t2f.cli.y"}, "drivers.z": set()}
    assert cycles(g) == [["t2f.b", "t2f.c"]]
    assert upward_arrows(g) == [("capture.a", "t2f.b"), ("t2f.evaluation.x", "t2f.cli.y")]
