"""Topic-level tests: sim_daq (simulated DAQ + production loadcell_node) over real DDS."""

from __future__ import annotations

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import SetBool, Trigger

from superb_msgs.msg import LoadCellBlock
from superb_msgs.srv import Tare

pytestmark = pytest.mark.topic

WRAP_START = 2**32 - 12_000  # the 32-bit DAQ counter wraps 1.2 s after start


class Probe:
    def __init__(self, ros_graph) -> None:
        node = ros_graph.node
        self.blocks: list[LoadCellBlock] = []
        self.diags: list[DiagnosticStatus] = []
        self.wrenches: list[WrenchStamped] = []
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(LoadCellBlock, "loadcell/blocks", self.blocks.append, qos)
        node.create_subscription(WrenchStamped, "loadcell/wrench", self.wrenches.append, 100)
        node.create_subscription(DiagnosticArray, "diagnostics", self._diag, 10)

    def _diag(self, msg: DiagnosticArray) -> None:
        self.diags.extend(s for s in msg.status if s.name == "loadcell_node: daq")

    def diag_values(self, i: int = -1) -> dict[str, str]:
        return {kv.key: kv.value for kv in self.diags[i].values}


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def test_blocks_are_gap_free_through_the_counter_wrap_with_monotonic_stamps(ros_graph) -> None:
    probe = Probe(ros_graph)
    # the simulated DAQ shares its process (and the GIL) with the node: a stall of that process
    # over the hardware's 0.25 s link_timeout read as a DAQ dropout under load (as sim_rig's)
    ros_graph.start("superb_drivers", "sim_daq", "--counter-start", str(WRAP_START),
                    ros_args=["-p", "link_timeout:=1.0"])
    ros_graph.wait_for_topic("loadcell/blocks")
    ros_graph.wait_until(lambda: len(probe.blocks) >= 250, 30.0, "250 load-cell blocks")
    blocks = list(probe.blocks)
    idx = np.array([b.first_sample_index for b in blocks], dtype=np.int64)
    counts = np.array([b.sample_count for b in blocks])
    assert np.all(counts == 100)
    assert np.all(np.diff(idx) == 100), "blocks not contiguous"
    assert all(b.gap_before == 0 for b in blocks[1:])
    assert idx[-1] > 2**32, "the run should have crossed the 32-bit counter wrap"
    stamps = np.array([_stamp(b) for b in blocks])
    dt = np.diff(stamps)
    assert np.all(dt > 0)
    # regular once the clock mapper's warm-up (3 buckets of 1000 samples: 30 blocks), where it
    # follows its first fits forward only (loadcell/clock.py), is over
    np.testing.assert_allclose(dt[30:], 100 / 10000.0, rtol=0.02)
    b = blocks[-1]
    assert len(b.raw_counts) == 300 and len(b.cell_forces) == 300 and len(b.fx) == 100
    assert len(b.saturation) == 100 and b.header.frame_id == "loadcell_link"
    assert b.sample_rate == pytest.approx(10000.0, rel=2e-3)
    assert max(abs(v) for v in b.fx) < 5.0  # at rest: preload + vibration only
    ros_graph.wait_until(lambda: len(probe.diags) >= 2, 10.0, "load-cell diagnostics")
    vals = probe.diag_values()
    assert vals["link"] == "up" and vals["gaps"] == "0" and vals["missing_samples"] == "0"
    # the drift is estimated from >= 2 s of frames: wait for the estimate to settle
    ros_graph.wait_until(
        lambda: abs(float(probe.diag_values()["clock_drift_ppm"]) - 30.0) <= 20.0, 15.0,
        "a clock drift estimate near the simulated +30 ppm")
    assert probe.diags[-1].level == DiagnosticStatus.OK
    ros_graph.wait_until(lambda: len(probe.wrenches) >= 50, 10.0, "decimated wrench")
    ws = np.array([_stamp(w) for w in probe.wrenches])
    assert np.median(np.diff(ws)) == pytest.approx(0.01, rel=0.05)


