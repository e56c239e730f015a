"""drive_node's parameters: the table (description, range, read-only or run time) and the
checks a range cannot express, at start-up and for every run-time change (docs/drives.md,
"Parameters: read-only or applied at run time").

The limits that reach the drives (``velocity_limit``, ``torque_limit``, ``acceleration_limit``,
``quick_stop_deceleration``, ``cancel_deceleration``) have ranges capped by the actuator
hardware of the model in use (:func:`parameter_table` with :func:`hardware_caps`): drive_node
declares them so, and rclpy refuses a value beyond the cap at start-up and at run time."""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass, replace
from typing import Any

from superb_common import Param
from superb_drivers.drive.bus import SIMULATED_INTERFACES, is_simulated_bus

#: the python-can interface of the simulated rig's bus (sim_rig composes drive_node on it)
SIMULATED_BUS = "virtual"
__all__ = ["PARAMETERS", "SIMULATED_BUS", "SIMULATED_INTERFACES", "SIMULATION_ONLY",
           "HardwareCaps", "check_parameters", "hardware_caps", "lock_stepped",
           "parameter_table"]
#: parameters that only make sense against the simulated drives: on an interface that does not
#: lead to simulated drives only (``drive.bus.is_simulated_bus``) they must keep their defaults
#: (refused at start-up and at run time)
SIMULATION_ONLY = ("sync_catch_up", "sync_catch_up_in_profile", "auto_confirm_lock",
                   "real_time_factor", "lock_step_guard")
