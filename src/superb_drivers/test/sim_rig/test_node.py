"""Topic-level tests of drive_node on the simulated rig (real processes, real DDS)."""

from __future__ import annotations

import itertools
import math
import signal
import time

import pytest
from superb_drivers.sim.overrides import cli_args

from tests.harness.sim_drives import cyclic_processes, drive_bus_params, start_sim_drives

pytestmark = pytest.mark.topic

Q2_START = -3.1059755  # actuator_2 at theta = (45, 150) deg (start_pose psi_2)
Q1_START = -0.2961002


def trajectory(joint: str, q0: float, delta: float, duration: float, points: int = 101):
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    msg = JointTrajectory()
    msg.joint_names = [joint]
    for k in range(points):
        t = duration * k / (points - 1)
        p = JointTrajectoryPoint()
        p.positions = [q0 + 0.5 * delta * (1 - math.cos(math.pi * t / duration))]
        p.time_from_start = Duration(sec=int(t), nanosec=round((t - int(t)) * 1e9))
        msg.points.append(p)
    return msg


class Client:
    """Subscriptions, service and action clients of one test."""

    def __init__(self, graph, setpoints: bool = True) -> None:
        """``setpoints``: subscribe to drive/setpoints (500 Hz while an axis is enabled): a test
        node that also calls services falls behind on them and answers arrive late."""
        from rclpy.action import ActionClient
        from sensor_msgs.msg import JointState

        from superb_msgs.action import RunProfile
        from superb_msgs.msg import DriveState
        from superb_msgs.srv import DriveCommand, SetAxisLock

        node = graph.node
        self.graph = graph
        self.joint_states: list = []
        self.setpoints: list = []
        self.states: list = []
        node.create_subscription(JointState, "joint_states", self.joint_states.append, 100)
        if setpoints:
            node.create_subscription(JointState, "drive/setpoints", self.setpoints.append, 2000)
        node.create_subscription(DriveState, "drive/state", self.states.append, 10)
        self.command = node.create_client(DriveCommand, "drive/command")
        self.lock = node.create_client(SetAxisLock, "drive/set_lock")
        self.action = ActionClient(node, RunProfile, "drive/run_profile")
        self.DriveCommand, self.SetAxisLock, self.RunProfile = DriveCommand, SetAxisLock, RunProfile

    def position(self, joint: str) -> float:
        msg = self.joint_states[-1]
        return msg.position[list(msg.name).index(joint)]

    def send_command(self, command: int, joints=()):
        req = self.DriveCommand.Request(command=command, joint_names=list(joints))
        return self.graph.call(self.command, req, timeout=20.0)

    def run(self, traj, timeout: float = 20.0):
        g = self.graph
        g.wait_for_action_server(self.action, 20.0)
        goal = g.wait_future(self.action.send_goal_async(self.RunProfile.Goal(trajectory=traj)),
                             10.0, "goal accepted")
        return goal, g.wait_future(goal.get_result_async(), timeout, "profile result").result


def start_rig(ros_graph, setpoints: bool = True):
    ros_graph.start("superb_drivers", "sim_rig", ros_args=["-p", "with_loadcells:=false"])
    client = Client(ros_graph, setpoints)
    ros_graph.wait_until(lambda: client.joint_states, 30.0, "joint_states")
    return client


