"""The package's import graph: every import of every module (at the top, in a function or
for type checking only) goes to the module's own layer or one above it, so there is no
import circle (python/gnssins/__init__.py lists the layers)."""

from __future__ import annotations

import ast
from pathlib import Path

import gnssins

ROOT = Path(gnssins.__file__).parent

#: The layers, from the foundation down; a module may import from its own and those
#: listed before it. A top-level module is its own entry; a sub-package is one entry.
LAYERS = (
    ("_core", "errors", "units"),
    ("io",),
    ("config", "engine"),
    ("sim", "gnss", "products"),
    ("run",),
    ("tuning",),
    ("commands",),
)
RANK = {name: i for i, names in enumerate(LAYERS) for name in names}


def modules() -> dict[str, Path]:
    out = {}
    for p in sorted(ROOT.rglob("*.py")):
        parts = p.relative_to(ROOT.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


#: The core extension: a module without imports of gnssins.
CORE = "gnssins._core"


def imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The gnssins modules ``name`` imports, wherever in the file."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.add(sub if sub in known else base)
    return {m for m in out if m in known and m != name}


def layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


GRAPH = {n: imports(n, p, {*modules(), CORE}) for n, p in modules().items()} | {CORE: set()}


def test_every_module_has_a_layer():
    # The package itself (its lazy public names) and `python -m gnssins` stand above all.
    free = {"gnssins", "gnssins.__main__"}
    assert {layer(n) for n in GRAPH if n not in free} <= set(RANK)


def test_imports_go_up_the_layers_only():
    wrong = [
        f"{a} -> {b}"
        for a, targets in GRAPH.items()
        if a not in ("gnssins", "gnssins.__main__")
        for b in targets
        if RANK[layer(b)] > RANK[layer(a)]
    ]
    assert wrong == []


def test_no_import_circles():
    state: dict[str, int] = {}
    circles: list[list[str]] = []

    def visit(n: str, path: list[str]) -> None:
        state[n] = 1
        for m in sorted(GRAPH[n]):
            if state.get(m) == 1:
                circles.append([*path[path.index(m) :], m])
            elif m not in state:
                visit(m, [*path, m])
        state[n] = 2

    for n in sorted(GRAPH):
        if n not in state:
            visit(n, [n])
    assert circles == []


def test_the_walk_sees_the_imports():
    """The walker finds what is there (function-level and relative imports included)."""
    assert "gnssins.tuning.tune" in GRAPH["gnssins.commands.cli"]
    assert "gnssins.run.process" in GRAPH["gnssins.tuning.tune"]
    assert "gnssins.io.gnss" in GRAPH["gnssins.io.events"]
