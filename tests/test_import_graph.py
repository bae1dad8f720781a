"""The package's import structure (issue 19): ``uavrel/`` never imports ``agents/`` (the process
entry points), and no two modules of ``uavrel/`` import each other in a cycle.

Read from the source with :mod:`ast`, every ``import`` statement counted, at module level or
inside a function alike (a lazy import still ties the two modules together).
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx

ROOT = Path(__file__).resolve().parents[1]


def _module(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _imports(path: Path, mod: str) -> set[str]:
    out: set[str] = set()
    pkg = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                base = ".".join([*up, base] if base else up)
            out.add(base)
            out.update(f"{base}.{a.name}" for a in node.names)     # `from pkg import module`
    return out


def import_graph(package: str = "uavrel") -> nx.DiGraph:
    files = {_module(p): p for p in (ROOT / package).rglob("*.py")}
    g = nx.DiGraph()
    g.add_nodes_from(files)
    for mod, path in files.items():
        for target in _imports(path, mod):
            if target in files and target != mod:
                g.add_edge(mod, target)
            elif target.split(".")[0] == "agents":
                g.add_edge(mod, target)
    return g


def test_uavrel_does_not_import_agents() -> None:
    g = import_graph()
    bad = sorted((a, b) for a, b in g.edges if b.split(".")[0] == "agents")
    assert not bad, bad


def test_no_import_cycle_inside_uavrel() -> None:
    g = import_graph()
    # a package's __init__ importing its own modules is not a cycle between concepts
    g.remove_edges_from([(a, b) for a, b in list(g.edges) if b.startswith(a + ".")])
    cycles = list(nx.simple_cycles(g))
    assert not cycles, sorted(cycles, key=len)[:5]


def test_the_graph_sees_real_imports() -> None:
    """The check can fail: the reader finds imports that exist (the sim imports the runtime)."""
    g = import_graph()
    assert g.has_edge("uavrel.sim", "uavrel.runtime.agent") and g.has_edge("uavrel.runtime.agent", "uavrel.net.bus")
