"""The layer rule, checked: the core never imports ROS, nodes, system or cli; no cycles.

Layers, lowest first: the ROS-free core, in floors of its own (engine, signals, bag and
the top-level modules; then nnsysid, the generic identification engine; then
identification, the Diesel pipeline, and fitting, the generic fit, which never import
each other; then control), then nodes, then system, then cli, benchmarks and testing. A
module may import its own layer and the ones below, never above; a private module
(``_name``) only from its own package; no module reads a private name (``_x``) that
another module defines, by import or as an attribute; and no two modules may import each
other, directly or through others. Every import counts, the ones inside functions too:
they run as soon as the function does.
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


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _private_names(tree: ast.AST) -> tuple[set[str], list[tuple[int, str]]]:
    """The private names a module defines, and the ones it reads from outside itself.

    Defined: functions, classes, assigned names and assigned attributes (``self._x =``).
    Read from outside: ``from m import _x`` of a name (not a module), and ``obj._x``
    where ``obj`` is not ``self`` or ``cls``.
    """
    defined: set[str] = set()
    read: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            defined.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            defined.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            defined.add(node.attr)
        elif isinstance(node, ast.Attribute) and _private(node.attr):
            if not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
                read.append((node.lineno, node.attr))
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            read += [(node.lineno, a.name) for a in node.names if _private(a.name)
                     and not _is_module(f"{node.module}.{a.name}")]
        elif isinstance(node, ast.ImportFrom):
            read += [(node.lineno, a.name) for a in node.names if _private(a.name)]
    return defined, read


PRIVATE = {name: _private_names(ast.parse(path.read_text(encoding="utf-8")))
           for name, path in MODULES.items()}
DEFINED_BY: dict[str, set[str]] = {}
for _module, (_defined, _) in PRIVATE.items():
    for _name in _defined:
        DEFINED_BY.setdefault(_name, set()).add(_module)
# Private attributes of third-party objects whose names one of our modules happens to
# define too (the checker cannot tell the types apart), each with the reason it is read.
FOREIGN_PRIVATE = {
    # rclpy.Node has no public list of the declared names nor of the overrides given
    ("diesel_ros.nodes.parameters", "_parameters"),
}


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_module_reads_a_private_name_of_another(module: str) -> None:
    defined, read = PRIVATE[module]
    others = [(line, name) for line, name in read if name not in defined
              and DEFINED_BY.get(name, set()) - {module}
              and (module, name) not in FOREIGN_PRIVATE]
    assert not others, (
        f"{module} reads private names of other modules: "
        + ", ".join(f"{name} (line {line}, defined in {sorted(DEFINED_BY[name])})"
                    for line, name in others))


def test_the_private_name_check_sees_a_violation() -> None:
    defined, read = _private_names(ast.parse(
        "from diesel_ros.nnsysid.nnoe import _x\nclass A:\n    def f(self, m):\n"
        "        self._own = m._restart(1)\n        return self._own\n"))
    assert "_own" in defined and "_restart" not in defined
    assert {name for _, name in read} == {"_x", "_restart"}


def test_the_diesel_pipeline_and_the_generic_fit_stay_apart() -> None:
    """identification and fitting share nnsysid, never each other's code.

    The one exception is identification's ``__init__``: it re-exports the names that
    lived there before the split, for code written against the single package.
    """
    for module, imports in GRAPH.items():
        pkg = module.split(".")[1] if "." in module else ""
        other = {"identification": "fitting", "fitting": "identification"}.get(pkg)
        if other is None or module == "diesel_ros.identification":
            continue
        crossing = sorted(m for m in imports if m.split(".")[1:2] == [other])
        assert not crossing, f"{module} imports {crossing}"


def _reexports() -> dict[str, set[str]]:
    """Per package ``__init__``, the names it only re-exports from another package."""
    found: dict[str, set[str]] = {}
    for module, path in MODULES.items():
        if path.name != "__init__.py" or module == "diesel_ros":
            continue
        for node in ast.parse(path.read_text(encoding="utf-8")).body:
            if isinstance(node, ast.ImportFrom) and node.level >= 2:
                found.setdefault(module, set()).update(a.asname or a.name for a in node.names)
    return found


REEXPORTS = _reexports()


def _through_reexports(module: str, source: str) -> list[str]:
    """The names ``module`` imports from a package ``__init__`` that only re-exports them."""
    init = module in MODULES and MODULES[module].name == "__init__.py"
    package = module.split(".") if init else module.split(".")[:-1]
    through = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.ImportFrom):
            continue
        base = package[: len(package) - node.level + 1] if node.level else []
        origin = ".".join([*base, *(node.module.split(".") if node.module else [])])
        through += [a.name for a in node.names if a.name in REEXPORTS.get(origin, ())]
    return through


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_module_imports_through_a_compatibility_reexport(module: str) -> None:
    """A name another package's ``__init__`` re-exports is imported where it lives."""
    through = _through_reexports(module, MODULES[module].read_text(encoding="utf-8"))
    assert not through, f"{module} imports {through} through a re-export"


def test_the_reexport_check_sees_a_violation() -> None:
    assert {"NNOE", "fit_model"} <= REEXPORTS["diesel_ros.identification"]
    bad = ("from ..identification import NNOE, load_model\n"
           "from diesel_ros.identification import fpe\n")
    assert _through_reexports("diesel_ros.control.x", bad) == ["NNOE", "fpe"]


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
