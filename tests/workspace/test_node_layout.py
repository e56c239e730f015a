"""The node layout rule (docs/architecture.md, "Where a node lives"), checked from the source
with ``ast`` (nothing imported):

- a module that defines a node (a class derived from rclpy's ``Node`` or ``LifecycleNode``, or
  from one of the project's node classes) is in a subpackage of its package that has a
  ``node.py``, never at the package's top level;
- every subpackage with a ``node.py`` has its node class there and the executable's ``main``;
- the ROS-free cores (``CORES``) import no rclpy, directly or inside a function;
- every console script of a node module points at a module of a node subpackage.
"""

from __future__ import annotations

import ast
import configparser
import re
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = sorted(p for p in (ROOT / "src").glob("*/superb_*") if (p / "__init__.py").exists())
#: subpackages (and top-level modules) that are ROS-free libraries: no rclpy in them
CORES = ("superb_drivers/drive", "superb_drivers/loadcell", "superb_drivers/sim",
         "superb_kinematics/*.py")
#: base classes of nodes that are no node of an executable themselves
NODE_BASES = {"superb_drivers/lifecycle/managed.py"}
RCLPY_NODE_BASES = {"Node", "LifecycleNode", "LifecycleNodeMixin"}


def modules(package: Path) -> list[Path]:
    return sorted(p for p in package.rglob("*.py") if "test" not in p.relative_to(package).parts)


def rel(path: Path) -> str:
    """``src/<pkg>/<pkg>/a/b.py`` -> ``<pkg>/a/b.py``."""
    return "/".join(path.relative_to(ROOT / "src").parts[1:])


def node_classes(tree: ast.Module, known: set[str]) -> list[str]:
    bases = RCLPY_NODE_BASES | known
    found = []
    for stmt in tree.body:
        if isinstance(stmt, ast.ClassDef):
            names = {b.id if isinstance(b, ast.Name) else b.attr if isinstance(b, ast.Attribute)
                     else "" for b in stmt.bases}
            if names & bases:
                found.append(stmt.name)
    return found


@cache
def all_node_modules() -> dict[Path, list[str]]:
    """Module -> the node classes it defines (two passes: subclasses of the project's bases)."""
    trees = {m: ast.parse(m.read_text()) for pkg in PACKAGES for m in modules(pkg)}
    known: set[str] = set()
    for m, tree in trees.items():
        if rel(m) in NODE_BASES:
            known.update(node_classes(tree, set()))
    found = {m: node_classes(tree, known) for m, tree in trees.items()}
    return {m: names for m, names in found.items() if names and rel(m) not in NODE_BASES}


def imports_rclpy(path: Path) -> bool:
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import) and any(
                a.name == "rclpy" or a.name.startswith("rclpy.") for a in node.names):
            return True
        if isinstance(node, ast.ImportFrom) and node.module and (
                node.module == "rclpy" or node.module.startswith("rclpy.")):
            return True
    return False


def test_the_rule_finds_the_nodes() -> None:
    """The check sees the nodes it is about (a broken finder would pass everything)."""
    found = {rel(m) for m in all_node_modules()}
    assert {"superb_drivers/drive_node/node.py", "superb_drivers/loadcell_node/node.py",
            "superb_kinematics/kinematics_node/node.py",
            "superb_experiments/recording/node.py"} <= found


def test_every_node_is_in_a_node_subpackage() -> None:
    wrong = []
    for module, names in all_node_modules().items():
        parts = rel(module).split("/")
        if len(parts) < 3 or not (module.parent / "node.py").exists():
            wrong.append(f"{rel(module)}: {names}")
    assert not wrong, f"nodes outside a subpackage with a node.py: {wrong}"


def test_every_node_py_has_a_node_and_main() -> None:
    nodes = all_node_modules()
    for pkg in PACKAGES:
        for node_py in sorted(pkg.glob("*/node.py")):
            tree = ast.parse(node_py.read_text())
            functions = {s.name for s in tree.body if isinstance(s, ast.FunctionDef)}
            assert "main" in functions, f"{rel(node_py)} has no main()"
            assert node_py in nodes, f"{rel(node_py)} defines no node class"


@pytest.mark.parametrize("core", CORES)
def test_the_cores_import_no_rclpy(core: str) -> None:
    package, pattern = core.split("/", 1)
    root = next(p for p in PACKAGES if p.name == package)
    paths = sorted(root.glob(pattern)) if pattern.endswith(".py") else modules(root / pattern)
    assert paths, f"no modules for {core}"
    assert not [rel(p) for p in paths if imports_rclpy(p)]


def test_no_node_or_rclpy_at_a_package_top_level() -> None:
    """Top-level modules of the node packages are cores or helpers, never ROS code."""
    for pkg in PACKAGES:
        if pkg.name == "superb_common":  # the node runner: ROS helpers for every package
            continue
        for module in sorted(pkg.glob("*.py")):
            assert not imports_rclpy(module), f"{rel(module)} imports rclpy at the top level"


def test_console_scripts_of_nodes_point_into_node_subpackages() -> None:
    node_modules = {".".join(rel(m)[:-3].split("/")) for m in all_node_modules()}
    for setup in sorted((ROOT / "src").glob("*/setup.py")):
        text = setup.read_text()
        for name, target in re.findall(r'"([\w-]+) = ([\w.]+):\w+"', text):
            if target in node_modules:
                package, sub = target.split(".")[:2]
                assert (ROOT / "src" / package / package / sub / "node.py").exists(), (
                    f"{name} -> {target}: not in a node subpackage")


def test_mypy_checks_every_node_subpackage() -> None:
    """Every node subpackage is in mypy's ``files`` (docs/testing.md)."""
    config = configparser.ConfigParser()
    config.read(ROOT / "mypy.ini")
    files = [f.strip().rstrip("/") for f in config["mypy"]["files"].split(",") if f.strip()]
    for pkg in PACKAGES:
        for node_py in sorted(pkg.glob("*/node.py")):
            sub = str(node_py.parent.relative_to(ROOT))
            assert any(sub == f or sub.startswith(f + "/") for f in files), (
                f"{sub} is not in mypy.ini files")
