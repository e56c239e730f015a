"""sim_daq: the simulated load-cell DAQ and loadcell_node in one process (no drives, no plant).

The DAQ is fed by a synthetic motion (at rest, or a sine on one actuator, switchable at run time)
and sends its CAN FD frames on a python-can virtual bus, which the production LoadCellNode reads.
For tests and the throughput benchmark when the full simulated rig is not needed.

Test hooks (services of the `sim_daq` node):
  sim_daq/inject_gap (std_srvs/Trigger)        the DAQ loses --gap-samples samples
  sim_daq/inject_malformed (std_srvs/Trigger)  one malformed frame of each kind
  sim_daq/set_connected (std_srvs/SetBool)     false = the DAQ stops answering
  sim_daq/set_moving (std_srvs/SetBool)        switch the sine motion on/off
loadcell_node is a lifecycle node: it brings itself up (configure retried while the DAQ is
silent, activate) unless --managed; --daq-delay S starts the DAQ S s late (late hardware).
With --bridge SOCKET the process hosts the DAQ alone and serves its CAN FD frames on a UNIX
socket, in blocks (superb_drivers.sim.daq_link), for a loadcell_node of its own (interface:=unix
channel:=SOCKET), as the rig's bring-up runs it.
Standing in for the drive node, it also publishes the synthetic motion's axis velocities on
`drive/state` (50 Hz; --no-drive-state to disable), which loadcell_node's tare uses to refuse
while the rig moves.
"""

from __future__ import annotations

import argparse
import sys
import threading
from collections.abc import Sequence
from typing import Any

import numpy as np
import rclpy
from rclpy.node import Node
from std_srvs.srv import SetBool, Trigger

from superb_common import NodeRunner
from superb_drivers.loadcell_node.node import LoadCellNode
from superb_drivers.sim.daq import SimDaqConfig, SimulatedDaq
from superb_drivers.sim.daq_frames import MALFORMED_KINDS
from superb_drivers.sim.motion import sine_motion
from superb_msgs.msg import DriveAxisState, DriveState


class SwitchableSine:
    """Sine on one actuator that can be switched on/off (vectorised motion_source)."""

    def __init__(self, q0: np.ndarray, axis: int, amplitude: float, frequency: float,
                 moving: bool) -> None:
        start = [float(v) for v in q0]
        self._moving_fn = sine_motion(start, axis, amplitude, frequency)
        self._rest_fn = sine_motion(start)
        self.moving = moving

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._moving_fn(t) if self.moving else self._rest_fn(t)


