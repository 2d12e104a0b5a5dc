"""The layer rule, checked: the core never imports ROS, nodes, system or cli; no cycles.

Layers, lowest first: the ROS-free core (engine, signals, bag, identification, control and
the top-level modules), then nodes, then system, then cli and benchmarks. A module may
import its own layer and the ones below, never above; a private module (``_name``) only
from its own package; and no two modules may import each other, directly or through
others. Every import counts, the ones inside functions too: they run as soon as the
function does.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "diesel_ros"
# The ROS-free core, itself in floors: the generic NNSYSID engine under the Diesel
# pipeline and the generic fit (which never import each other), all three under control.
CORE = ("engine", "signals", "bag", "nnsysid", "identification", "fitting", "control")
LAYER = {"engine": 0, "signals": 0, "bag": 0, "nnsysid": 1, "identification": 2,
         "fitting": 2, "control": 3, "nodes": 4, "system": 5, "cli": 6, "benchmarks": 6,
         "testing": 6}
ROS = ("rclpy", "rcl_interfaces", "std_msgs", "rosgraph_msgs", "builtin_interfaces",
       "launch", "launch_ros", "ament_index_python")


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """Absolute names of every module ``path`` imports (relative imports resolved)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = _module_name(path).split(".") if path.is_relative_to(ROOT) else ["x"]
    if path.name != "__init__.py":
        package = package[:-1]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            module = ".".join([*base, *(node.module.split(".") if node.module else [])])
            # `from pkg import mod` imports the submodule pkg.mod when there is one
            subs = {f"{module}.{a.name}" for a in node.names if _is_module(f"{module}.{a.name}")}
            found.update(subs)
            if len(subs) < len(node.names):
                found.add(module)
    return found


def _is_module(name: str) -> bool:
    if not name.startswith("diesel_ros"):
        return False
    rel = Path(*name.split(".")[1:])
    return (ROOT / rel).with_suffix(".py").is_file() or (ROOT / rel / "__init__.py").is_file()


MODULES = {_module_name(p): p for p in sorted(ROOT.rglob("*.py"))}
GRAPH = {name: {m for m in _imports(path) if m.startswith("diesel_ros")}
         for name, path in MODULES.items()}


def _layer(module: str) -> int:
    if module == "diesel_ros.__main__":  # ``python -m diesel_ros`` is the command line
        return LAYER["cli"]
    parts = module.split(".")
    return LAYER.get(parts[1], 0) if len(parts) > 1 else 0


@pytest.mark.parametrize("module", [m for m in MODULES if _layer(m) <= LAYER["control"]])
def test_core_imports_no_ros(module: str) -> None:
    ros = sorted(m for m in _imports(MODULES[module]) if m.split(".")[0] in ROS)
    assert not ros, f"{module} is in the ROS-free core but imports {ros}"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_import_from_a_higher_layer(module: str) -> None:
    higher = sorted(m for m in GRAPH[module] if _layer(m) > _layer(module))
    assert not higher, f"{module} (layer {_layer(module)}) imports higher layers: {higher}"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_private_modules_stay_in_their_package(module: str) -> None:
    for target in GRAPH[module]:
        parts = target.split(".")
        private = [i for i, p in enumerate(parts) if p.startswith("_") and p != "__init__"]
        if private and not module.startswith(".".join(parts[: private[0]]) + "."):
            pytest.fail(f"{module} imports the private {target}")


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components of ``graph`` with more than one module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph.get(v, ()):
            if w not in graph:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = stack[stack.index(v):]
            del stack[stack.index(v):]
            if len(component) > 1:
                cycles.append(sorted(component))

    for module in graph:
        if module not in index:
            visit(module)
    return cycles


def test_no_import_cycles() -> None:
    """Every strongly connected component of the module graph is a single module."""
    assert not _cycles(GRAPH), f"import cycles: {_cycles(GRAPH)}"


def test_the_cycle_finder_sees_a_cycle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(graph) == [["a", "b", "c"]]


def test_the_rule_sees_a_violation(tmp_path: Path) -> None:
    """The checker itself works: a core file importing rclpy is caught."""
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from rclpy.node import Node\n    return Node\n")
    assert "rclpy.node" in _imports(bad)
    rel = tmp_path / "diesel_ros_fake.py"
    rel.write_text("from rclpy import node\n")
    assert {m.split(".")[0] for m in _imports(rel)} == {"rclpy"}
