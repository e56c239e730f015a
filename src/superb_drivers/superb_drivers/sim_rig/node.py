"""sim_rig: the whole simulated rig in ONE process (python-can's virtual bus is per process).

Hosts the plant, the simulated CiA 402 drives, the production ``drive_node`` against them, and -
when their modules exist - the simulated load-cell DAQ and the production ``loadcell_node``, all
on one executor. drive_node and loadcell_node are lifecycle nodes: sim_rig configures and
activates them before it spins (:func:`bring_up_now`), so the rig is up as before; their
``change_state``/``get_state`` services are served as in a process of their own.

``sim_rig`` is a node too: it declares the simulation parameters and serves the test hook topic
``sim/force_lock_slip`` (sensor_msgs/JointState: ``name`` = [joint], ``position`` = [delta rad];
moves a locked axis as if its lock slipped) and ``sim/power_cycle_drive`` (JointState: ``name``
= [joint], ``position`` = [off time s]; that joint's drive loses its power, then boots with its
power-on configuration).

Composition: :func:`build_sim_rig` returns a :class:`SimRig` holding the plant, the simulated
drives, ``components`` (extra simulated devices with ``start()``/``stop()``) and ``nodes``.
Other simulated devices plug in at :func:`add_loadcells` (the documented hook): it creates
``superb_drivers.sim.daq.SimulatedDaq.for_plant(plant)`` and
``superb_drivers.loadcell_node.node.LoadCellNode(daq=...)``; anything else fed by the plant uses
``plant.add_step_listener`` or ``plant.state()`` (see ``superb_drivers.sim.plant``).

Shutdown (SIGINT/SIGTERM, exit code 0): :meth:`SimRig.stop` first ends the nodes' threads and the
SYNC producer (drive master), then the simulated devices; the executor is shut down; then the
nodes are destroyed and only then the ROS context (rclpy's own signal handler is not installed:
it would invalidate the context under the still running threads).
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from superb_common import NodeParameters, NodeRunner, Param
from superb_drivers.drive.bus import MASTER_RX_DEPTH, make_bus
from superb_drivers.sim.drive import SimulatedDriveSet
from superb_drivers.sim.overrides import COMPOSED_OVERRIDES, SIM_OVERRIDES, sim_node_defaults
from superb_drivers.sim.plant import Plant, make_plant

_COMPOSED = COMPOSED_OVERRIDES["drive_node"]
SIM_SYNC_RATE: float = _COMPOSED["sync_rate"].value  # Hz, see the sync_rate parameter
# s: how far the lock-stepped cycle's stamps may lag the wall clock (drive_node sync_catch_up);
# both bounds below the simulated drives' free-run threshold (FREE_RUN_AFTER)
SIM_SYNC_CATCH_UP: float = SIM_OVERRIDES["drive_node"]["sync_catch_up"].value
SIM_SYNC_CATCH_UP_IN_PROFILE: float = SIM_OVERRIDES["drive_node"]["sync_catch_up_in_profile"].value
assert SIM_SYNC_CATCH_UP_IN_PROFILE < SimulatedDriveSet.FREE_RUN_AFTER  # no free run mid-catch-up
SIM_JOINTS = ["actuator_1", "actuator_2"]  # the simulated drives' joints, in axis order
BUILD_SWAP_MAX_SPEED = 0.05  # rad/s: "at rest" for a counter-mass swap
START_POSES_DEG = {"psi_2": (45.0, 150.0), "psi_1": (30.0, 135.0)}
BUILDS = ("balanced", "unbalanced")
#: read-only: what the simulated rig is built from at start-up; ``build`` may change at run time
#: (the counter-masses are swapped between runs, at rest)
PARAMETERS: dict[str, Param] = {
    "build": Param("balanced", "balanced (counter-masses fitted) or unbalanced; may change at "
                   "run time while the mechanism is at rest", choices=BUILDS),
    "params_set": Param("superb", "model parameter set or path", read_only=True),
    "start_pose": Param("psi_2", "initial pose: psi_2 (theta 45, 150 deg), psi_1 (theta 30, "
                        "135 deg) or 'theta1_deg,theta2_deg'", read_only=True),
    "auto_confirm_lock": Param(True, "lock requests count as confirmed (no operator here); "
                               "drive_node's auto_confirm_lock may change at run time",
                               read_only=True),
    "with_loadcells": Param(True, "add the simulated DAQ and loadcell_node if available",
                            read_only=True),
    "relaxed_timeouts": Param(True, "drive_node and loadcell_node start from the rig's "
                              "parameter files with the simulation's timeouts over them "
                              "(superb_drivers.sim.overrides), below what is given for them; "
                              "false: the rig's files alone", read_only=True),
    "sync_rate": Param(SIM_SYNC_RATE, "SYNC / setpoint rate of the simulated rig, Hz (the "
                       "hardware default is drive_node's sync_rate, 1000 Hz; the simulated "
                       "drives' servo loops run at 10 kHz either way; why 500 Hz here: "
                       "docs/drives.md)", (10.0, 5000.0), read_only=True),
    "sync_catch_up": Param(SIM_SYNC_CATCH_UP, "s the lock-stepped cycle's stamps (setpoints, "
                           "joint states, the load cells' plant) may lag the wall clock at rest "
                           "before they slip (drive_node sync_catch_up; docs/drives.md, "
                           "Simulated time)", (0.0, 0.19), read_only=True),
    "drive_node_ids": Param([1, 2], "node ids of the simulated drives", read_only=True),
    "bring_up": Param(True, "configure and activate drive_node and loadcell_node at start-up; "
                      "false: they wait for their lifecycle transitions (bringup sim sends "
                      "them)", read_only=True),
}


class SimRigNode(Node):
    """Simulation parameters and test hooks of the simulated rig."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("sim_rig", **kwargs)
        self.params = NodeParameters(self)
        self.params.declare_all(PARAMETERS)
        self.plant: Plant | None = None
        self.build_followers: list[Any] = []  # other simulated devices with set_build(build)
        self.params.on_change(self._apply_build, self._check_build)
        self.drives: SimulatedDriveSet | None = None
        self.create_subscription(JointState, "sim/force_lock_slip", self._on_slip, 10)
        self.create_subscription(JointState, "sim/power_cycle_drive", self._on_power_cycle, 10)

    def value(self, name: str) -> Any:
        return self.get_parameter(name).value

    def _check_build(self, values: Mapping[str, Any], changed: Collection[str]) -> str | None:
        """``build`` may change at run time (the counter-masses are swapped between runs), but
        only while the mechanism is at rest."""
        if "build" not in changed or self.plant is None:
            return None
        speed = float(np.max(np.abs(self.plant.state().qd)))
        if speed > BUILD_SWAP_MAX_SPEED:
            return ("the counter-masses can only be swapped at rest (actuator speed "
                    f"{speed:.3f} rad/s)")
        return None

    def _apply_build(self, values: Mapping[str, Any], changed: Collection[str]) -> None:
        """The plant and the simulated DAQ follow a new ``build``."""
        if "build" not in changed or self.plant is None:
            return
        build = values["build"]
        self.plant.set_build(build)
        for follower in self.build_followers:
            follower.set_build(build)
        self.get_logger().info(f"simulated rig rebuilt: {build}")

    def _on_power_cycle(self, msg: JointState) -> None:
        """Test hook: the drives of ``name`` lose their power for ``position`` s each, then boot
        with their power-on configuration (a drive power cycle, an E-stop)."""
        if self.drives is None or len(msg.name) != len(msg.position):
            self.get_logger().warning("sim/power_cycle_drive: need one off time per name")
            return
        joints = SIM_JOINTS
        for name, off in zip(msg.name, msg.position, strict=True):
            if name not in joints or joints.index(name) >= len(self.drives.drives):
                self.get_logger().warning(f"sim/power_cycle_drive: unknown joint {name}")
                continue
            self.get_logger().warning(f"simulated power cycle of {name}'s drive: off "
                                      f"{float(off):.2f} s")
            self.drives.power_cycle(joints.index(name), max(0.0, float(off)))

    def _on_slip(self, msg: JointState) -> None:
        if self.plant is None or len(msg.name) != len(msg.position):
            self.get_logger().warning("sim/force_lock_slip: need one position per name")
            return
        joints = SIM_JOINTS
        for name, delta in zip(msg.name, msg.position, strict=True):
            if name not in joints:
                self.get_logger().warning(f"sim/force_lock_slip: unknown joint {name}")
                continue
            try:
                self.plant.force_motion(joints.index(name), float(delta), 0.02)
                self.get_logger().warning(f"simulated lock slip on {name}: {delta:+.4f} rad")
            except ValueError as exc:
                self.get_logger().warning(f"sim/force_lock_slip: {exc}")


