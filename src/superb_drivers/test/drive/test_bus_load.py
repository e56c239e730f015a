"""The bus load meter (drive.bus_load) on the project's links and on any python-can bus: every
frame counted once, the master's own included, and the load of the 1 kHz cycle that results."""

from __future__ import annotations

import time
from collections import Counter

import can
import pytest
from superb_drivers.drive import bus_timing as bt
from superb_drivers.drive.bus import make_bus
from superb_drivers.drive.bus_load import BusLoadMeter, meter_bus
from superb_drivers.drive.configure import TPDO2_EVERY
from superb_drivers.drive.peer_bus import PeerSocketBus


def frame(cob: int, data: bytes = b"") -> can.Message:
    return can.Message(arbitration_id=cob, data=data, is_extended_id=False)


def test_a_plain_python_can_bus_gets_its_sends_and_receives_counted(wait):
    channel = f"busload-{time.monotonic_ns()}"
    a = can.Bus(interface="virtual", channel=channel)
    b = can.Bus(interface="virtual", channel=channel)
    try:
        meter = meter_bus(a, 500_000)
        assert meter_bus(a) is meter and meter.bitrate == 500_000  # installed once
        a.send(frame(0x080))
        b.send(frame(0x181, b"\x01\x02"))
        notifier = can.Notifier(a, [], timeout=0.05)  # canopen's way of reading a bus
        try:
            wait(lambda: len(meter.frames()) == 2, 2.0, "the received frame counted")
        finally:
            notifier.stop()
        a.send(can.Message(arbitration_id=0x1234567, is_extended_id=True))
        got = meter.frames()
        assert [(cob, data) for _t, cob, data in got] == [(0x080, b""), (0x181, b"\x01\x02")]
        assert meter.skipped == 1
        assert all(abs(t - time.time()) < 2.0 for t, _c, _d in got)
    finally:
        a.shutdown()
        b.shutdown()


def test_own_frames_given_back_by_the_bus_are_not_counted_twice():
    meter = BusLoadMeter()
    own = frame(0x201, b"\x00" * 6)
    meter.count_sent(own)
    own.is_rx = False  # as socketcan marks a frame of ours received back
    meter.on_message_received(own)
    assert len(meter.frames()) == 1


def test_both_ends_of_the_point_to_point_link_count_what_passes(tmp_path, wait):
    path = str(tmp_path / "p2p.sock")
    device = PeerSocketBus(path, listen=True)
    master = PeerSocketBus(path, bitrate=250_000)
    try:
        wait(lambda: device.recv(0.01) is not None or device.connected, 2.0, "connected")
        master.send(frame(0x080))
        assert device.recv(1.0) is not None
        device.send(can.Message(arbitration_id=0x181, data=b"\x05" * 6, is_extended_id=False,
                                timestamp=time.time() + 1e-4))  # a modelled end of frame
        assert master.recv(1.0) is not None
        for end in (master, device):
            assert [cob for _t, cob, _d in end.load_meter.frames()] == [0x080, 0x181]
        assert master.load_meter.bitrate == 250_000
    finally:
        master.shutdown()
        device.shutdown()


def test_the_one_khz_cycle_of_the_master_fits_in_half_the_bus(rig_factory, wait):
    """The master's end of the simulated bus sees the whole cycle: SYNC, both RPDO1 (sent by
    the master itself), both TPDO1 every SYNC, TPDO2 every 10th, the heartbeats; at 1 Mbit/s
    the mean load is below half the bus, the cycles with a TPDO2 above the others."""
    rig = rig_factory(pumped=True)  # make_bus virtual buses: the link meters itself
    m = rig.master
    assert m.config.sync_period == 1e-3
    meter = meter_bus(m.bus)
    assert meter is m.bus.load_meter
    assert m.wait_cycles(50)
    since = time.time()
    assert m.wait_cycles(400)
    frames = meter.frames(since)
    n = Counter(cob for _t, cob, _d in frames)
    syncs = n[0x080]
    assert syncs >= 390
    for cob in (0x201, 0x202, 0x181, 0x182):
        assert abs(n[cob] - syncs) <= 3, (hex(cob), n[cob], syncs)
    for cob in (0x281, 0x282):
        assert abs(n[cob] - syncs / TPDO2_EVERY) <= 2, (hex(cob), n[cob], syncs)
    assert n[0x701] > 0 and n[0x702] > 0 and n[0x77F] > 0  # heartbeats every 20 ms
    load = meter.cycle_load(m.config.sync_period, since)
    # without a TPDO2: SYNC + 4 frames of 6 bytes, 47 + 4 * 95 bits unstuffed, at most
    # 55 + 4 * 115 with the worst stuffing
    assert 0.427 <= load.exact.p50 <= 0.515
    assert load.exact.mean <= 0.5, load
    assert load.exact.max > load.exact.p50 + 0.18  # a cycle with both TPDO2 (2 x >= 95 bits)
    assert load.worst_case.mean > load.exact.mean
    assert load.exact.cycles >= syncs - 2


def test_a_frame_time_at_the_bus_bitrate():
    sync = bt.frame_bits(0x080, b"")
    assert bt.frame_time(sync) == pytest.approx(sync * 1e-6)
    bus = make_bus("virtual", f"busload-{time.monotonic_ns()}", bitrate=125_000)
    try:
        assert bus.load_meter.bitrate == 125_000  # type: ignore[attr-defined]
    finally:
        bus.shutdown()