def test_enable_run_profile_joint_states_follow(ros_graph):
    c = start_rig(ros_graph)
    ros_graph.wait_until(lambda: c.states, 10.0, "drive/state")
    assert not c.states[-1].armed
    res = c.send_command(1)
    assert res.success, res.message
    ros_graph.wait_until(lambda: c.states[-1].armed and all(
        a.state == "OPERATION_ENABLED" for a in c.states[-1].axes), 5.0, "armed state")
    q0 = c.position("actuator_2")
    assert abs(q0 - Q2_START) < 1e-3
    c.joint_states.clear()
    c.setpoints.clear()
    _goal, result = c.run(trajectory("actuator_2", q0, 0.3, 0.6))
    assert result.success, result.message
    from superb_drivers.sim_rig.node import SIM_SYNC_RATE

    samples = round(0.6 * SIM_SYNC_RATE) + 1  # resampled onto the simulated rig's SYNC grid
    assert result.samples_sent == samples
    assert 0 < result.max_tracking_error < 5e-3
    ros_graph.wait_until(lambda: abs(c.position("actuator_2") - (q0 + 0.3)) < 1e-3, 5.0,
                         "joint_states at the goal")
    # joint_states follow the per-cycle setpoints (compared at equal stamps). The setpoints
    # come in bursts of 50 cycles, the joint states one by one: wait for the setpoints of the
    # last joint state's whole window (counting messages was a race: the at-rest cycles before
    # the goal started filled the count while the end of the motion was still in flight)
    stamp_of = lambda m: m.header.stamp.sec + m.header.stamp.nanosec * 1e-9  # noqa: E731
    last_js = stamp_of(c.joint_states[-1])
    ros_graph.wait_until(lambda: c.setpoints and stamp_of(c.setpoints[-1]) >= last_js + 0.02,
                         10.0, "the setpoints of every cycle up to the last joint state")
    sp = [(stamp_of(m), m.position[1]) for m in c.setpoints]
    first_sp = sp[0][0]
    compared = 0
    for js in c.joint_states:
        t = stamp_of(js)
        if t - 0.02 < first_sp or t > last_js:
            continue  # its window is not wholly among the setpoints received
        # the position fed back at t is a setpoint sent up to a few cycles before t (CSP
        # latency, plus scheduling latency of two processes on a loaded machine: +-20 ms)
        window = [s[1] for s in sp if abs(s[0] - t) <= 0.02]
        assert min(abs(js.position[1] - v) for v in window) < 5e-3, (t, js.position[1])
        compared += 1
    assert compared > 50
    # one joint state per 2nd SYNC (250 of 500 Hz), each stamped with its SYNC's due time: a
    # regular series (a slip of the schedule, counted in lost_sync_cycles, would widen one gap)
    stamps = [js.header.stamp.sec + js.header.stamp.nanosec * 1e-9 for js in c.joint_states]
    gaps = [b - a for a, b in itertools.pairwise(stamps)]
    assert min(gaps) > 0  # never a repeated or an older state
    regular = sum(abs(g - 2.0 / SIM_SYNC_RATE) < 1e-5 for g in gaps)
    assert regular >= 0.98 * len(gaps), sorted(gaps)[-5:]


def test_profile_past_a_limit_is_refused_before_motion(ros_graph):
    c = start_rig(ros_graph)
    assert c.send_command(1).success
    q0 = c.position("actuator_2")
    n_before = len(c.setpoints)
    _goal, result = c.run(trajectory("actuator_2", q0, 1.5, 2.0))  # beyond -2.216 rad
    assert not result.success
    assert "outside the actuator range" in result.message
    assert result.samples_sent == 0
    ros_graph.spin_for(0.3)
    assert abs(c.position("actuator_2") - q0) < 1e-4
    assert all(abs(m.position[1] - q0) < 1e-4 for m in c.setpoints[n_before:])


def test_locked_axis_holds_and_a_slip_faults_the_run(ros_graph):
    from sensor_msgs.msg import JointState

    c = start_rig(ros_graph, setpoints=False)
    res = ros_graph.call(c.lock, c.SetAxisLock.Request(joint_name="actuator_1", lock=True,
                                                       confirmed=False))
    assert res.success and "locked" in res.message  # auto-confirmed in simulation
    assert c.send_command(1).success
    ros_graph.wait_until(lambda: c.states and c.states[-1].axes[0].locked
                         and not c.states[-1].axes[0].enabled
                         and c.states[-1].axes[1].enabled, 5.0, "axis 1 locked, axis 2 enabled")
    # the simulation says who confirmed: nobody but the simulation
    assert c.states[-1].simulated_bus and c.states[-1].axes[0].lock_confirmed_by == "simulation"
    q1_locked = c.position("actuator_1")
    _goal, result = c.run(trajectory("actuator_2", c.position("actuator_2"), 0.3, 0.5))
    assert result.success, result.message
    assert abs(c.position("actuator_1") - q1_locked) < 1e-5  # did not move
    # now the lock slips during a run
    slip = ros_graph.node.create_publisher(JointState, "sim/force_lock_slip", 10)
    ros_graph.wait_until(lambda: slip.get_subscription_count() > 0, 10.0, "slip hook")
    goal_future = c.action.send_goal_async(c.RunProfile.Goal(
        trajectory=trajectory("actuator_2", c.position("actuator_2"), -0.3, 2.0)))
    goal = ros_graph.wait_future(goal_future, 10.0, "goal accepted")
    ros_graph.wait_until(lambda: abs(c.joint_states[-1].velocity[1]) > 0.05, 5.0, "moving")
    slip.publish(JointState(name=["actuator_1"], position=[0.01]))
    result = ros_graph.wait_future(goal.get_result_async(), 10.0, "result").result
    assert not result.success
    assert "locked axis actuator_1 moved" in result.message
    ros_graph.wait_until(lambda: not c.states[-1].armed, 5.0, "disarmed")


