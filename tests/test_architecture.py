"""The package structure: no import cycles, controllers that cannot reach into the simulator, small modules.

Imports are read from the source (``ast``), module level and inside functions alike, so a cycle closed by a
function-local import is caught as well.  ``from package import name`` counts as importing the submodule ``name``
when there is one, else the package itself.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from radon.complexity import cc_visit

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("pursuit_env", "baselines", "train")
MAX_LINES = 600
VECENV_CLASSES = {"_BatchedVecEnv", "SharedPursuersVecEnv", "EvaderVecEnv"}  # they own a Simulation


def _modules() -> dict[str, Path]:
    found = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            found[name] = path
    return found


MODULES = _modules()


def _resolve(module: str, path: Path, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    for _ in range(node.level - 1):
        package = package.rpartition(".")[0]
    return f"{package}.{node.module}" if node.module else package


def _imports(module: str, path: Path) -> set[str]:
    """The project modules that ``module`` imports anywhere in its source."""
    targets: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            targets.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(module, path, node)
            for alias in node.names:
                child = f"{base}.{alias.name}"
                targets.add(child if child in MODULES else base)
    return {t for t in targets if t in MODULES and t != module}


GRAPH = {module: _imports(module, path) for module, path in MODULES.items()}


def _cycle_from(start: str) -> list[str] | None:
    """A shortest import path from ``start`` back to itself, if any (breadth first)."""
    parents: dict[str, str] = {}
    frontier = [start]
    while frontier:
        following = []
        for module in frontier:
            for target in sorted(GRAPH[module]):
                if target == start:
                    path = [module]
                    while path[-1] != start:
                        path.append(parents[path[-1]])
                    return [start, *reversed(path[:-1]), start]
                if target not in parents:
                    parents[target] = module
                    following.append(target)
        frontier = following
    return None


def test_graph_sees_the_packages():
    assert {"pursuit_env.environment", "baselines.reference", "train.views"} <= set(MODULES)
    assert "pursuit_env.simulator" in GRAPH["pursuit_env.environment"]


def test_cycle_detection_finds_a_cycle():
    GRAPH["train.plots"].add("train.evaluate")  # evaluate imports plots: a cycle of two, made on purpose
    try:
        assert _cycle_from("train.plots") is not None
    finally:
        GRAPH["train.plots"].discard("train.evaluate")


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_import_cycle(module):
    cycle = _cycle_from(module)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_baselines_do_not_import_the_simulator():
    for module, targets in GRAPH.items():
        if module.startswith("baselines"):
            assert not targets & {"pursuit_env.simulator", "pursuit_env.kernels"}, module


class _Reads(ast.NodeVisitor):
    """Attribute reads that a controller must not make: ``.sim`` (the simulator) anywhere outside the VecEnvs, and
    private attributes of objects other than ``self``/``cls``."""

    def __init__(self) -> None:
        self.classes: list[str] = []
        self.found: list[str] = []

    def visit_ClassDef(self, node: ast.ClassDef) -> None:
        self.classes.append(node.name)
        self.generic_visit(node)
        self.classes.pop()

    def visit_Attribute(self, node: ast.Attribute) -> None:
        owner = node.value.id if isinstance(node.value, ast.Name) else None
        if node.attr == "sim" and not (owner == "self" and self.classes and self.classes[-1] in VECENV_CLASSES):
            self.found.append(f"line {node.lineno}: .sim")
        private = node.attr.startswith("_") and not node.attr.startswith("__")
        if private and owner not in ("self", "cls") and not isinstance(node.value, ast.Call):
            self.found.append(f"line {node.lineno}: .{node.attr}")
        self.generic_visit(node)


@pytest.mark.parametrize("module", sorted(m for m in MODULES if m.startswith(("baselines", "train"))))
def test_controllers_read_no_simulator_and_no_private_attributes(module):
    reads = _Reads()
    reads.visit(ast.parse(MODULES[module].read_text()))
    assert not reads.found, f"{module}: {reads.found}"


def test_reads_check_can_fail():
    reads = _Reads()
    reads.visit(ast.parse("def f(env):\n    return env.sim.zones, env._renderer\n"))
    assert reads.found == ["line 2: .sim", "line 2: ._renderer"]


@pytest.mark.parametrize("module", sorted(MODULES))
def test_modules_are_small(module):
    lines = len(MODULES[module].read_text().splitlines())
    assert lines <= MAX_LINES, f"{module} has {lines} lines (one module one idea: at most about {MAX_LINES})"


def test_functions_are_simple():
    """Cyclomatic complexity (radon's count) at most 15 for every function and method."""
    complex_ones = []
    for module, path in MODULES.items():
        for block in cc_visit(path.read_text()):
            if block.complexity > 15:
                complex_ones.append(f"{module}.{block.fullname} ({block.complexity})")
    assert not complex_ones, complex_ones
