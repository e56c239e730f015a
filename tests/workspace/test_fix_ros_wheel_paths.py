"""The build-host path rewrite of the ROS wheels' CMake exports."""

from __future__ import annotations

import importlib.util
import sys
import sysconfig
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def load_fixer():
    spec = importlib.util.spec_from_file_location("fixer", ROOT / "scripts/fix_ros_wheel_paths.py")
    module = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(module)
    return module


def test_rewrites_python_numpy_and_prefix_paths_idempotently(tmp_path: Path) -> None:
    import numpy

    fixer = load_fixer()
    cmake = tmp_path / "share" / "pkg" / "cmake" / "export.cmake"
    cmake.parent.mkdir(parents=True)
    cmake.write_text(
        'INTERFACE_INCLUDE_DIRECTORIES "/opt/python/cp311-cp311/include/python3.11;'
        '/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"\n'
    )
    index = tmp_path / "share" / "ament_index" / "parent_prefix_path" / "pkg"
    index.parent.mkdir(parents=True)
    index.write_text("/opt/python/cp311-cp311")
    assert fixer.fix_tree(tmp_path / "share") == 2
    text = cmake.read_text()
    assert sysconfig.get_paths()["include"] in text and numpy.get_include() in text
    assert "/opt/python" not in text
    assert index.read_text() == sys.prefix
    assert fixer.fix_tree(tmp_path / "share") == 0


def test_the_venv_has_no_build_host_paths_left() -> None:
    share = Path(sys.prefix) / "share"
    offenders = [p for p in share.rglob("*.cmake") if "/opt/python/cp311" in p.read_text()]
    assert offenders == []
