"""sim_devices: the simulated rig's devices in a process of their own, as the real ones are.

The plant (as-built parameters), the simulated CiA 402 drives on a point-to-point CAN link
(``--drive-socket``: drive_node ``interface:=unix-p2p``, superb_drivers.drive.peer_bus) and the
simulated load-cell DAQ behind a UNIX-socket CAN FD link, its frames sent in blocks
(``--daq-socket``: loadcell_node ``interface:=unix``; superb_drivers.sim.daq_link), with the
node ``sim_rig``'s parameters and test hooks (``build`` at run time, ``sim/force_lock_slip``,
``sim/power_cycle_drive``; superb_drivers.sim_rig.node). drive_node
(with its cyclic process) and loadcell_node run in processes of their own, at the real 1 kHz
SYNC: ``bringup sim --layout processes`` starts this graph.

The drives' threads run under SCHED_FIFO (``--realtime PRIORITY``, 60 by default, where
permitted: see ``DEFAULT_PRIORITY``); their TPDOs are stamped with the time a drive's hardware
sends them, right after the SYNC, so a late answer of this process is not taken for the answer
to a later SYNC. The mechanical locks follow
drive_node's confirmed locks (``drive/state`` ``locked``), as an operator fits and removes them:
the plant is not in drive_node's process, so no call can reach it.
"""

from __future__ import annotations

import argparse
import sys
import threading
from collections.abc import Sequence

import rclpy

from superb_common import NodeRunner
from superb_drivers.drive.realtime import SWITCH_INTERVAL_S
from superb_msgs.msg import DriveState

#: SCHED_FIFO priority of the simulated drives' threads, below drive_node's cyclic process (80)
#: (why they run under SCHED_FIFO: docs/drives.md, "Executor costs")
DEFAULT_PRIORITY = 60


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog="sim_devices", description="The simulated rig's devices (plant, CiA 402 drives on "
        "a point-to-point CAN link, load-cell DAQ behind a CAN FD bridge) in one process, for "
        "drive_node (interface:=unix-p2p) and loadcell_node (interface:=unix) in processes of "
        "their own. Node sim_rig's parameters (build, params_set, as_built, start_pose, "
        "drive_node_ids) go after --ros-args.")
    ap.add_argument("--drive-socket", required=True, help="the drives' link (socket path)")
    ap.add_argument("--daq-socket", required=True, help="the DAQ's bridge (socket path)")
    ap.add_argument("--realtime", type=int, default=DEFAULT_PRIORITY, metavar="PRIORITY",
                    help="SCHED_FIFO priority of the drives' threads (0: none)")
    return ap.parse_args(list(argv))


def main(args: Sequence[str] | None = None) -> int:
    from superb_drivers.drive.peer_bus import PeerSocketBus
    from superb_drivers.drive.realtime import set_fifo
    from superb_drivers.sim.daq import SimulatedDaq
    from superb_drivers.sim.daq_link import DaqLink
    from superb_drivers.sim.drive import SimulatedDriveSet
    from superb_drivers.sim_rig.node import SIM_JOINTS, SimRigNode, make_rig_plant

    argv = list(sys.argv if args is None else args)
    ns = parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    # the drives' thread gets the GIL within this of asking (docs/drives.md, "Executor costs")
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    with NodeRunner(argv) as runner:
        control = runner.add(SimRigNode())
        plant, rig_params = make_rig_plant(control)
        ids = tuple(int(v) for v in control.value("drive_node_ids"))
        before = set(threading.enumerate())
        drives = SimulatedDriveSet(plant, PeerSocketBus(ns.drive_socket, listen=True),
                                   ids, stamp_tpdos=True).start()
        runner.at_exit(drives.stop)
        control.drives = drives
        if ns.realtime:
            why = [set_fifo(ns.realtime, t.native_id or 0) for t in
                   set(threading.enumerate()) - before]
            refused = [w for w in why if w]
            control.get_logger().info(
                f"simulated drives' threads: SCHED_FIFO {ns.realtime}" if not refused
                else f"simulated drives' threads: default scheduler ({refused[0]})")
        link = DaqLink(ns.daq_socket)  # the DAQ's frames in blocks (sim.daq_link)
        daq = SimulatedDaq.for_plant(plant, link=link)
        runner.at_exit(link.close)
        runner.at_stop(daq.stop)
        control.build_followers.append(daq)
        daq.start()

        def follow_locks(msg: DriveState) -> None:
            """The operator fits or removes a lock once drive_node says it is confirmed."""
            for axis in msg.axes:
                if axis.joint_name in SIM_JOINTS:
                    k = SIM_JOINTS.index(axis.joint_name)
                    if plant.locked(k) != bool(axis.locked):
                        plant.set_locked(k, bool(axis.locked))

        control.create_subscription(DriveState, "drive/state", follow_locks, 10)
        control.get_logger().info(
            f"simulated devices up: build {control.value('build')}, as built "
            f"{rig_params.name}; drives {list(ids)} on {ns.drive_socket}, DAQ on "
            f"{ns.daq_socket}")
        runner.spin()
    return 0


if __name__ == "__main__":
    sys.exit(main())