@dataclass
class SimRig:
    """Everything of one simulated rig; :meth:`close` stops it in reverse order."""

    plant: Plant
    drives: SimulatedDriveSet
    channel: str
    nodes: list[Node] = field(default_factory=list)
    components: list[Any] = field(default_factory=list)
    _stopped: bool = field(default=False, repr=False)

    def stop(self) -> None:
        """Stop the activity, nodes still valid: node threads and the SYNC producer (nodes with
        a ``stop()``), then the simulated devices and drives. Idempotent."""
        if self._stopped:
            return
        self._stopped = True
        for n in reversed(self.nodes):
            stop = getattr(n, "stop", None)
            if callable(stop):
                stop()
        for comp in reversed(self.components):
            comp.stop()
        self.drives.stop()

    def close(self) -> None:
        """:meth:`stop`, then destroy the nodes (the executor must not spin them any more)."""
        self.stop()
        for n in reversed(self.nodes):
            n.destroy_node()
        self.nodes.clear()


def start_q0(params: Any, pose: str) -> tuple[float, float]:
    """(q1, q2) rad of the start pose ``pose``: psi_1, psi_2 or 'theta1_deg,theta2_deg' (in
    the angles of ``params``); ValueError for anything else."""
    from superb_kinematics.kinematics import q_from_theta

    theta: tuple[float, ...]
    if pose in START_POSES_DEG:
        theta = START_POSES_DEG[pose]
    else:
        try:
            theta = tuple(float(v) for v in pose.split(","))
        except ValueError:
            raise ValueError(f"start_pose {pose!r}: psi_1, psi_2 or 'theta1,theta2'") from None
        if len(theta) != 2:
            raise ValueError(f"start_pose {pose!r} needs two angles")
    q = q_from_theta(params, np.radians(theta))
    return float(q[0]), float(q[1])