#: read-only: fixed at start-up (the bus, the drives' identity, what is written to the drives over
#: SDO at configuration, the publishing schedule); the others are applied at run time (the
#: master's next cycle, or its next profile for the trajectory limits), docs/drives.md
PARAMETERS: dict[str, Param] = {
    "interface": Param("virtual", "python-can interface (socketcan, pcan, ...), virtual (one "
                       "process: the simulated rig) or unix (bridge to sim_drives)",
                       read_only=True),
    "channel": Param("superb_can", "python-can channel (can0, ...; socket path for unix)",
                     read_only=True),
    "bitrate": Param(1_000_000, "CAN bitrate, bit/s", (10_000, 1_000_000), read_only=True),
    "node_ids": Param([1, 2], "CANopen node ids of the drives, in joint order", read_only=True),
    "joint_names": Param(["actuator_1", "actuator_2"], "joint names of the drives "
                         "(docs/graph.md)", read_only=True),
    "eds_path": Param("", "EDS file of the drives; empty = the one installed with the package",
                      read_only=True),
    "master_node_id": Param(127, "node id of this master's heartbeat", (1, 127), read_only=True),
    "sync_rate": Param(1000.0, "SYNC / setpoint rate, Hz (written to the drives, 0x1006)",
                       (10.0, 5000.0), read_only=True),
    "sync_clock": Param("auto", "the SYNC cycle's clock: wall (the real bus), lock_step "
                        "(simulated drives only: the next SYNC once the drives answered the "
                        "last, the master's watchdogs on the cycles' time; docs/drives.md) or "
                        "auto (lock_step on a simulated bus, else wall)", read_only=True,
                        choices=("auto", "wall", "lock_step")),
    "real_time_factor": Param(1.0, "simulation only, lock-step: how fast simulated time may "
                              "run against the wall clock (1 = real time; 0 = as fast as the "
                              "drives answer)", (0.0, 100.0), read_only=True),
    "lock_step_guard": Param(1.0, "simulation only, lock-step: s of wall time without any "
                             "drive answering a SYNC = the simulated clock stopped (a safety "
                             "stop that says so)", (0.01, 60.0), read_only=True),
    "sync_catch_up": Param(0.0, "simulation only, 0 = off (real bus): s a SYNC cycle may be "
                           "late and still be sent (back to back, stamped with the time it was "
                           "due) instead of skipped; in lock-step how far the stamps may lag "
                           "the wall clock at rest; docs/drives.md", (0.0, 1.0),
                           read_only=True),
    "sync_catch_up_in_profile": Param(0.0, "simulation only: sync_catch_up while a profile "
                                      "runs (a slip mid-motion jolts the simulated plant)",
                                      (0.0, 2.0)),
    "joint_state_rate": Param(250.0, "joint_states rate, Hz: the feedback of every "
                              "(sync_rate / joint_state_rate)-th SYNC", (1.0, 1000.0),
                              read_only=True),
    "state_rate": Param(20.0, "drive/state publish rate, Hz", (0.5, 200.0), read_only=True),
    "params_set": Param("superb", "model parameter set (name or path) for the actuator ranges",
                        read_only=True),
    "range_margin": Param(0.0, "rad removed from both ends of each actuator range (the ranges "
                          "are written to the drives, 0x607D)", (0.0, 0.5), read_only=True),
    "velocity_limit": Param(0.0, "rad/s; 0 = model actuator limit (checked on the next "
                            "profile); at most the actuator's velocity limit", (0.0, 1000.0)),
    "acceleration_limit": Param(3000.0, "rad/s^2 actuator acceleration limit (checked on the "
                                "next profile); at most the actuator's peak torque over its "
                                "rotor inertia", (1.0, 1e6)),
    "torque_limit": Param(0.0, "Nm feedforward / drive max torque (written to the drives, "
                          "0x6072); 0 = model limit; at most the actuator's torque limit",
                          (0.0, 1000.0), read_only=True),
    "following_error_limit": Param(0.05, "rad; beyond it the drives are quick-stopped (below "
                                   "drive_following_error_window)", (1e-5, 1.0)),
    "drive_following_error_window": Param(0.2, "rad, 0x6065: the drive faults beyond it",
                                          (1e-5, 3.0), read_only=True),
    "lock_tolerance": Param(0.002, "rad a locked axis may move before the run faults",
                            (1e-5, 0.5)),
    "start_tolerance": Param(0.01, "rad between the axis and the first trajectory point",
                             (1e-5, 0.5)),
    "drive_heartbeat_period": Param(0.02, "s, heartbeat producer time of the drives (0x1017)",
                                    (0.001, 1.0), read_only=True),
    "drive_heartbeat_timeout": Param(0.2, "s without a drive heartbeat before stopping (above "
                                     "drive_heartbeat_period)", (0.005, 5.0)),
    "master_heartbeat_period": Param(0.02, "s, this master's heartbeat period", (0.001, 1.0),
                                     read_only=True),
    "drive_consumer_timeout": Param(0.2, "s, the drives stop when our heartbeat is missing this "
                                    "long (0x1016; above master_heartbeat_period)", (0.005, 5.0),
                                    read_only=True),
    "feedback_timeout": Param(0.05, "s without a TPDO from an enabled axis before stopping (its "
                              "heartbeat alone does not show it follows; above the TPDO2 "
                              "period, 10 SYNCs)", (0.002, 5.0)),
    "rpdo_deadline": Param(0.05, "s, RPDO deadline monitored by the drives (0x1400 sub 5)",
                           (0.0, 1.0), read_only=True),
    "sdo_timeout": Param(0.5, "s to wait for an SDO response", (0.01, 10.0)),
    "state_timeout": Param(1.0, "s for a drive to reach a requested CiA 402 state",
                           (0.05, 30.0)),
    "quick_stop_deceleration": Param(1000.0, "rad/s^2, the hardest ramp of the master's stop "
                                     "and the drives' own quick stop (0x6085); at least "
                                     "cancel_deceleration, at most acceleration_limit and the "
                                     "actuator's peak torque over its rotor inertia",
                                     (1.0, 1e5), read_only=True),
    "cancel_deceleration": Param(200.0, "rad/s^2, the gentlest ramp of the master's stop (a "
                                 "cancel, DISABLE, deactivate); at most quick_stop_deceleration",
                                 (1.0, 1e5)),
    "servo_gains": Param([0.0], "[kp Nm/rad, kd Nm s/rad, ki Nm/(rad s)] written to "
                         "0x2000-0x2002 (manufacturer objects: the EDS must declare them, else "
                         "configure fails); [0] = keep the drive's own", read_only=True),
    "auto_confirm_lock": Param(False, "simulation only (interface virtual): treat every lock "
                               "request as confirmed, by \"simulation\" (on a real bus only "
                               "the operator confirms a lock)"),
    "auto_recover": Param(False, "after a drive reboot or a lost heartbeat (E-stop), recover "
                          "on our own: deactivate, cleanup, configure (retried), activate; the "
                          "axes come back disabled (false on the real rig: the operator "
                          "recovers)"),
    "configure_retry_period": Param(2.0, "s between two configure attempts while the drives "
                                    "do not answer (the node's own bring-up and recovery)",
                                    (0.1, 60.0)),
    "cyclic_process": Param(True, "run the SYNC cycle and every guard of the master in a "
                            "process of its own (superb_drivers.drive.cyclic_process), under "
                            "SCHED_FIFO cycle_priority where permitted; on interface virtual "
                            "(a bus inside one process) the master runs in this process",
                            read_only=True),
    "cycle_priority": Param(80, "SCHED_FIFO priority of the cyclic process (1-99; 0 = the "
                            "default scheduler)", (0, 99), read_only=True),
    "setpoint_batch": Param(50, "SYNC cycles collected per drive/setpoints burst (each cycle "
                            "is one JointState message)", (1, 1000), read_only=True),
}


