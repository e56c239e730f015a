"""The project's buses as python-can interfaces (entry-point group ``can.interface``, setup.py):
``can.Bus(interface="unix" | "unix-p2p", channel=...)`` builds them, in any process."""

from __future__ import annotations

import subprocess
import sys
import time

import can
import pytest
from superb_drivers.drive.bus import (
    PROJECT_INTERFACES,
    SIMULATED_INTERFACES,
    BusBridge,
    CheapCopyVirtualBus,
    UnixSocketBus,
    make_bus,
)
from superb_drivers.drive.peer_bus import PeerSocketBus


def frame(arb: int) -> can.Message:
    return can.Message(arbitration_id=arb, data=b"\x01\x02", is_extended_id=False)


def test_can_bus_builds_the_point_to_point_master_end(tmp_path):
    path = str(tmp_path / "p2p.sock")
    device = PeerSocketBus(path, listen=True)
    master = can.Bus(interface="unix-p2p", channel=path, bitrate=250_000, connect_timeout=2.0)
    try:
        assert type(master) is PeerSocketBus and master.connected
        assert master.load_meter.bitrate == 250_000  # a keyword of the bus class, through
        assert device.recv(0.2) is None  # takes the connection
        master.send(frame(0x80))
        got = device.recv(2.0)
        assert got is not None and got.arbitration_id == 0x80
    finally:
        master.shutdown()
        device.shutdown()


def test_can_bus_builds_a_bridge_client(tmp_path):
    path = str(tmp_path / "bridge.sock")
    channel = f"interfaces-{time.monotonic_ns()}"
    local = make_bus("virtual", channel)
    bridge = BusBridge(path, make_bus("virtual", channel))
    client = can.Bus(interface="unix", channel=path)
    try:
        assert type(client) is UnixSocketBus
        deadline = time.monotonic() + 5.0
        while bridge.client_count < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        client.send(frame(0x181))
        got = local.recv(2.0)
        assert got is not None and got.arbitration_id == 0x181
    finally:
        client.shutdown()
        bridge.close()
        local.shutdown()


def test_connect_timeout_is_a_keyword_of_both(tmp_path):
    for interface in PROJECT_INTERFACES:
        t0 = time.monotonic()
        with pytest.raises(can.CanInitializationError):
            can.Bus(interface=interface, channel=str(tmp_path / "none.sock"),
                    connect_timeout=0.2)
        assert time.monotonic() - t0 < 2.0
        t0 = time.monotonic()
        with pytest.raises(can.CanInitializationError):
            make_bus(interface, str(tmp_path / "none.sock"), connect_timeout=0.2)
        assert time.monotonic() - t0 < 2.0


def test_make_bus_virtual_has_the_bounded_fifo():
    bus = make_bus("virtual", f"interfaces-{time.monotonic_ns()}", rx_depth=4, bitrate=125_000)
    try:
        assert isinstance(bus, CheapCopyVirtualBus) and bus.load_meter.bitrate == 125_000
    finally:
        bus.shutdown()


def test_every_registered_interface_counts_as_simulated():
    """What is registered (the installed entry points, read by a fresh interpreter: the build
    installs them) is the project's interfaces, each a simulated bus (is_simulated_bus)."""
    code = ("import can.interfaces as i; print(sorted(k for k, (m, _c) in i.BACKENDS.items() "
            "if m.startswith('superb_drivers.')))")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True, timeout=60)
    assert out.stdout.strip() == repr(sorted(PROJECT_INTERFACES))
    assert set(PROJECT_INTERFACES) < set(SIMULATED_INTERFACES)