def test_injected_gap_malformed_frames_and_a_silent_daq_are_reported(ros_graph) -> None:
    probe = Probe(ros_graph)
    ros_graph.start("superb_drivers", "sim_daq", "--gap-samples", "37")
    node = ros_graph.node
    gap = node.create_client(Trigger, "sim_daq/inject_gap")
    bad = node.create_client(Trigger, "sim_daq/inject_malformed")
    conn = node.create_client(SetBool, "sim_daq/set_connected")
    ros_graph.wait_until(lambda: len(probe.blocks) >= 20, 30.0, "first blocks")
    assert ros_graph.call(gap, Trigger.Request()).success
    assert ros_graph.call(bad, Trigger.Request()).success
    ros_graph.wait_until(lambda: any(b.gap_before for b in probe.blocks), 10.0,
                         "a block with gap_before")
    gapped = [b for b in probe.blocks if b.gap_before]
    assert [b.gap_before for b in gapped] == [37]
    i = probe.blocks.index(gapped[0])
    prev = probe.blocks[i - 1]
    assert gapped[0].first_sample_index == prev.first_sample_index + prev.sample_count + 37

    def reported() -> bool:
        return bool(probe.diags) and probe.diag_values()["gaps"] == "1" and \
            probe.diag_values()["malformed_frames"] == "4"

    ros_graph.wait_until(reported, 10.0, "gap and malformed frames in diagnostics")
    assert any(d.level == DiagnosticStatus.WARN for d in probe.diags)
    req = SetBool.Request()
    req.data = False
    assert ros_graph.call(conn, req).success
    ros_graph.wait_until(
        lambda: probe.diags and probe.diags[-1].level == DiagnosticStatus.ERROR
        and probe.diag_values()["link"] == "down", 10.0, "ERROR diagnostics for a silent DAQ")
    n_before = len(probe.blocks)
    req.data = True
    assert ros_graph.call(conn, req).success
    ros_graph.wait_until(lambda: len(probe.blocks) > n_before + 5, 10.0, "blocks after reconnect")
    later = [b.gap_before for b in probe.blocks[n_before:] if b.gap_before]
    assert len(later) == 1 and later[0] > 1000  # the silent period is a reported gap


def test_tare_works_at_rest_and_is_refused_while_moving(ros_graph) -> None:
    probe = Probe(ros_graph)
    ros_graph.start("superb_drivers", "sim_daq")
    node = ros_graph.node
    tare = node.create_client(Tare, "loadcell/tare")
    moving = node.create_client(SetBool, "sim_daq/set_moving")
    ros_graph.wait_until(lambda: len(probe.blocks) >= 60, 30.0, "0.6 s of blocks")
    req = Tare.Request()
    req.duration = 0.5
    res = ros_graph.call(tare, req)
    assert res.success, res.message
    assert res.samples_used == 5000
    np.testing.assert_allclose(res.offsets, [1.2, -0.8, 0.6], atol=0.1)  # the rods' preload
    n = len(probe.blocks)
    ros_graph.wait_until(lambda: len(probe.blocks) >= n + 30, 10.0, "blocks after tare")
    tared = [b for b in probe.blocks[n + 5:]]
    assert all(b.tared for b in tared)
    forces = np.concatenate([np.asarray(b.cell_forces) for b in tared]).reshape(-1, 3)
    assert np.all(np.abs(forces.mean(axis=0)) < 0.1)
    on = SetBool.Request()
    on.data = True
    assert ros_graph.call(moving, on).success
    n = len(probe.blocks)
    ros_graph.wait_until(lambda: len(probe.blocks) >= n + 60, 10.0, "0.6 s of moving blocks")
    res = ros_graph.call(tare, req)
    assert not res.success
    assert "moving" in res.message and "joint velocity" in res.message
    np.testing.assert_allclose(res.offsets, [1.2, -0.8, 0.6], atol=0.1)  # kept


