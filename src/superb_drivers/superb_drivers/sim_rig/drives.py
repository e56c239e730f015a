"""sim_drives: the plant and the simulated CiA 402 drives behind a UNIX-socket CAN link (no ROS).

For drive_node in another process (``interface:=unix channel:=SOCKET``, or ``unix-p2p`` with
``--p2p``); signals power-cycle, reboot or jam a drive (``--help``).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys

from superb_common import StopSignal
from superb_drivers.drive.bus import make_bus
from superb_drivers.sim.drive import SimulatedDriveSet
from superb_drivers.sim.plant import make_plant
from superb_drivers.sim_rig.node import SIM_JOINTS, start_q0

__all__ = ["main"]


def main(args: list[str] | None = None) -> int:
    """sim_drives: plant + simulated drives behind a UNIX-socket CAN bridge (no ROS).

    For running drive_node in another process (``interface:=unix channel:=SOCKET``), e.g. to
    test that killing drive_node stops the drives.
    """
    from superb_kinematics.params import load_params

    from superb_drivers.drive.bus import BusBridge
    from superb_drivers.drive.peer_bus import PeerSocketBus
    from superb_drivers.drive.realtime import make_realtime

    parser = argparse.ArgumentParser(
        prog="sim_drives", description="Plant and simulated CiA 402 drives on a CAN bus that "
        "other processes join through a UNIX socket (drive_node: interface:=unix "
        "channel:=SOCKET).")
    parser.add_argument("--socket", default="/tmp/superb_can.sock", help="bridge socket path")
    parser.add_argument("--build", default="balanced", choices=("balanced", "unbalanced"))
    parser.add_argument("--params-set", default="superb", help="model parameter set or path")
    parser.add_argument("--start-pose", default="psi_2", help="psi_1, psi_2 or 'th1,th2' deg")
    parser.add_argument("--node-ids", default="1,2", help="comma-separated node ids")
    parser.add_argument("--p2p", action="store_true",
                        help="a point-to-point link instead of the bridge: the socket is the "
                        "drives' own bus end, for one master at a time (drive_node: "
                        "interface:=unix-p2p); no relay thread, kernel receive stamps")
    parser.add_argument("--locked", default="", metavar="JOINTS",
                        help="comma-separated joints (actuator_1, actuator_2) whose mechanical "
                        "lock is fitted from the start (an operator did it)")
    parser.add_argument("--realtime", type=int, default=0, metavar="PRIORITY",
                        help="SCHED_FIFO priority of the drives' threads (0: none): drives are "
                        "hardware, a busy host must not delay their answers")
    parser.add_argument("--mute-tpdos", default="", metavar="NODE_IDS",
                        help="comma-separated node ids whose TPDOs are never sent (NMT, SDO and "
                        "heartbeat work: a drive whose PDO configuration silently failed)")
    parser.add_argument("--power-off-time", type=float, default=0.5, metavar="S",
                        help="SIGUSR1 power-cycles the last drive: off for S s, then it boots "
                        "with its power-on configuration (SIGUSR2: it reboots at once)")
    parser.add_argument("--jam", default="", metavar="JOINT",
                        help="SIGRTMIN jams JOINT (actuator_1, actuator_2): its mechanism stops "
                        "dead, as a mechanical jam, while the drive goes on (a following "
                        "error); SIGRTMIN+1 frees it")
    ns = parser.parse_args(sys.argv[1:] if args is None else args)
    joints = SIM_JOINTS
    locked = [j for j in ns.locked.split(",") if j]
    if any(j not in joints for j in locked):
        parser.error(f"--locked: joints are {joints}")
    if ns.jam and ns.jam not in joints:
        parser.error(f"--jam: joints are {joints}")
    report = make_realtime(ns.realtime)  # before any thread: they inherit it
    if ns.realtime:
        print(f"sim_drives: {report.summary()}", flush=True)
    else:
        sys.setswitchinterval(5e-4)
    params = load_params(ns.params_set)
    plant = make_plant(params, ns.build, start_q0(params, ns.start_pose))
    for joint in locked:
        plant.set_locked(joints.index(joint), True)
    channel = f"superb_sim_drives_{os.getpid()}"
    ids = tuple(int(v) for v in ns.node_ids.split(","))
    bridge: BusBridge | None = None
    if ns.p2p:
        drives = SimulatedDriveSet(plant, PeerSocketBus(ns.socket, listen=True), ids,
                                   stamp_tpdos=True).start()
    else:
        drives = SimulatedDriveSet(plant, make_bus("virtual", channel), ids).start()
        bridge = BusBridge(ns.socket, make_bus("virtual", channel))
    mute = {int(v) for v in ns.mute_tpdos.split(",") if v}
    for d in drives.drives:
        d.tpdos_muted = d.id in mute
    last = len(drives.drives) - 1
    signal.signal(signal.SIGUSR1, lambda *_: drives.power_cycle(last, ns.power_off_time))
    signal.signal(signal.SIGUSR2, lambda *_: drives.drives[last].reboot())
    if ns.jam:
        jammed = joints.index(ns.jam)
        signal.signal(signal.SIGRTMIN, lambda *_: plant.set_locked(jammed, True))
        signal.signal(signal.SIGRTMIN + 1, lambda *_: plant.set_locked(jammed, False))
    print(f"sim_drives: nodes {list(ids)} on {ns.socket} (build {ns.build}"
          f"{', point-to-point' if ns.p2p else ''})", flush=True)
    try:
        with StopSignal() as stop:
            while not stop.event.wait(0.5):
                pass
    finally:
        if bridge is not None:
            bridge.close()
        drives.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