@dataclass(frozen=True)
class HardwareCaps:
    """The actuator hardware's own limits: no parameter sent to the drives may exceed them."""

    velocity: float  # rad/s
    torque: float  # Nm
    acceleration: float  # rad/s^2 (peak torque on the rotor alone: nothing accelerates faster)


def hardware_caps(params: Any) -> HardwareCaps:
    """The caps of a superb_kinematics model (``params.actuators``: velocity and torque limits,
    rotor inertia)."""
    act = params.actuators
    inertia = float(act.rotor_inertia)
    accel = float(act.torque_limit) / inertia if inertia > 0 else math.inf
    return HardwareCaps(float(act.velocity_limit), float(act.torque_limit), accel)


#: parameter -> the cap of its upper bound
_CAPPED = {"velocity_limit": "velocity", "torque_limit": "torque",
           "acceleration_limit": "acceleration", "quick_stop_deceleration": "acceleration",
           "cancel_deceleration": "acceleration"}


def parameter_table(caps: HardwareCaps) -> dict[str, Param]:
    """:data:`PARAMETERS` with the ranges of the limits sent to the drives capped by ``caps``
    (each upper bound the smaller of the table's and the hardware's)."""
    table = dict(PARAMETERS)
    for name, cap in _CAPPED.items():
        param = table[name]
        assert param.bounds is not None
        lo, hi = param.bounds
        table[name] = replace(param, bounds=(lo, min(hi, float(getattr(caps, cap)))))
    return table


def lock_stepped(values: Mapping[str, Any]) -> bool:
    """Whether the SYNC cycle is lock-stepped with simulated drives (``sync_clock``)."""
    clock = values["sync_clock"]
    return clock == "lock_step" or (clock == "auto" and is_simulated_bus(values["interface"]))


def check_parameters(values: Mapping[str, Any], _changed: Collection[str] = ()) -> str | None:
    """Why a set of drive_node parameter values is refused (None: accepted); the checks a range
    cannot express, at start-up and for every run-time change."""
    interface = values["interface"]
    if not is_simulated_bus(interface):
        for name in SIMULATION_ONLY:
            default = PARAMETERS[name].default
            if values[name] != default:
                return (f"{name} is simulation only: on interface {interface!r} it must stay "
                        f"{default!r} (only a bus to simulated drives, interface "
                        f"{' or '.join(SIMULATED_INTERFACES)}, may change it; docs/drives.md)")
        if values["sync_clock"] == "lock_step":
            return (f"sync_clock lock_step needs simulated drives: on interface {interface!r} "
                    "the cycle runs on the wall clock (sync_clock wall or auto)")
    pairs = (("following_error_limit", "drive_following_error_window",
              "the master must stop the drives before their own following error window faults "
              "them"),
             ("drive_heartbeat_period", "drive_heartbeat_timeout",
              "a heartbeat timeout within one heartbeat period fires between two heartbeats"),
             ("master_heartbeat_period", "drive_consumer_timeout",
              "the drives would miss our heartbeat between two of them"))
    for lower, upper, why in pairs:
        if not values[lower] < values[upper]:
            return f"{lower} ({values[lower]:g}) must be below {upper} ({values[upper]:g}): {why}"
    from superb_drivers.drive.configure import TPDO2_EVERY

    tpdo2_period = TPDO2_EVERY / values["sync_rate"]
    if not values["feedback_timeout"] > tpdo2_period:
        return (f"feedback_timeout ({values['feedback_timeout']:g} s) must exceed the TPDO2 "
                f"period ({TPDO2_EVERY} SYNCs: {tpdo2_period:g} s)")
    gains = list(values["servo_gains"])
    if gains not in ([], [0.0]) and len(gains) != 3:
        return "servo_gains must be [kp, kd, ki] or [0]"
    if len(values["joint_names"]) > 2:
        return "the Super-B has two actuators"
    return None
