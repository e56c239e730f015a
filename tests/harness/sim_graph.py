"""The simulated rig graph of the end-to-end tests: sim_rig, kinematics_node, recorder, sequencer.

Shared by the sequencer and the analysis tests that run whole experiments on the simulated rig
(marker ``sim_e2e``), and by the benchmarks that run it. The slack below is for the all-Python
simulated rig on a loaded 2-core machine (docs/testing.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

#: drive_node timing slack for the simulated drives (hardware defaults: 20 ms RPDO deadline,
#: 100 ms heartbeats).
SIM_SLACK = ["-p", "rpdo_deadline:=0.2", "-p", "drive_heartbeat_timeout:=0.5",
             "-p", "drive_consumer_timeout:=0.5"]
#: Watchdogs of the sequencer: message gaps of ~0.7 s occur on this machine under load.
SEQ_SLACK = ["-p", "drive_timeout:=1.5", "-p", "loadcell_timeout:=1.5", "-p",
             "flush_time:=1.0", "-p", "motion_margin:=20.0"]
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
                    as_built: str = "") -> None:
    """Start the four processes of the simulated rig graph on the test's domain: sim_rig with
    ``rig_prefix``, the others with ``lab_prefix`` (two hosts: tests/harness/netns.py).

    By default locks are confirmed automatically (the simulation's convenience). With
    ``operator_timeout`` the graph has the real rig's defaults instead: neither sim_rig's
    drive_node nor the sequencer confirms a lock; an operator must (``drive/set_lock
    confirmed=true``), within ``operator_timeout`` s.
    """
    require_executables()
    operator = operator_timeout is not None
    ros_graph.start("superb_drivers", "sim_rig", prefix=rig_prefix, ros_args=[
        *SIM_SLACK, "-p", f"auto_confirm_lock:={'false' if operator else 'true'}",
        *(["-p", f"as_built:={as_built}"] if as_built else [])])
    ros_graph.start("superb_kinematics", "kinematics_node", prefix=lab_prefix)
    ros_graph.start("superb_experiments", "recorder", ros_args=["-p", f"bags_root:={bags}"],
                    prefix=lab_prefix)
    locks = (["-p", "auto_confirm_locks:=false", "-p", f"operator_timeout:={operator_timeout}"]
             if operator else ["-p", "auto_confirm_locks:=true"])
    ros_graph.start("superb_experiments", "sequencer",
                    ros_args=[*locks, "-p", f"bags_root:={bags}", *SEQ_SLACK], prefix=lab_prefix)
