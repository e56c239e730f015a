"""Trajectory resampling/checks and the UNIX-socket CAN bridge."""

import itertools
import time

import can
import numpy as np
import pytest
from superb_drivers.drive.bus import BusBridge, UnixSocketBus
from superb_drivers.drive.limits import AxisLimits, TrajectoryRejected, check_trajectory, resample

LIM = {"a": AxisLimits(-1.0, 1.0, 10.0, 100.0, 5.0)}


def test_resample_onto_the_sync_grid():
    tr = resample(["a"], [0.0, 0.0105], [[0.0], [1.05]], None, 1e-3)
    assert tr.samples == 12  # 0..10 ms plus the exact final point
    assert tr.positions[-1, 0] == pytest.approx(1.05)
    assert np.allclose(tr.positions[:11, 0], np.arange(11) * 0.1)
    assert np.all(tr.torques == 0)


@pytest.mark.parametrize("args, reason", [
    ((["a"], [0.0], [[0.0]], None), "at least 2 points"),
    ((["a"], [0.0, 0.0], [[0.0], [0.1]], None), "strictly increasing"),
    ((["a"], [0.0, 1.0], [[0.0], [np.nan]], None), "NaN"),
    ((["a", "a"], [0.0, 1.0], [[0, 0], [0, 0]], None), "duplicate"),
    ((["a"], [0.0, 1.0], [[0.0, 1.0], [0.0, 1.0]], None), "positions"),
    ((["a"], [0.0, 1.0], [[0.0], [0.1]], [[1.0]]), "effort"),
])
def test_resample_rejects_bad_input(args, reason):
    with pytest.raises(TrajectoryRejected, match=reason):
        resample(*args, 1e-3)


def test_check_names_the_broken_limit():
    t = np.arange(0, 1.0001, 1e-3)
    ok = resample(["a"], t, (0.25 * (1 - np.cos(2 * np.pi * t)))[:, None], None, 1e-3)
    check_trajectory(ok, LIM, {"a": 0.0}, 0.01)
    # from rest (the held setpoint) into a move at 1.57 rad/s in one cycle: 1571 rad/s^2
    sudden = resample(["a"], t, (0.5 * np.sin(np.pi * t))[:, None], None, 1e-3)
    with pytest.raises(TrajectoryRejected, match=r"a: acceleration 1570\.79.* at t=0\.001 s"):
        check_trajectory(sudden, LIM, {"a": 0.0}, 0.01)
    with pytest.raises(TrajectoryRejected, match="starts at"):
        check_trajectory(ok, LIM, {"a": 0.3}, 0.01)
    far = resample(["a"], t, (1.5 * np.sin(np.pi * t))[:, None], None, 1e-3)
    with pytest.raises(TrajectoryRejected, match=r"a: position 1\.0.* outside"):
        check_trajectory(far, LIM, {}, 0.01)
    tq = resample(["a"], t, np.zeros((t.size, 1)), np.full((t.size, 1), 6.0), 1e-3)
    with pytest.raises(TrajectoryRejected, match=r"feedforward torque 6\.000 Nm"):
        check_trajectory(tq, LIM, {}, 0.01)


_N = itertools.count()


def test_bridge_relays_frames_between_processes_clients(tmp_path):
    channel = f"bridge-{next(_N)}-{time.monotonic_ns()}"
    local = can.Bus(interface="virtual", channel=channel)
    bridge = BusBridge(str(tmp_path / "s.sock"), can.Bus(interface="virtual", channel=channel))
    a, b = UnixSocketBus(str(tmp_path / "s.sock")), UnixSocketBus(str(tmp_path / "s.sock"))
    try:
        deadline = time.monotonic() + 2
        while bridge.client_count < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
        a.send(can.Message(arbitration_id=0x181, data=b"\x01\x02", is_extended_id=False))
        got_b, got_local = b.recv(2.0), local.recv(2.0)
        assert got_b.arbitration_id == 0x181 and bytes(got_b.data) == b"\x01\x02"
        assert got_local.arbitration_id == 0x181
        local.send(can.Message(arbitration_id=0x12345, data=b"x", is_extended_id=True))
        for bus in (a, b):
            m = bus.recv(2.0)
            assert m.is_extended_id and m.arbitration_id == 0x12345
        # a CAN FD frame (the load-cell DAQ's 64 bytes) crosses whole
        payload = bytes(range(64))
        local.send(can.Message(arbitration_id=0x0A0, data=payload, is_extended_id=False,
                               is_fd=True, bitrate_switch=True, timestamp=1234.5))
        for bus in (a, b):
            m = bus.recv(2.0)
            assert m.is_fd and m.bitrate_switch and bytes(m.data) == payload
            assert m.dlc == 64
        a.send(can.Message(arbitration_id=0x0A1, data=payload[:12], is_fd=True,
                           is_extended_id=False, timestamp=99.25))
        got = local.recv(2.0)
        assert got.is_fd and bytes(got.data) == payload[:12]
    finally:
        a.shutdown()
        b.shutdown()
        bridge.close()
        local.shutdown()


def test_virtual_bus_receive_fifo_is_bounded_and_counts_overruns():
    from superb_drivers.drive.bus import CheapCopyVirtualBus, make_bus

    channel = f"fifo_test_{time.monotonic_ns()}"
    depth = 64
    sender, slow = make_bus("virtual", channel), make_bus("virtual", channel, rx_depth=depth)
    unbounded = make_bus("virtual", channel)
    try:
        assert isinstance(slow, CheapCopyVirtualBus)
        for k in range(depth + 40):
            sender.send(can.Message(arbitration_id=0x181, data=k.to_bytes(4, "little"),
                                    is_extended_id=False))
        assert slow.rx_overruns == 40
        first = slow.recv(timeout=1.0)
        # the oldest frames were dropped: the receiver reads the newest `depth` frames
        assert int.from_bytes(first.data, "little") == 40
        received = 1
        while slow.recv(timeout=0.0) is not None:
            received += 1
        assert received == depth
        assert sender.rx_overruns == 0 and unbounded.rx_overruns == 0
        n = 0  # the bus without a bound kept every frame
        while unbounded.recv(timeout=0.0) is not None:
            n += 1
        assert n == depth + 40
    finally:
        for bus in (sender, slow, unbounded):
            bus.shutdown()


def test_virtual_bus_keeps_a_senders_timestamp():
    """A frame sent with a timestamp keeps it (the master's catch-up mode stamps each SYNC with
    the time it was due); a frame without one gets the time it was sent."""
    from superb_drivers.drive.bus import make_bus

    channel = f"stamp_test_{time.monotonic_ns()}"
    sender, receiver = make_bus("virtual", channel), make_bus("virtual", channel)
    try:
        due = time.time() - 0.05
        sender.send(can.Message(arbitration_id=0x80, data=b"", is_extended_id=False,
                                timestamp=due))
        before = time.time()
        sender.send(can.Message(arbitration_id=0x80, data=b"", is_extended_id=False))
        first, second = receiver.recv(timeout=1.0), receiver.recv(timeout=1.0)
        assert first.timestamp == due
        assert before <= second.timestamp <= time.time()
    finally:
        sender.shutdown()
        receiver.shutdown()
