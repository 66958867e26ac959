"""The modules of atrias_pin import in one direction: no module imports one that (directly or through
others) imports it back, counting the imports inside functions (they are dependencies too) and the
package ``__init__`` that importing a submodule runs (importing ``atrias_pin.sim.compiled`` runs
``atrias_pin/sim/__init__.py``). Read from the sources with ``ast``, nothing imported. The root
package's ``__init__`` (the public API, which re-exports the layers) is left out of the ancestors:
every module lies inside it."""

from __future__ import annotations

import ast
from pathlib import Path

import atrias_pin

ROOT = Path(atrias_pin.__file__).parent
PKG = "atrias_pin"


def _modules() -> dict[str, Path]:
    out = {}
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _resolve(module: str, is_package: bool, level: int, name: str | None) -> str:
    base = module.split(".")
    if not is_package:
        base = base[:-1]
    if level > 1:
        base = base[:len(base) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def _edges(modules: dict[str, Path]) -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for mod, path in modules.items():
        is_package = path.name == "__init__.py"
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                target = (_resolve(mod, is_package, node.level, node.module) if node.level
                          else (node.module or ""))
                targets.add(target)
                for a in node.names:  # "from . import compiled": the submodule itself
                    if f"{target}.{a.name}" in modules:
                        targets.add(f"{target}.{a.name}")
        for t in targets:
            if not (t == PKG or t.startswith(PKG + ".")):
                continue
            parts = t.split(".")
            for k in range(2, len(parts) + 1):  # the module and the packages it runs on the way
                name = ".".join(parts[:k])
                if name in modules and name != mod and not mod.startswith(name + "."):
                    graph[mod].add(name)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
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

    import sys

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10000))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_walker_finds_a_planted_circle():
    """The walker itself: a circle through an import inside a function is found."""
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(graph) == [["a", "b", "c"]]
    mods = _modules()
    assert "atrias_pin.sim.compiled" in mods and "atrias_pin.control" in mods
    edges = _edges(mods)
    # an import inside a function counts: control._compiled loads the core in one
    assert "atrias_pin.compiled_core" in edges["atrias_pin.control._compiled"]


def test_no_import_circles():
    cycles = _cycles(_edges(_modules()))
    assert cycles == [], "\n".join(" <-> ".join(c) for c in cycles)
