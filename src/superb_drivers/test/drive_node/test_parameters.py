"""drive_node's parameter table and checks (drive_node.parameters, no ROS graph)."""

from __future__ import annotations

import math

from superb_drivers.drive_node.parameters import (
    PARAMETERS,
    check_parameters,
    hardware_caps,
    lock_stepped,
    parameter_table,
)
from superb_kinematics.params import load_params


def defaults(**values):
    return {**{n: p.default for n, p in PARAMETERS.items()}, **values}


def test_the_limits_sent_to_the_drives_are_capped_by_the_actuator() -> None:
    caps = hardware_caps(load_params("superb"))
    assert caps.velocity == 30.0 and caps.torque == 131.0
    assert math.isclose(caps.acceleration, 131.0 / 0.00336)
    table = parameter_table(caps)
    assert table["velocity_limit"].bounds == (0.0, 30.0)  # was (0, 1000)
    assert table["torque_limit"].bounds == (0.0, 131.0)
    for name in ("acceleration_limit", "quick_stop_deceleration", "cancel_deceleration"):
        assert table[name].bounds[1] == min(PARAMETERS[name].bounds[1], caps.acceleration)
        assert table[name].default <= table[name].bounds[1]
    assert table["sdo_timeout"] == PARAMETERS["sdo_timeout"]  # the others unchanged


def test_a_model_without_rotor_inertia_keeps_the_table_bounds() -> None:
    caps = hardware_caps(load_params("ds4"))  # rotor_inertia_kgm2: 0.0
    assert math.isinf(caps.acceleration)
    table = parameter_table(caps)
    assert table["acceleration_limit"].bounds == PARAMETERS["acceleration_limit"].bounds


def test_simulation_only_parameters_are_refused_off_a_simulated_bus() -> None:
    for interface in ("virtual", "unix", "unix-p2p"):  # to simulated drives only
        for name, value in (("auto_confirm_lock", True), ("sync_catch_up", 0.1),
                            ("real_time_factor", 0.0)):
            assert check_parameters(defaults(interface=interface, **{name: value})) is None
        assert check_parameters(defaults(interface=interface, sync_clock="lock_step")) is None
    for interface in ("socketcan", "socketcand", "pcan"):
        for name, value in (("auto_confirm_lock", True), ("sync_catch_up", 0.1),
                            ("real_time_factor", 0.0), ("lock_step_guard", 2.0)):
            reason = check_parameters(defaults(interface=interface, **{name: value}))
            assert reason is not None and f"{name} is simulation only" in reason, reason
        reason = check_parameters(defaults(interface=interface, sync_clock="lock_step"))
        assert reason is not None and "needs simulated drives" in reason


def test_the_cycle_is_lock_stepped_on_a_simulated_bus_only() -> None:
    assert lock_stepped(defaults(interface="unix-p2p"))  # sync_clock auto
    assert not lock_stepped(defaults(interface="socketcan"))
    assert not lock_stepped(defaults(interface="virtual", sync_clock="wall"))
