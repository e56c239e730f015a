"""Fixtures for protocol-level tests of the simulated drives (one virtual CAN bus per test)."""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterator
from typing import Any

import can
import canopen
import pytest
from superb_drivers.drive.eds import default_eds_path
from superb_drivers.sim.drive import SimulatedDriveSet
from superb_drivers.sim.plant import make_plant

from tests.harness.ros_graph import wait_until

_CHANNELS = itertools.count()


def wait_for(cond: Callable[[], Any], timeout: float, what: str) -> Any:
    """Poll ``cond`` until truthy; fail with ``what`` after ``timeout`` s (no ROS node here)."""
    return wait_until(cond, timeout, what, spin=None, poll=0.002)


class FrameLog(can.Listener):
    """Every frame the test client sees."""

    def __init__(self) -> None:
        self.frames: list[can.Message] = []

    def on_message_received(self, msg: can.Message) -> None:
        self.frames.append(msg)

    def with_id(self, cob: int) -> list[can.Message]:
        return [m for m in list(self.frames) if m.arbitration_id == cob]


@pytest.fixture
def channel() -> str:
    return f"simtest-{next(_CHANNELS)}-{time.monotonic_ns()}"


@pytest.fixture
def client(channel: str) -> Iterator[tuple[canopen.Network, FrameLog]]:
    """A test CANopen client (created before the drives so it sees their boot-up)."""
    net = canopen.Network(can.Bus(interface="virtual", channel=channel))
    net.NOTIFIER_CYCLE = 0.1
    log = FrameLog()
    net.listeners.append(log)
    net.connect()
    yield net, log
    net.disconnect()


@pytest.fixture
def sim(channel: str, client) -> Iterator[SimulatedDriveSet]:
    plant = make_plant("superb", "balanced")
    drives = SimulatedDriveSet(plant, can.Bus(interface="virtual", channel=channel), (1, 2))
    drives.start()
    yield drives
    drives.stop()


@pytest.fixture
def node(client, sim) -> canopen.RemoteNode:
    net, _log = client
    rn = canopen.RemoteNode(1, str(default_eds_path()))
    net.add_node(rn)
    return rn


@pytest.fixture
def wait() -> Callable[..., Any]:
    return wait_for