class SimDaqHooks(Node):
    """Services that drive the simulated DAQ's test hooks."""

    def __init__(self, daq: SimulatedDaq, motion: SwitchableSine, gap_samples: int,
                 drive_state: bool = True, **kwargs: Any) -> None:
        super().__init__("sim_daq", **kwargs)
        self.daq, self.motion, self.gap_samples = daq, motion, gap_samples
        if drive_state:
            # what drive_node would publish: loadcell_node's motion check reads drive/state
            self._state_pub = self.create_publisher(DriveState, "drive/state", 10)
            self.create_timer(0.02, self._publish_drive_state)
        self.create_service(Trigger, "sim_daq/inject_gap", self._gap)
        self.create_service(Trigger, "sim_daq/inject_malformed", self._malformed)
        self.create_service(SetBool, "sim_daq/set_connected", self._connected)
        self.create_service(SetBool, "sim_daq/set_moving", self._moving)

    def _publish_drive_state(self) -> None:
        q, qd, _ = self.motion(np.array([self.daq.motion.now()]))
        msg = DriveState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.axes = [DriveAxisState(joint_name=name, position=float(q[0][k]),
                                   velocity=float(qd[0][k]))
                    for k, name in enumerate(("actuator_1", "actuator_2"))]
        self._state_pub.publish(msg)

    def _gap(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        self.daq.inject_gap(self.gap_samples)
        res.success, res.message = True, f"the DAQ will lose {self.gap_samples} samples"
        return res

    def _malformed(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        for kind in MALFORMED_KINDS:
            self.daq.inject_malformed(kind)
        res.success, res.message = True, f"{len(MALFORMED_KINDS)} malformed frames queued"
        return res

    def _connected(self, req: SetBool.Request, res: SetBool.Response) -> SetBool.Response:
        (self.daq.reconnect if req.data else self.daq.disconnect)()
        res.success, res.message = True, "connected" if req.data else "disconnected"
        return res

    def _moving(self, req: SetBool.Request, res: SetBool.Response) -> SetBool.Response:
        self.motion.moving = bool(req.data)
        res.success, res.message = True, "moving" if req.data else "at rest"
        return res


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog="sim_daq",
        description="Simulated 10 kHz load-cell DAQ (CAN FD on a python-can virtual bus) plus "
                    "loadcell_node in one process (or, with --bridge, the DAQ alone behind a "
                    "UNIX-socket CAN bridge). loadcell_node parameters go after --ros-args "
                    "(e.g. -p block_size:=100).")
    ap.add_argument("--channel", default="loadcell", help="virtual CAN channel name")
    ap.add_argument("--params", default="superb", help="superb_kinematics parameter set")
    ap.add_argument("--build", default="balanced", choices=("balanced", "unbalanced"))
    ap.add_argument("--theta", type=float, nargs=2, default=(45.0, 135.0), metavar=("T1", "T2"),
                    help="rest pose, parallelogram angles theta1 theta2 in degrees")
    ap.add_argument("--moving", action="store_true", help="start with the sine motion on")
    ap.add_argument("--axis", type=int, default=2, choices=(1, 2), help="actuator of the sine")
    ap.add_argument("--amplitude", type=float, default=0.2, help="sine amplitude, rad")
    ap.add_argument("--frequency", type=float, default=2.0, help="sine frequency, Hz")
    ap.add_argument("--clock-ppm", type=float, default=30.0, help="DAQ clock error, ppm")
    ap.add_argument("--vibration", type=float, default=0.4, help="vibration, N (about peak)")
    ap.add_argument("--no-modes", action="store_true", help="no structural modes")
    ap.add_argument("--counter-start", type=int, default=0,
                    help="first DAQ counter value (e.g. 4294960000 to test the wrap)")
    ap.add_argument("--gap-samples", type=int, default=37, help="samples lost per injected gap")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--no-drive-state", action="store_true",
                    help="do not publish the synthetic motion on drive/state")
    ap.add_argument("--daq-delay", type=float, default=0.0, metavar="S",
                    help="the DAQ starts sending S s after loadcell_node (late hardware)")
    ap.add_argument("--bridge", metavar="SOCKET", default="",
                    help="the DAQ alone (no loadcell_node in this process): its CAN FD bus is "
                    "served on this UNIX socket for a loadcell_node in another process "
                    "(interface:=unix channel:=SOCKET)")
    ap.add_argument("--managed", action="store_true",
                    help="loadcell_node waits for its lifecycle transitions (change_state) "
                    "instead of bringing itself up")
    return ap.parse_args(argv)


def build_daq(ns: argparse.Namespace) -> tuple[SimulatedDaq, SwitchableSine]:
    from superb_kinematics.kinematics import q_from_theta
    from superb_kinematics.params import load_params

    p = load_params(ns.params)
    q0 = np.asarray(q_from_theta(p, np.radians(ns.theta)), dtype=float)
    motion = SwitchableSine(q0, ns.axis - 1, ns.amplitude, ns.frequency, ns.moving)
    cfg = SimDaqConfig(clock_ppm=ns.clock_ppm, vibration_n=ns.vibration,
                       counter_start=ns.counter_start, seed=ns.seed, build=ns.build,
                       params=ns.params)
    if ns.no_modes:
        cfg.modes = []
    return SimulatedDaq(motion, cfg, channel=ns.channel), motion


def main(args: Sequence[str] | None = None) -> None:
    argv = list(sys.argv if args is None else args)
    ns = parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    daq, motion = build_daq(ns)
    with NodeRunner(argv) as runner:
        runner.at_stop(daq.stop)
        if ns.bridge:
            from superb_drivers.sim.daq_link import DaqLink

            daq.link = DaqLink(ns.bridge)  # its frames in blocks (sim.daq_link)
            runner.at_exit(daq.link.close)
        else:
            node = runner.add(LoadCellNode(daq))
            runner.at_stop(node.stop)
            if not ns.managed:
                node.bring_up(node.retry_period)
        runner.add(SimDaqHooks(daq, motion, ns.gap_samples, not ns.no_drive_state))
        if ns.daq_delay > 0:
            timer = threading.Timer(ns.daq_delay, daq.start)
            timer.daemon = True
            runner.at_stop(timer.cancel)
            timer.start()
        else:
            daq.start()
        runner.spin()


if __name__ == "__main__":
    main()
