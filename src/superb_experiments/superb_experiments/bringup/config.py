"""The real rig's parameter files, one per node, and the check that a file loads into its node.

Each file is installed with the package of its node's side: the drivers' files with
superb_drivers (``share/superb_drivers/config/drives.yaml``, the same file the commissioning
check reads, and ``loadcell_node.yaml``; the calibration is ``loadcells.yaml``), the lab side's
with superb_experiments (``share/superb_experiments/config/{kinematics_node,recorder,
sequencer,live_view}.yaml``). From a checkout without an install they are found in
``src/<package>/config``.

:func:`check_params_file` builds the node in this process (no hardware is opened: the driver
nodes are lifecycle nodes and touch their devices only when configured) with the file as its
parameters, and lists every key that is not a declared parameter and every value the node
refuses. ``python -m superb_experiments.bringup.config NODE FILE`` runs it in a process of its
own (the tests do; a node class reads the process' ROS arguments).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

#: node name -> (package, file in the package's config/)
RIG_FILES: dict[str, tuple[str, str]] = {
    "drive_node": ("superb_drivers", "drives.yaml"),
    "loadcell_node": ("superb_drivers", "loadcell_node.yaml"),
    "kinematics_node": ("superb_experiments", "kinematics_node.yaml"),
    "recorder": ("superb_experiments", "recorder.yaml"),
    "sequencer": ("superb_experiments", "sequencer.yaml"),
    "live_view": ("superb_experiments", "live_view.yaml"),
}


def rig_params_file(node: str) -> Path:
    """The installed parameter file of ``node`` (the source tree's as a fallback)."""
    package, name = RIG_FILES[node]
    try:
        from ament_index_python.packages import get_package_share_directory

        path = Path(get_package_share_directory(package)) / "config" / name
        if path.is_file():
            return path
    except (ImportError, LookupError, ValueError):
        pass
    return Path(__file__).resolve().parents[3] / package / "config" / name


def _factories() -> dict[str, Callable[[], Any]]:
    from superb_drivers.drive_node.node import DriveNode
    from superb_drivers.loadcell_node.node import LoadCellNode
    from superb_kinematics.kinematics_node.node import KinematicsNode

    from superb_experiments.live_view.node import LiveView
    from superb_experiments.recording.node import Recorder
    from superb_experiments.sequencing.node import Sequencer

    return {"drive_node": DriveNode, "loadcell_node": LoadCellNode,
            "kinematics_node": KinematicsNode, "recorder": Recorder, "sequencer": Sequencer,
            "live_view": LiveView}


def file_keys(path: Path, node: str) -> dict[str, Any]:
    """The ``ros__parameters`` of ``node`` in a ROS parameters file (ValueError: none)."""
    data = yaml.safe_load(path.read_text()) or {}
    section = data.get(node) or data.get(f"/{node}") or data.get("/**")
    if not isinstance(section, dict) or "ros__parameters" not in section:
        raise ValueError(f"{path}: no '{node}: ros__parameters:' section")
    params = section["ros__parameters"] or {}
    if not isinstance(params, dict):
        raise ValueError(f"{path}: {node}.ros__parameters is not a mapping")
    return params


def check_params_file(node: str, path: Path) -> list[str]:
    """Problems of ``path`` as ``node``'s parameters (empty: it loads). Initialises rclpy in
    this process with the file as its parameters: call it once per process."""
    import rclpy

    try:
        keys = file_keys(path, node)
    except (OSError, ValueError, yaml.YAMLError) as exc:
        return [str(exc)]
    problems: list[str] = []
    made: Any = None
    # the default context: the node classes are made as their executables make them
    rclpy.init(args=["check", "--ros-args", "--params-file", str(path)])
    try:
        try:
            made = _factories()[node]()
        except (Exception, SystemExit) as exc:  # the node refused a value: that is the finding
            return [f"{node} refuses {path.name}: {exc}"]
        for key, value in keys.items():
            if not made.has_parameter(key):
                problems.append(f"{key}: not a parameter of {node}")
                continue
            held = made.get_parameter(key).value
            if held != value and not _same(held, value):
                problems.append(f"{key}: the node holds {held!r}, the file says {value!r}")
    finally:
        if made is not None:
            made.destroy_node()
        rclpy.try_shutdown()
    return problems


def _same(held: Any, value: Any) -> bool:
    """A file value as the node holds it (ints for float parameters, sequences as lists)."""
    if isinstance(held, float) and isinstance(value, int):
        return held == float(value)
    try:
        return list(held) == list(value)
    except TypeError:
        return False


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        sys.stderr.write("usage: python -m superb_experiments.bringup.config NODE FILE\n")
        return 2
    problems = check_params_file(args[0], Path(args[1]))
    sys.stdout.write("".join(f"{args[0]}: {p}\n" for p in problems))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
