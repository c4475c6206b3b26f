"""Imports point down the layers only, and no module imports itself round a cycle.

The layer order is written once here and once in ``docs/architecture.md``
(a test below checks that the two agree). Every ``import`` of every module
is parsed, including imports inside functions (a lazy import does not make
an upward dependency acceptable); imports under ``if TYPE_CHECKING:`` are
left out, since they do not run.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

import thermo_casadi

PACKAGE_DIR = Path(thermo_casadi.__file__).parent
ROOT = PACKAGE_DIR.name

#: Bottom to top. A module may import its own layer or any layer below it.
LAYERS: list[tuple[str, ...]] = [
    (
        "errors",
        "safepath",
        "cache",
        "config",
        "packaged",
        "serialize",
        "deprecation",
        "interfaces",
        "channels",
        "lm",
        "dataset",
        "plotting",
        "progress",
    ),
    ("model",),
    ("plant", "board", "firmware"),
    ("experiment", "identify", "control", "optimal", "mpc"),
    ("runtime",),
    ("pcr",),
    ("session", "robustness"),
    ("cli", "gui", "demo", "demo_tclab"),
]
LAYER_OF = {unit: i for i, units in enumerate(LAYERS) for unit in units}


def module_name(path: Path) -> str:
    """``thermo_casadi.a.b`` of ``.../thermo_casadi/a/b.py`` (a package is its ``__init__``)."""
    parts = list(path.relative_to(PACKAGE_DIR.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE_DIR.rglob("*.py"))}


def unit_of(module: str) -> str | None:
    """The layer unit of a module: ``thermo_casadi.board.driver`` -> ``board``; the root -> None."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def _type_checking_lines(tree: ast.Module) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.body:
                lines.update(range(child.lineno, (child.end_lineno or child.lineno) + 1))
    return lines


def imports_of(module: str) -> set[str]:
    """The thermo_casadi modules ``module`` imports (resolved to existing modules)."""
    path = MODULES[module]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip = _type_checking_lines(tree)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if getattr(node, "lineno", None) in skip:
            continue
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join([*base, node.module] if node.module else base)
            else:
                target = node.module or ""
            # "from pkg import sub" imports the module pkg.sub when there is one
            names = [f"{target}.{a.name}" if f"{target}.{a.name}" in MODULES else target for a in node.names]
        else:
            continue
        for name in names:
            while name and name not in MODULES:  # "a.b.attr" -> the module "a.b"
                name = name.rpartition(".")[0]
            if name.startswith(ROOT) and name != module:
                found.add(name)
    return found


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    """Module -> the modules it imports (parsed once per worker that runs these tests, not at collection)."""
    return {m: imports_of(m) for m in MODULES}


def test_every_unit_has_a_layer() -> None:
    units = {unit_of(m) for m in MODULES} - {None, "__main__"}
    assert units <= set(LAYER_OF), f"give these a layer in LAYERS: {sorted(units - set(LAYER_OF))}"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_point_down(module: str, graph: dict[str, set[str]]) -> None:
    unit = unit_of(module)
    if unit in (None, "__main__"):  # the package root (version only) and the entry point
        return
    upward = [
        f"{target} (layer {LAYER_OF[unit_of(target)]} {unit_of(target)})"
        for target in sorted(graph[module])
        if unit_of(target) is not None and LAYER_OF[unit_of(target)] > LAYER_OF[unit]
    ]
    assert not upward, f"{module} (layer {LAYER_OF[unit]} {unit}) imports upward: {', '.join(upward)}"


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_circular_imports_between_modules(graph: dict[str, set[str]]) -> None:
    assert _cycles(graph) == []


def test_no_circular_imports_between_units(graph: dict[str, set[str]]) -> None:
    units: dict[str, set[str]] = {}
    for module, targets in graph.items():
        unit = unit_of(module)
        if unit is None:
            continue
        units.setdefault(unit, set()).update(t for t in map(unit_of, targets) if t is not None and t != unit)
    assert _cycles(units) == []


def test_the_checker_sees_an_upward_import(tmp_path: Path) -> None:
    """The parser resolves relative, lazy and ``from pkg import module`` imports."""
    tree_graph = imports_of("thermo_casadi.runtime.prepare")
    assert "thermo_casadi.mpc.controller" in tree_graph  # the factory knows every kind
    assert "thermo_casadi.interfaces" in imports_of("thermo_casadi.mpc.controller")
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_docs_state_the_same_order() -> None:
    text = (PACKAGE_DIR.parent / "docs" / "architecture.md").read_text(encoding="utf-8")
    match = re.search(r"<!-- layers -->\s*```text\n(.*?)```", text, re.S)
    assert match, "docs/architecture.md: the layer block (<!-- layers --> then a text block) is missing"
    documented = [tuple(line.split(":", 1)[1].split()) for line in match.group(1).strip().splitlines()]
    assert documented == LAYERS[::-1]