def _kill_mid_profile(ros_graph, tmp_path, with_cyclic_process: bool):
    """sim_drives and drive_node in processes of their own (point-to-point CAN link); drive_node
    SIGKILLed (its process group) while actuator_2 moves fast, its cyclic process too if asked.
    Returns the socket, the time of the kill and what drive_node logged."""
    import psutil

    sock = str(tmp_path / "can.sock")
    start_sim_drives(ros_graph, sock)
    drive = ros_graph.start("superb_drivers", "drive_node",
                            ros_args=[*cli_args("drive_node"), *drive_bus_params(sock)])
    c = Client(ros_graph)
    ros_graph.wait_until(lambda: c.joint_states, 30.0, "joint_states")
    assert c.send_command(1).success
    q0 = c.position("actuator_2")
    goal_future = c.action.send_goal_async(c.RunProfile.Goal(
        trajectory=trajectory("actuator_2", q0, 0.8, 2.0)))
    ros_graph.wait_future(goal_future, 10.0, "goal accepted")
    ros_graph.wait_until(lambda: abs(c.joint_states[-1].velocity[1]) > 0.3, 10.0, "moving fast")
    cyclic = cyclic_processes(drive.popen.pid)
    assert len(cyclic) == 1, "drive_node runs its master in a cyclic process"
    drive.expected_exit = True
    drive.send_signal(signal.SIGKILL)
    if with_cyclic_process:
        cyclic[0].kill()
    drive.wait(5.0)
    t_kill = time.monotonic()
    _gone, alive = psutil.wait_procs(cyclic, timeout=15.0)
    assert not alive, "the cyclic process outlived drive_node"
    return sock, t_kill, drive.log_text()


def _drive_2(sock):
    """A CANopen client of drive 2 on the link (the device end serves it once the master's
    process is gone)."""
    import canopen
    from superb_drivers.drive.eds import default_eds_path
    from superb_drivers.drive.peer_bus import PeerSocketBus

    net = canopen.Network(PeerSocketBus(sock))
    net.NOTIFIER_CYCLE = 0.1
    net.connect()
    node = canopen.RemoteNode(2, str(default_eds_path()))
    net.add_node(node)
    return net, node


def test_killing_drive_node_leaves_its_cyclic_process_to_stop_the_drives(ros_graph, tmp_path):
    """drive_node dies mid-profile; its cyclic process stops the profile on its controlled stop,
    disables the drives and ends: drive 2 is at rest, disabled (and faulted once the master's
    heartbeat has been missing for the drives' consumer time)."""
    from superb_drivers.drive import cia402

    sock, _t_kill, log = _kill_mid_profile(ros_graph, tmp_path, with_cyclic_process=False)
    assert "drive_node gone: stopping the drives" in log
    assert "controlled stop not done" not in log
    net, node = _drive_2(sock)
    try:
        assert (cia402.decode_statusword(node.sdo[cia402.STATUSWORD].raw)
                in (cia402.State.SWITCH_ON_DISABLED, cia402.State.FAULT))
        ros_graph.wait_until(
            lambda: abs(node.sdo[cia402.VELOCITY_ACTUAL].raw) / (2**20 / (2 * math.pi)) < 0.05,
            5.0, "drive 2 at rest")
    finally:
        net.disconnect()


def test_killing_drive_node_and_its_cyclic_process_faults_the_drives(ros_graph, tmp_path):
    """No master left at all: the drives' own watchdogs (master heartbeat, RPDO deadline) stop
    them."""
    from superb_drivers.drive import cia402

    sock, t_kill, _log = _kill_mid_profile(ros_graph, tmp_path, with_cyclic_process=True)
    net, node = _drive_2(sock)
    try:
        ros_graph.wait_until(
            lambda: cia402.decode_statusword(node.sdo[cia402.STATUSWORD].raw)
            == cia402.State.FAULT, 8.0, "drive 2 in FAULT after the master died")
        assert node.sdo[cia402.ERROR_CODE].raw in (cia402.EMCY_HEARTBEAT,
                                                   cia402.EMCY_RPDO_TIMEOUT)
        velocity = abs(node.sdo[cia402.VELOCITY_ACTUAL].raw) / (2**20 / (2 * math.pi))
        assert velocity < 0.05
        assert time.monotonic() - t_kill < 8.0
    finally:
        net.disconnect()


