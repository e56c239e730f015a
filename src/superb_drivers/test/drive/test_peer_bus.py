"""The point-to-point CAN link (superb_drivers.drive.peer_bus): frames, kernel receive stamps,
one peer at a time, a gone peer."""

from __future__ import annotations

import threading
import time

import can
import pytest
from superb_drivers.drive.bus import make_bus
from superb_drivers.drive.peer_bus import PeerSocketBus


def frame(arb: int, data: bytes = b"\x01\x02") -> can.Message:
    return can.Message(arbitration_id=arb, data=data, is_extended_id=False)


def test_frames_cross_both_ways_stamped_when_they_were_sent(tmp_path):
    path = str(tmp_path / "p2p.sock")
    device = PeerSocketBus(path, listen=True)
    master = make_bus("unix-p2p", path)
    try:
        assert device.recv(0.2) is None  # takes the connection (stamps from then on)
        sent_at = time.time()
        master.send(frame(0x80, b""))
        time.sleep(0.05)  # the receiver is late: the stamp still says when the frame was sent
        got = device.recv(2.0)
        assert got is not None and got.arbitration_id == 0x80 and got.dlc == 0
        assert sent_at - 1e-3 <= got.timestamp <= sent_at + 0.02
        device.send(frame(0x182, b"\x00" * 8))
        back = master.recv(2.0)
        assert back is not None and back.arbitration_id == 0x182 and bytes(back.data) == bytes(8)
    finally:
        master.shutdown()
        device.shutdown()


def test_the_device_end_serves_one_master_at_a_time(tmp_path):
    path = str(tmp_path / "p2p.sock")
    device = PeerSocketBus(path, listen=True)
    device.send(frame(0x701, b"\x05"))  # nobody there yet: the frame reaches nobody
    first = PeerSocketBus(path)
    second = PeerSocketBus(path)  # waits in the backlog
    try:
        first.send(frame(0x201))
        second.send(frame(0x202))
        got = device.recv(2.0)
        assert got is not None and got.arbitration_id == 0x201
        assert device.recv(0.2) is None  # the second is not served while the first is there
        first.shutdown()
        got = device.recv(2.0)
        assert got is not None and got.arbitration_id == 0x202
        device.send(frame(0x182))
        back = second.recv(2.0)
        assert back is not None and back.arbitration_id == 0x182
    finally:
        second.shutdown()
        device.shutdown()


def test_a_gone_device_is_silence_and_a_failing_send(tmp_path):
    path = str(tmp_path / "p2p.sock")
    device = PeerSocketBus(path, listen=True)
    master = PeerSocketBus(path)
    device.recv(0.1)  # accepts the master
    device.shutdown()
    try:
        assert master.recv(0.3) is None
        with pytest.raises(can.CanOperationError, match="gone"):
            master.send(frame(0x80))
    finally:
        master.shutdown()


def test_no_device_listening_is_an_initialisation_error(tmp_path):
    with pytest.raises(can.CanInitializationError, match="no CAN peer"):
        PeerSocketBus(str(tmp_path / "none.sock"), connect_timeout=0.2)


def test_a_receiver_blocked_in_recv_returns_when_the_bus_is_shut_down(tmp_path):
    device = PeerSocketBus(str(tmp_path / "p2p.sock"), listen=True)
    result: list[object] = []
    t = threading.Thread(target=lambda: result.append(device.recv(1.0)))
    t.start()
    device.shutdown()
    t.join(timeout=3.0)
    assert not t.is_alive() and result == [None]


def test_a_frame_sent_with_a_timestamp_carries_it(tmp_path):
    """(the simulated drives' TPDOs: stamped when a drive's hardware would have sent them)"""
    path = str(tmp_path / "p2p.sock")
    device = PeerSocketBus(path, listen=True)
    master = PeerSocketBus(path)
    try:
        assert device.recv(0.2) is None  # takes the connection
        stamped = frame(0x182, b"\x00" * 8)
        stamped.timestamp = 1234.5
        device.send(stamped)
        got = master.recv(2.0)
        assert got is not None and got.timestamp == 1234.5
        device.send(frame(0x282, b"\x00" * 8))  # none: the kernel's
        got = master.recv(2.0)
        assert got is not None and abs(got.timestamp - time.time()) < 1.0
    finally:
        master.shutdown()
        device.shutdown()


def test_a_receiver_that_does_not_read_never_blocks_the_sender(tmp_path):
    """Its frames beyond about 0.1 s of traffic are its own overrun, counted, as on a CAN
    bus."""
    path = str(tmp_path / "p2p.sock")
    device = PeerSocketBus(path, listen=True)
    master = PeerSocketBus(path)
    try:
        assert device.recv(0.2) is None  # takes the connection, then reads no more
        t0 = time.monotonic()
        for _ in range(50_000):  # ~17 s of the link's traffic at 1 kHz
            master.send(frame(0x80, b""))
        assert time.monotonic() - t0 < 5.0
        assert master.overruns > 0
        got = device.recv(1.0)
        assert got is not None and got.arbitration_id == 0x80  # what fitted is there
    finally:
        master.shutdown()
        device.shutdown()