def add_loadcells(rig: SimRig, control: SimRigNode) -> None:
    """HOOK for the load-cell side: simulated DAQ fed by the plant + the production node."""
    try:
        from superb_drivers.loadcell_node.node import LoadCellNode
        from superb_drivers.sim.daq import SimulatedDaq
    except ImportError as exc:
        control.get_logger().info(f"load cells not simulated ({exc})")
        return
    daq = SimulatedDaq.for_plant(rig.plant, channel=f"{rig.channel}_loadcell")
    daq.start()
    rig.components.append(daq)
    control.build_followers.append(daq)
    node = LoadCellNode(daq=daq, defaults=sim_defaults("loadcell_node", control))
    rig.nodes.append(node)
    if control.value("bring_up"):
        bring_up_now(node)


BRING_UP_ATTEMPTS = 3  # configure attempts of a composed node (a loaded machine's first frames)


def sim_defaults(node: str, control: SimRigNode) -> dict[str, Any]:
    """The defaults of sim_rig's ``node``: the rig's parameter file of the node with the
    simulation's overrides (superb_drivers.sim.overrides.sim_node_defaults); a parameter file
    or ``-p`` for the node still wins. With ``relaxed_timeouts`` false, the rig's file alone."""
    return sim_node_defaults(node, overrides=bool(control.value("relaxed_timeouts")))


def drive_node_wiring(control: SimRigNode, channel: str) -> list[Parameter]:
    """What sim_rig's drive_node is always given: the simulated bus, the model set, and the
    composed layout's values (superb_drivers.sim.overrides.COMPOSED_OVERRIDES) from sim_rig's
    parameters of the same names."""
    composed = COMPOSED_OVERRIDES["drive_node"]
    own = {"sync_rate": float(control.value("sync_rate")),
           "auto_confirm_lock": bool(control.value("auto_confirm_lock"))}
    assert set(own) == set(composed)
    own["sync_catch_up"] = float(control.value("sync_catch_up"))
    return [Parameter("interface", value="virtual"), Parameter("channel", value=channel),
            Parameter("node_ids", value=[int(v) for v in control.value("drive_node_ids")]),
            Parameter("params_set", value=control.value("params_set")),
            *(Parameter(name, value=value) for name, value in own.items())]


def bring_up_now(node: Any) -> None:
    """Configure (up to BRING_UP_ATTEMPTS attempts) and activate a lifecycle driver node of the
    rig before spinning (its simulated devices are already up); RuntimeError when it does not
    come up."""
    if not any(node.transition("configure") for _ in range(BRING_UP_ATTEMPTS)):
        raise RuntimeError(f"{node.get_name()}: configure failed {BRING_UP_ATTEMPTS} times "
                           "(see its log)")
    if not node.transition("activate"):
        raise RuntimeError(f"{node.get_name()}: activate failed (see its log)")


