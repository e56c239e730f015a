"""Topic-level tests of drive_node as a lifecycle node: drive_node (with its cyclic process) and
sim_drives in processes of their own on a point-to-point CAN link, the transitions sent over
the standard lifecycle services.

Late hardware (drive_node started before its drives), a drive power-cycled at rest (recovered on
command, and on its own with auto_recover), a drive rebooted mid-profile, motion refused in every
state but active.
"""

from __future__ import annotations

import signal

import pytest
from superb_drivers.sim.overrides import cli_args

from tests.harness.lifecycle import state, transition, wait_for_state
from tests.harness.sim_drives import drive_bus_params, start_sim_drives

from ..sim_rig.test_node import Client, trajectory

pytestmark = pytest.mark.topic

#: the simulation's overrides (superb_drivers.sim.overrides), quicker SDO timeouts and retries
BUS_PARAMS = [*cli_args("drive_node"), "-p", "sdo_timeout:=1.0",
              "-p", "configure_retry_period:=0.5"]
RECOVER = ("deactivate", "cleanup", "configure", "activate")


def start_drive_node(ros_graph, sock: str, *args: str, params: tuple[str, ...] = ()):
    return ros_graph.start("superb_drivers", "drive_node", *args,
                           ros_args=[*BUS_PARAMS, *drive_bus_params(sock), *params])


Q2_MID = -2.74  # rad, the middle of actuator_2's range [-3.265, -2.216] rad


def run_small_profile(ros_graph, c: Client, size: float = 0.2):
    """Enable, then move actuator_2 by ``size`` towards the middle of its range."""
    ros_graph.wait_until(lambda: c.joint_states, 20.0, "joint_states")
    assert c.send_command(1).success
    n = len(c.joint_states)
    ros_graph.wait_until(lambda: len(c.joint_states) > n + 2, 10.0, "fresh joint_states")
    q0 = c.position("actuator_2")
    delta = size if q0 < Q2_MID else -size
    _goal, result = c.run(trajectory("actuator_2", q0, delta, 1.0), timeout=30.0)
    return result


def test_drive_node_started_before_its_drives_configures_once_they_appear(ros_graph, tmp_path):
    sock = str(tmp_path / "can.sock")
    drive = start_drive_node(ros_graph, sock)
    ros_graph.wait_until(lambda: "configure attempt 2 failed" in drive.log_text(), 60.0,
                         "two failed configure attempts (no drives yet)")
    assert drive.alive()
    # not configured: between two attempts (unconfigured) or during one (configuring)
    assert state(ros_graph, "drive_node") in ("unconfigured", "configuring")
    assert "CAN bus unix-p2p:" in drive.log_text()  # the reason is in the log
    start_sim_drives(ros_graph, sock)
    wait_for_state(ros_graph, "drive_node", "active", 60.0)
    c = Client(ros_graph, setpoints=False)
    result = run_small_profile(ros_graph, c)
    assert result.success, result.message


def test_motion_is_refused_in_every_state_but_active(ros_graph, tmp_path):
    sock = str(tmp_path / "can.sock")
    start_sim_drives(ros_graph, sock)
    start_drive_node(ros_graph, sock, "--managed")
    c = Client(ros_graph, setpoints=False)

    def refused_everything(label: str) -> None:
        res = c.send_command(1)
        assert not res.success and f"drive_node is {label}, not active" in res.message, \
            res.message
        res = ros_graph.call(c.lock, c.SetAxisLock.Request(joint_name="actuator_1", lock=True,
                                                           confirmed=True))
        assert not res.success and f"is {label}" in res.message, res.message
        _goal, result = c.run(trajectory("actuator_2", -3.1, 0.1, 0.5))
        assert not result.success and f"is {label}" in result.message, result.message

    assert state(ros_graph, "drive_node") == "unconfigured"
    refused_everything("unconfigured")
    assert not transition(ros_graph, "drive_node", "activate")  # not from unconfigured
    assert transition(ros_graph, "drive_node", "configure")
    assert state(ros_graph, "drive_node") == "inactive"
    refused_everything("inactive")
    assert not c.joint_states and not c.states  # nothing published while inactive
    assert transition(ros_graph, "drive_node", "activate")
    result = run_small_profile(ros_graph, c)
    assert result.success, result.message
    assert transition(ros_graph, "drive_node", "deactivate")
    refused_everything("inactive")
    ros_graph.wait_until(lambda: not c.states[-1].armed, 5.0, "disarmed")  # (last drive/state)
    assert transition(ros_graph, "drive_node", "shutdown")
    assert state(ros_graph, "drive_node") == "finalized"
    refused_everything("finalized")