def test_build_parameter_swaps_the_simulated_build_at_rest(ros_graph):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    start_rig(ros_graph)
    node = ros_graph.node
    set_client = node.create_client(SetParameters, "sim_rig/set_parameters")
    get_client = node.create_client(GetParameters, "sim_rig/get_parameters")

    def set_build(value: str):
        param = Parameter(name="build", value=ParameterValue(
            type=ParameterType.PARAMETER_STRING, string_value=value))
        return ros_graph.call(set_client, SetParameters.Request(parameters=[param])).results[0]

    assert set_build("unbalanced").successful
    got = ros_graph.call(get_client, GetParameters.Request(names=["build"]))
    assert got.values[0].string_value == "unbalanced"
    refused = set_build("half-balanced")
    assert not refused.successful and "balanced, unbalanced" in refused.reason
    got = ros_graph.call(get_client, GetParameters.Request(names=["build"]))
    assert got.values[0].string_value == "unbalanced"
    # every other sim_rig parameter is what the rig was built from: read-only
    from tests.harness.parameters import set_parameter

    res = set_parameter(ros_graph, "sim_rig", "sync_rate", 1000.0)
    assert not res.successful and "read-only" in res.reason


def test_following_error_limit_changed_at_run_time_is_used_by_the_next_profile(ros_graph):
    from tests.harness.parameters import get_parameter, set_parameter

    c = start_rig(ros_graph, setpoints=False)
    assert c.send_command(1).success
    q0 = c.position("actuator_2")
    _goal, result = c.run(trajectory("actuator_2", q0, 0.3, 0.6))
    assert result.success, result.message
    error = result.max_tracking_error
    # refused with the reason, nothing changed: out of range, at or above the drives' own
    # window (the drive would fault first), read-only
    refused = set_parameter(ros_graph, "drive_node", "following_error_limit", 5.0)
    assert not refused.successful and "out of range" in refused.reason
    refused = set_parameter(ros_graph, "drive_node", "following_error_limit", 0.5)
    assert not refused.successful and "below drive_following_error_window" in refused.reason
    for name, value in (("drive_following_error_window", 0.1), ("interface", "socketcan"),
                        ("sync_rate", 1000.0)):
        refused = set_parameter(ros_graph, "drive_node", name, value)
        assert not refused.successful and "read-only" in refused.reason, name
    assert get_parameter(ros_graph, "drive_node", "following_error_limit") == 0.05
    # a limit below the error this profile makes: the next run of it is aborted by it
    limit = round(error / 3, 6)
    assert limit >= 1e-5
    assert set_parameter(ros_graph, "drive_node", "following_error_limit", limit).successful
    _goal, result = c.run(trajectory("actuator_2", c.position("actuator_2"), -0.3, 0.6))
    assert not result.success
    assert "following error" in result.message and f"beyond {limit} rad" in result.message
    assert result.samples_sent > 0, result.message  # the profile started: aborted in motion


def test_on_the_link_to_sim_drives_the_cycle_is_lock_stepped(ros_graph, tmp_path):
    """drive_node on the point-to-point link to sim_drives (the rig's layout, interface
    unix-p2p): a simulated bus, so the cycle is lock-stepped (sync_clock auto) with the rig's
    watchdogs; the simulation-only parameters are accepted, read-only ones stay read-only, and
    a lock still needs its confirmation (the refusals on a real bus: test_real_bus.py)."""
    from tests.harness.parameters import set_parameter

    sock = str(tmp_path / "can.sock")
    start_sim_drives(ros_graph, sock)
    bus = [*cli_args("drive_node"), *drive_bus_params(sock)]
    drive = ros_graph.start("superb_drivers", "drive_node", ros_args=bus)
    c = Client(ros_graph, setpoints=False)
    ros_graph.wait_until(lambda: c.joint_states and c.states, 30.0, "joint_states, drive/state")
    assert "the SYNC cycle lock-stepped" in drive.log_text()
    assert c.states[-1].simulated_bus
    res = set_parameter(ros_graph, "drive_node", "sync_catch_up_in_profile", 0.4)
    assert res.successful, res.reason
    res = set_parameter(ros_graph, "drive_node", "sync_catch_up", 0.05)
    assert not res.successful and "read-only" in res.reason
    # an unconfirmed lock stays unconfirmed: the operator has to confirm it
    res = ros_graph.call(c.lock, c.SetAxisLock.Request(joint_name="actuator_1", lock=True,
                                                       confirmed=False))
    assert res.success, res.message
    n = len(c.states)
    ros_graph.wait_until(lambda: len(c.states) > n + 1, 10.0, "drive/state after the lock")
    assert not c.states[-1].axes[0].locked
