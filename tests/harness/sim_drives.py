"""Starting ``sim_drives`` as the topic tests and benchmarks use it: the simulated drives in a
process of their own on a point-to-point CAN link (``--p2p``), and drive_node's parameters to
join them.

Not under SCHED_FIFO: on the 2-core test machine the drives' 0.45 core next to drive_node's
cyclic process (SCHED_FIFO, 0.4 core) starved the ROS processes (a DAQ link and drive/state
silent for over a second). A late answer of theirs does no harm: they stamp their TPDOs with
the time a drive's hardware would have sent them (``SimulatedDriveSet(stamp_tpdos=True)``)."""

from __future__ import annotations

from typing import Any

import yaml
from superb_drivers.sim.overrides import rig_file

SIM_DRIVES_ARGS = ("--p2p",)
#: drive_node's SYNC against them: the rig's (config/drives.yaml, 1 kHz). Its cycle is
#: lock-stepped with them (sync_clock auto), so drives that fall behind slow the cycle down
#: instead of losing frames or setpoints; before the lock-step these tests ran at 500 Hz.
SIM_SYNC_RATE: float = float(yaml.safe_load(rig_file("drive_node").read_text())
                             ["drive_node"]["ros__parameters"]["sync_rate"])
DRIVE_INTERFACE = "unix-p2p"


def sim_drives_args(sock: str, *extra: str) -> list[str]:
    """The command-line arguments of sim_drives on socket ``sock``."""
    return [*SIM_DRIVES_ARGS, "--socket", sock, *extra]


def drive_bus_params(sock: str) -> list[str]:
    """drive_node's ``--ros-args`` to join those drives."""
    return ["-p", f"interface:={DRIVE_INTERFACE}", "-p", f"channel:={sock}"]


def cyclic_processes(pid: int) -> list[Any]:
    """The cyclic process(es) of drive_node ``pid`` (psutil processes)."""
    import psutil

    return [p for p in psutil.Process(pid).children() if is_cyclic_process(p)]


def is_cyclic_process(p: Any) -> bool:
    """Whether psutil process ``p`` is a drive master's cyclic process."""
    from superb_drivers.drive.remote_calls import CYCLIC_MODULE

    return CYCLIC_MODULE in p.cmdline()


def start_sim_drives(ros_graph: Any, sock: str, *extra: str) -> Any:
    """``sim_drives`` in the graph (a ManagedProcess)."""
    return ros_graph.start("superb_drivers", "sim_drives", *sim_drives_args(sock, *extra))
