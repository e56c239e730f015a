"""The simulated rig graph of the end-to-end tests: sim_rig, kinematics_node, recorder, sequencer.

Shared by the sequencer and the analysis tests that run whole experiments on the simulated rig
(marker ``sim_e2e``), and by the benchmarks that run it. The slack below is for the all-Python
simulated rig on a loaded 2-core machine (docs/testing.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from superb_drivers.sim.overrides import cli_args

#: drive_node's values beside sim_drives (the fault-injection benchmarks): the simulation's
#: overrides (superb_drivers.sim.overrides); its cycle's watchdogs are the rig's (lock-stepped).
SIM_SLACK = list(cli_args("drive_node"))
#: The sequencer's values in the simulated graph: the simulation's overrides
#: (superb_drivers.sim.overrides; locks are not among them: each test chooses who confirms).
SEQ_SLACK = list(cli_args("sequencer"))
EXECUTABLES = (("superb_drivers", "sim_rig"), ("superb_kinematics", "kinematics_node"),
               ("superb_experiments", "recorder"), ("superb_experiments", "sequencer"))


def require_executables() -> None:
    """Skip the test when a node of the graph is not built."""
    import pytest

    from tests.harness.ros_graph import resolve_executable

    for package, exe in EXECUTABLES:
        try:
            resolve_executable(package, exe)
        except FileNotFoundError:
            pytest.skip(f"executable {package}/{exe} not built yet")


def start_sim_graph(ros_graph: Any, bags: Path, rig_prefix: Sequence[str] = (),
                    lab_prefix: Sequence[str] = (), *, operator_timeout: float | None = None,
                    as_built: str = "", layout: str = "processes") -> None:
    """Start the simulated rig graph on the test's domain: the rig side with ``rig_prefix``,
    the lab side (kinematics_node, recorder, sequencer) with ``lab_prefix`` (two hosts:
    tests/harness/netns.py).

    ``layout`` "processes" (the rig's, as ``bringup sim``): sim_devices, drive_node (with its
    cyclic process, 1 kHz) and loadcell_node in processes of their own, each driver node with
    the rig's file and the simulation's overrides, bringing itself up; "composed": sim_rig, the
    one-process simulation (500 Hz).

    By default locks are confirmed automatically (the simulation's convenience). With
    ``operator_timeout`` the graph has the real rig's defaults instead: neither drive_node nor
    the sequencer confirms a lock; an operator must (``drive/set_lock confirmed=true``), within
    ``operator_timeout`` s.
    """
    require_executables()
    operator = operator_timeout is not None
    confirm = ["-p", f"auto_confirm_lock:={'false' if operator else 'true'}"]
    plant = ["-p", f"as_built:={as_built}"] if as_built else []
    if layout == "composed":
        # sim_rig gives its drive_node and loadcell_node the simulation's overrides
        ros_graph.start("superb_drivers", "sim_rig", prefix=rig_prefix,
                        ros_args=[*confirm, *plant])
    elif layout == "processes":
        drives, daq = bags.parent / "drives.sock", bags.parent / "daq.sock"
        # (no SCHED_FIFO for the simulated drives beside pytest: tests/harness/sim_drives.py)
        ros_graph.start("superb_drivers", "sim_devices", "--drive-socket", str(drives),
                        "--daq-socket", str(daq), "--realtime", "0", prefix=rig_prefix,
                        ros_args=plant)
        ros_graph.start("superb_drivers", "drive_node", prefix=rig_prefix, ros_args=[
            *driver_args("drive_node"), *confirm, "-p", "interface:=unix-p2p",
            "-p", f"channel:={drives}"])
        ros_graph.start("superb_drivers", "loadcell_node", prefix=rig_prefix, ros_args=[
            *driver_args("loadcell_node"), "-p", "interface:=unix", "-p", f"channel:={daq}"])
    else:
        raise ValueError(f"layout must be 'processes' or 'composed', not {layout!r}")
    # the lab side with the rig's parameter files (then the simulation's overrides)
    ros_graph.start("superb_kinematics", "kinematics_node", prefix=lab_prefix,
                    ros_args=rig_file("kinematics_node"))
    ros_graph.start("superb_experiments", "recorder", prefix=lab_prefix,
                    ros_args=[*rig_file("recorder"), "-p", f"bags_root:={bags}"])
    locks = (["-p", "auto_confirm_locks:=false", "-p", f"operator_timeout:={operator_timeout}"]
             if operator else ["-p", "auto_confirm_locks:=true"])
    ros_graph.start("superb_experiments", "sequencer", prefix=lab_prefix,
                    ros_args=[*rig_file("sequencer"), *SEQ_SLACK, *locks,
                              "-p", f"bags_root:={bags}"])


def driver_args(node: str) -> list[str]:
    """A driver node's file of the real rig, then the simulation's overrides of it."""
    from superb_drivers.sim.overrides import rig_file as driver_file

    return ["--params-file", str(driver_file(node)), *cli_args(node)]


def rig_file(node: str) -> list[str]:
    """``--params-file`` of ``node``'s file of the real rig (superb_experiments' config/)."""
    from superb_experiments.bringup.config import rig_params_file

    return ["--params-file", str(rig_params_file(node))]
