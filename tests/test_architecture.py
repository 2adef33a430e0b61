"""The package's import graph: no cycle between modules, and every import points down the data flow
that the package docstring describes (imports inside functions and under TYPE_CHECKING count too)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import monobino

SRC = Path(monobino.__file__).resolve().parent
LAYERS = (
    ("monobino", "errors", "threads", "atomic", "cache"),
    ("rig",),
    ("io",),
    ("reproject",),
    ("structured_light",),
    ("simulate",),
    ("stereo",),
    ("datasets",),
    ("pipeline",),
    ("kernels",),
    ("evaluation",),
    ("training", "spacetime"),
    ("results",),
    ("runs", "demo"),
    ("cli",),
)
"""Bottom to top: a module may import from its own layer's package or from a lower layer."""


def _module_name(path: Path, src: Path) -> str:
    parts = ("monobino",) + path.relative_to(src).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph(src: Path = SRC) -> dict[str, set[str]]:
    """``{module: the monobino modules it imports}`` from the source files' syntax trees."""
    files = {_module_name(p, src): p for p in src.rglob("*.py")}
    graph = {}
    for name, path in files.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        found = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([node.module] if node.module else []))
                for a in node.names:  # ``from pkg import module`` names a module
                    found.add(f"{base}.{a.name}" if f"{base}.{a.name}" in files else base)
        graph[name] = {m for m in found if m in files and m != name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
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


def layer(module: str) -> int:
    top = module.split(".")[1] if "." in module else "monobino"
    return next(i for i, names in enumerate(LAYERS) if top in names)


def upward(graph: dict[str, set[str]]) -> list[str]:
    """Imports from a higher layer, or sideways into another package of the same layer."""
    bad = []
    for a, targets in graph.items():
        for b in targets:
            pa, pb = (m.split(".")[1] if "." in m else "monobino" for m in (a, b))
            if layer(b) > layer(a) or (layer(b) == layer(a) and pa != pb and layer(a) > 0):
                bad.append(f"{a} -> {b}")
    return sorted(bad)


def test_the_import_graph_has_no_cycle_and_points_down_the_data_flow():
    graph = import_graph()
    assert len(graph) > 60 and "monobino.pipeline" in graph["monobino.cli"]
    assert cycles(graph) == []
    assert upward(graph) == []
    every_package = {m.split(".")[1] for m in graph if "." in m}
    assert every_package == {name for names in LAYERS for name in names} - {"monobino"}


def test_the_graph_checks_find_a_cycle_and_an_upward_import(tmp_path):
    # The checks themselves: a planted cycle and a planted upward import are reported.
    pkg = tmp_path / "monobino"
    for rel, text in {"__init__.py": "", "rig/__init__.py": "from monobino.io import x\n",
                      "io/__init__.py": "def f():\n    from monobino.rig import y\n",
                      "cli.py": "from .rig import z\n"}.items():
        (pkg / rel).parent.mkdir(parents=True, exist_ok=True)
        (pkg / rel).write_text(text)
    graph = import_graph(pkg)
    assert graph["monobino.cli"] == {"monobino.rig"}
    assert cycles(graph) == [["monobino.io", "monobino.rig"]]
    assert upward(graph) == ["monobino.rig -> monobino.io"]


HISTORY = re.compile(r"\d(?:\.\d+)?\s*%?\s*(?:→|->)\s*\d|\bseeds? \d{2,}|\d+\.\d+\s?%|\bBad2 \d|"
                     r"\bfrom \d+(?:\.\d+)?%? to \d|\b\d+(?:\.\d+)? s instead of")
"""What a measurement's history looks like in text: "12.39 → 10.96", "seeds 1000–1005", "0.7%"."""


def docstrings(src: Path = SRC):
    """``(file, line, text)`` of every module, class, function and attribute docstring under ``src``
    (field docstrings are what ``--help`` prints)."""
    for path in sorted(src.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            body = getattr(node, "body", None)
            for stmt in body if isinstance(body, list) else ():
                if isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant) and isinstance(stmt.value.value, str):
                    yield path.relative_to(src.parent), stmt.lineno, stmt.value.value


def test_no_docstring_carries_a_measurement_or_a_seed():
    # Measured figures and their history live in docs/ (decisions, benchmarks) and the model card.
    hits = [f"{p}:{line}: {m.group(0)!r}" for p, line, text in docstrings() for m in HISTORY.finditer(text)]
    assert hits == []
    for history in ("Bad2 9.1", "12.39 → 10.96", "seeds 1000–1005", "0.7% of them", "from 13.47 to 9.09"):
        assert HISTORY.search(history), history
    assert not HISTORY.search("a 27×27 window, sigma 0.5 px, 10% of the pixels, x -> x + d, seed 3")