def make_rig_plant(control: SimRigNode) -> tuple[Plant, Any]:
    """The plant of the simulated rig from the sim_rig parameters, and its as-built parameters.

    The plant and the simulated load cells use the as-built parameters (read-only parameter
    ``as_built``: shipped overlay names or paths, comma-separated, applied in order; "" is the
    nominal set); drive_node's planner and feedforward keep the nominal ``params_set``. Which
    as-built was used is published as the read-only parameters ``as_built_name`` and
    ``as_built_sha256`` (superb_kinematics.as_built) for a run's metadata.
    """
    from superb_kinematics.params import load_params

    from superb_drivers.sim.as_built import load_rig_params, shipped

    S = ParameterType.PARAMETER_STRING
    control.declare_parameter("as_built", "", ParameterDescriptor(
        description="as-built overlays of the simulated plant and load cells: shipped names "
        f"{list(shipped())} or paths, comma-separated, applied in order ('' = nominal model)",
        type=S, read_only=True))
    build = control.value("build")
    nominal = load_params(control.value("params_set"))
    rig_params = load_rig_params(control.value("params_set"), control.value("as_built"))
    for name, value, text in (
            ("as_built_name", rig_params.name, "name of the as-built the plant uses"),
            ("as_built_sha256", rig_params.sha256,
             "sha256 of the applied overlays' canonical text ('' for nominal)")):
        control.declare_parameter(name, value, ParameterDescriptor(
            description=text, type=S, read_only=True))
    # the start pose is commanded in the nominal model's angles, as the planner does
    plant = make_plant(rig_params.params, build, start_q0(nominal, control.value("start_pose")))
    control.plant = plant
    return plant, rig_params


def build_sim_rig(control: SimRigNode) -> SimRig:
    """Plant (:func:`make_rig_plant`), simulated drives, drive_node (and load cells) from the
    sim_rig parameters."""
    from superb_drivers.drive_node.node import DriveNode

    build = control.value("build")
    plant, rig_params = make_rig_plant(control)
    channel = f"superb_sim_{os.getpid()}"
    ids = tuple(int(v) for v in control.value("drive_node_ids"))
    drives = SimulatedDriveSet(plant, make_bus("virtual", channel), ids, pumped=True).start()
    rig = SimRig(plant, drives, channel)
    control.drives = drives
    rig.nodes.append(control)
    drive = DriveNode(
        bus_factory=lambda _i, _c, _b: make_bus("virtual", channel, rx_depth=MASTER_RX_DEPTH),
        lock_actuator=plant.set_locked, pace=drives.pump,
        defaults=sim_defaults("drive_node", control),
        parameter_overrides=drive_node_wiring(control, channel))
    rig.nodes.append(drive)
    if control.value("bring_up"):
        bring_up_now(drive)
    if control.value("with_loadcells"):
        add_loadcells(rig, control)
    control.get_logger().info(
        f"simulated rig up: build {build}, as built {rig_params.name}"
        f"{' ' + rig_params.sha256[:12] if rig_params.sha256 else ''}, "
        f"q0 = ({plant.position(0):.4f}, "
        f"{plant.position(1):.4f}) rad, nodes {[n.get_name() for n in rig.nodes]}")
    return rig


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="sim_rig", description="The simulated Super-B rig in one process: plant, "
        "simulated CiA 402 drives, drive_node (and the simulated DAQ + loadcell_node). "
        "Parameters of node sim_rig: build, params_set, start_pose, auto_confirm_lock, "
        "with_loadcells, relaxed_timeouts, drive_node_ids; drive_node/loadcell_node take "
        "theirs as usual (--ros-args --params-file config/sim_rig.yaml).")
    return parser.parse_args(list(argv))


def serve_rig(argv: list[str], *, num_threads: int = 2,
              extend: Callable[[SimRig], list[Node]] | None = None) -> int:
    """Build the simulated rig from its parameters and spin it until a stop signal.

    ``extend(rig)`` may add nodes of its own (the fault-injection benchmark's fault services).
    ``num_threads``: the executor's threads (a running profile action holds one). Returns the
    exit status (0).
    """
    sys.setswitchinterval(5e-4)  # many threads share one GIL: keep the SYNC thread on time
    with NodeRunner(argv, executor="multi", num_threads=num_threads) as runner:
        rig = build_sim_rig(SimRigNode())
        runner.at_stop(rig.stop)
        runner.at_exit(rig.close)  # destroys the rig's nodes once the executor is down
        if extend is not None:
            rig.nodes.extend(extend(rig))
        # everything built so far lives as long as the process: out of the full GC passes
        # (docs/drives.md)
        gc.freeze()
        for n in rig.nodes:
            runner.add(n, owned=False)
        runner.spin()
    return 0


def main(args: list[str] | None = None) -> int:
    argv = sys.argv if args is None else args
    parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    return serve_rig(argv)


if __name__ == "__main__":
    sys.exit(main())
