"""Starting ``sim_drives`` as the topic tests and benchmarks use it: the simulated drives in a
process of their own on a point-to-point CAN link (``--p2p``), under SCHED_FIFO where permitted
(``--realtime``: drives are hardware, a busy test machine must not delay their answers), and
drive_node's parameters to join them."""

from __future__ import annotations

from typing import Any

#: SCHED_FIFO of the simulated drives (below drive_node's cyclic process, 80)
SIM_DRIVES_PRIORITY = 60
SIM_DRIVES_ARGS = ("--p2p", "--realtime", str(SIM_DRIVES_PRIORITY))
DRIVE_INTERFACE = "unix-p2p"


def sim_drives_args(sock: str, *extra: str) -> list[str]:
    """The command-line arguments of sim_drives on socket ``sock``."""
    return [*SIM_DRIVES_ARGS, "--socket", sock, *extra]


def drive_bus_params(sock: str) -> list[str]:
    """drive_node's ``--ros-args`` to join those drives."""
    return ["-p", f"interface:={DRIVE_INTERFACE}", "-p", f"channel:={sock}"]


def start_sim_drives(ros_graph: Any, sock: str, *extra: str) -> Any:
    """``sim_drives`` in the graph (a ManagedProcess)."""
    return ros_graph.start("superb_drivers", "sim_drives", *sim_drives_args(sock, *extra))