def test_a_drive_power_cycled_at_rest_is_recovered_on_command(ros_graph, tmp_path):
    sock = str(tmp_path / "can.sock")
    sim = start_sim_drives(ros_graph, sock, "--power-off-time", "1.0")
    drive = start_drive_node(ros_graph, sock)
    wait_for_state(ros_graph, "drive_node", "active", 60.0)
    c = Client(ros_graph, setpoints=False)
    ros_graph.wait_until(lambda: c.states, 20.0, "drive/state")
    sim.send_signal(signal.SIGUSR1)  # drive 2 off for 1 s, then its power-on configuration
    ros_graph.wait_until(lambda: "drive rebooted: actuator_2" in drive.log_text(), 20.0,
                         "the reboot seen")
    res = c.send_command(1)
    assert not res.success and "rebooted" in res.message, res.message
    assert state(ros_graph, "drive_node") == "active"  # auto_recover false: nothing on its own
    for label in RECOVER:
        assert transition(ros_graph, "drive_node", label), label
    n = len(c.states)
    ros_graph.wait_until(lambda: len(c.states) > n, 10.0, "drive/state after the recovery")
    assert not any(a.enabled for a in c.states[-1].axes)  # nothing moves on its own
    result = run_small_profile(ros_graph, c)
    assert result.success, result.message


def test_a_drive_power_cycled_at_rest_recovers_on_its_own_with_auto_recover(ros_graph,
                                                                            tmp_path):
    sock = str(tmp_path / "can.sock")
    sim = start_sim_drives(ros_graph, sock, "--power-off-time", "1.5")
    drive = start_drive_node(ros_graph, sock, params=("-p", "auto_recover:=true"))
    wait_for_state(ros_graph, "drive_node", "active", 60.0)
    c = Client(ros_graph, setpoints=False)
    ros_graph.wait_until(lambda: c.states, 20.0, "drive/state")
    sim.send_signal(signal.SIGUSR1)
    ros_graph.wait_until(lambda: "recovering: deactivate, cleanup" in drive.log_text(), 20.0,
                         "the recovery started")
    ros_graph.wait_until(lambda: drive.log_text().count(": active") >= 2, 60.0,
                         "active again after the recovery")
    wait_for_state(ros_graph, "drive_node", "active", 10.0)
    n = len(c.states)
    ros_graph.wait_until(lambda: len(c.states) > n, 10.0, "drive/state after the recovery")
    assert all(a.heartbeat_ok and not a.enabled for a in c.states[-1].axes)
    result = run_small_profile(ros_graph, c)
    assert result.success, result.message


def test_a_drive_rebooted_mid_profile_stops_the_run_and_is_recoverable(ros_graph, tmp_path):
    sock = str(tmp_path / "can.sock")
    sim = start_sim_drives(ros_graph, sock)
    start_drive_node(ros_graph, sock)
    wait_for_state(ros_graph, "drive_node", "active", 60.0)
    c = Client(ros_graph, setpoints=False)
    ros_graph.wait_until(lambda: c.joint_states, 20.0, "joint_states")
    assert c.send_command(1).success
    q0 = c.position("actuator_2")
    goal = ros_graph.wait_future(c.action.send_goal_async(c.RunProfile.Goal(
        trajectory=trajectory("actuator_2", q0, 0.6, 3.0))), 10.0, "goal accepted")
    ros_graph.wait_until(lambda: abs(c.joint_states[-1].velocity[1]) > 0.1, 10.0, "moving")
    sim.send_signal(signal.SIGUSR2)  # drive 2 reboots at once (boot-up, power-on defaults)
    result = ros_graph.wait_future(goal.get_result_async(), 20.0, "profile result").result
    assert not result.success and "drive rebooted" in result.message, result.message
    ros_graph.wait_until(lambda: not c.states[-1].armed, 10.0, "disarmed")
    for label in RECOVER:
        assert transition(ros_graph, "drive_node", label), label
    result = run_small_profile(ros_graph, c)
    assert result.success, result.message


def test_sim_rig_hosts_the_lifecycle_nodes_and_a_power_cycled_drive_is_recovered(ros_graph):
    """The composed drive_node of sim_rig: the same lifecycle services; sim/power_cycle_drive."""
    from sensor_msgs.msg import JointState

    ros_graph.start("superb_drivers", "sim_rig", ros_args=["-p", "with_loadcells:=false"])
    wait_for_state(ros_graph, "drive_node", "active", 60.0)  # sim_rig brought it up
    c = Client(ros_graph, setpoints=False)
    ros_graph.wait_until(lambda: c.states, 20.0, "drive/state")
    pub = ros_graph.node.create_publisher(JointState, "sim/power_cycle_drive", 10)
    ros_graph.wait_until(lambda: pub.get_subscription_count() > 0, 20.0, "the sim hook")
    pub.publish(JointState(name=["actuator_2"], position=[0.5]))
    ros_graph.wait_until(lambda: any(not a.heartbeat_ok or a.fault for a in c.states[-1].axes),
                         20.0, "the lost drive in drive/state")
    assert not c.send_command(1).success
    for label in ("deactivate", "cleanup"):
        assert transition(ros_graph, "drive_node", label), label
    ros_graph.wait_until(lambda: transition(ros_graph, "drive_node", "configure"), 30.0,
                         "configured once the drive is back")
    assert transition(ros_graph, "drive_node", "activate")
    result = run_small_profile(ros_graph, c)
    assert result.success, result.message