class RestingDriveState:
    """drive/state from the test node, every axis at rest, 20 Hz while the test spins (a
    stand-in for drive_node that does not see the simulated DAQ's motion)."""

    def __init__(self, node) -> None:
        from superb_msgs.msg import DriveAxisState, DriveState

        self.pub = node.create_publisher(DriveState, "drive/state", 10)
        self.msg = DriveState(axes=[DriveAxisState(joint_name=n, velocity=0.0, heartbeat_ok=True)
                                    for n in ("actuator_1", "actuator_2")])
        self.timer = node.create_timer(0.05, lambda: self.pub.publish(self.msg))


def drive_state_age(probe: Probe) -> float:
    """The age of loadcell_node's newest drive/state, from its diagnostics (inf: none)."""
    if not probe.diags:
        return float("inf")
    age = probe.diag_values().get("drive_state_age_s", "never")
    return float("inf") if age == "never" else float(age)


def test_tare_refused_from_the_signal_alone_when_the_unbalanced_rig_moves(ros_graph) -> None:
    ros_graph.start("superb_drivers", "sim_daq", "--build", "unbalanced", "--moving",
                    "--no-drive-state")
    tare = ros_graph.node.create_client(Tare, "loadcell/tare")
    probe = Probe(ros_graph)
    RestingDriveState(ros_graph.node)  # drive/state says "at rest": only the signal can tell
    ros_graph.wait_until(lambda: len(probe.blocks) >= 60, 30.0, "0.6 s of blocks")
    ros_graph.wait_until(lambda: drive_state_age(probe) < 0.5, 10.0,
                         "loadcell_node receiving drive/state")
    req = Tare.Request()
    req.duration = 0.5
    res = ros_graph.call(tare, req)
    assert not res.success and "signal moves" in res.message, res.message


def test_tare_refused_while_drive_state_is_missing_or_stale(ros_graph) -> None:
    """Without a fresh drive/state the motion check cannot see the rig: no tare. Also the
    parameters: drive_state_timeout changed at run time takes effect, read-only ones and
    values out of range are refused."""
    from tests.harness.parameters import set_parameter

    ros_graph.start("superb_drivers", "sim_daq", "--no-drive-state",
                    ros_args=["-p", "drive_state_timeout:=2.0"])
    tare = ros_graph.node.create_client(Tare, "loadcell/tare")
    probe = Probe(ros_graph)
    ros_graph.wait_until(lambda: len(probe.blocks) >= 60, 30.0, "0.6 s of blocks")
    req = Tare.Request()
    req.duration = 0.5
    res = ros_graph.call(tare, req)
    assert not res.success and "no drive/state received" in res.message, res.message
    resting = RestingDriveState(ros_graph.node)
    ros_graph.wait_until(lambda: drive_state_age(probe) < 0.5, 10.0,
                         "loadcell_node receiving drive/state")
    res = ros_graph.call(tare, req)
    assert res.success, res.message
    resting.timer.cancel()  # drive/state stops: it goes stale after drive_state_timeout
    ros_graph.wait_until(lambda: 2.5 < drive_state_age(probe) < float("inf"), 15.0,
                         "drive/state older than drive_state_timeout")
    res = ros_graph.call(tare, req)
    assert not res.success and "drive/state is stale" in res.message, res.message
    # run-time parameters: refused when out of range, applied at once when valid
    refused = set_parameter(ros_graph, "loadcell_node", "drive_state_timeout", 0.0)
    assert not refused.successful and "out of range" in refused.reason
    refused = set_parameter(ros_graph, "loadcell_node", "block_size", 50)
    assert not refused.successful and "read-only" in refused.reason
    assert set_parameter(ros_graph, "loadcell_node", "drive_state_timeout", 30.0).successful
    res = ros_graph.call(tare, req)
    assert res.success, res.message  # the same drive/state, now young enough
