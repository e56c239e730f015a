"""superb_drivers.lifecycle.managed: the lifecycle machinery of the driver nodes, in-process with
a fake device (no DDS traffic: a private context, the transitions called directly)."""

from __future__ import annotations

import importlib.metadata
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import rclpy
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rclpy.context import Context
from superb_drivers.lifecycle.managed import RCLPY_TESTED, ManagedDriver

from tests.harness.ros_graph import allocate_domain_id


class FakeDevice(ManagedDriver):
    """Absent until ``present`` is set; records every call."""

    def __init__(self, context: Context) -> None:
        super().__init__("fake_driver", context=context)
        self.present = threading.Event()
        self.calls: list[str] = []
        self.raise_on_configure = False

    def configure_hardware(self) -> str | None:
        self.calls.append("configure")
        if self.raise_on_configure:
            raise OSError("bus exploded")
        return None if self.present.is_set() else "no answer from the device"

    def activate_hardware(self) -> str | None:
        self.calls.append("activate")
        return None

    def deactivate_hardware(self) -> None:
        self.calls.append("deactivate")

    def release_hardware(self) -> None:
        self.calls.append("release")


@pytest.fixture
def device() -> Iterator[FakeDevice]:
    context = Context()
    rclpy.init(context=context, domain_id=allocate_domain_id())
    node = FakeDevice(context)
    try:
        yield node
    finally:
        node.stop_bring_up()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def wait_for(cond: Callable[[], Any], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.01)


def test_a_transition_the_state_does_not_have_is_refused(device: FakeDevice) -> None:
    assert device.lifecycle_state == "unconfigured"
    assert not device.transition("activate")
    assert not device.transition("deactivate")
    assert device.lifecycle_state == "unconfigured" and device.calls == []
    assert "unconfigured, not active" in (device.refusal() or "")


def test_a_failed_configure_releases_the_device_and_stays_unconfigured(device) -> None:
    assert not device.transition("configure")
    assert device.lifecycle_state == "unconfigured"
    assert device.calls == ["configure", "release"]
    device.raise_on_configure = True
    assert not device.transition("configure")  # an exception counts as a failure
    assert device.lifecycle_state == "unconfigured" and device.calls[-1] == "release"


def test_bring_up_retries_configure_until_the_device_answers(device: FakeDevice) -> None:
    device.bring_up(0.05)
    wait_for(lambda: device.attempts >= 3, 10.0, "three configure attempts")
    assert device.lifecycle_state in ("unconfigured", "configuring")  # (between, or in one)
    device.present.set()
    wait_for(lambda: device.lifecycle_state == "active", 10.0, "active")
    assert device.refusal() is None
    assert device.calls[-2:] == ["configure", "activate"]
    assert device.calls.count("configure") == device.attempts


def test_shutdown_during_the_retries_is_honoured(device: FakeDevice) -> None:
    device.bring_up(0.05)
    wait_for(lambda: device.attempts >= 2, 10.0, "two configure attempts")
    assert device.transition("shutdown", wait=10.0)
    assert device.lifecycle_state == "finalized"
    n = device.calls.count("configure")
    device.present.set()
    device.stop_bring_up()  # the thread has ended: finalized
    assert device.calls.count("configure") == n and "activate" not in device.calls


def test_recover_runs_deactivate_cleanup_configure_activate(device: FakeDevice) -> None:
    device.present.set()
    assert device.transition("configure") and device.transition("activate")
    device.calls.clear()
    device.present.clear()  # the device is still off when the recovery starts
    device.recover(0.05)
    wait_for(lambda: device.attempts >= 2, 10.0, "configure retried during the recovery")
    device.present.set()
    wait_for(lambda: device.lifecycle_state == "active", 10.0, "active again")
    assert device.calls[:3] == ["deactivate", "release", "configure"]
    assert device.calls[-2:] == ["configure", "activate"]


def test_the_rclpy_private_members_taken_over_are_those_of_a_tested_version(
        device: FakeDevice) -> None:
    """take_over_change_state reads rclpy's private lifecycle members: pinned to the versions
    it was written for (a new rclpy: read its lifecycle node, then extend RCLPY_TESTED)."""
    assert importlib.metadata.version("rclpy") in RCLPY_TESTED
    assert device._service_change_state.callback == device._on_change_state
    assert device._machine.current()[1] == "unconfigured"
    labels = {label for _id, label in device._machine.transitions()}
    assert "configure" in labels and "activate" not in labels


def _change_state(device: FakeDevice, label: str = "", transition_id: int = 0) -> bool:
    request = ChangeState.Request()
    request.transition.label = label
    request.transition.id = transition_id
    return bool(device._on_change_state(request, ChangeState.Response()).success)


def test_the_change_state_service_refuses_what_the_state_does_not_have(
        device: FakeDevice) -> None:
    assert not _change_state(device, "activate")
    assert not _change_state(device, transition_id=Transition.TRANSITION_ACTIVATE)
    assert device.lifecycle_state == "unconfigured" and device.calls == []
    device.present.set()
    assert _change_state(device, "configure")
    assert _change_state(device, transition_id=Transition.TRANSITION_ACTIVATE)
    assert device.lifecycle_state == "active"
    assert device.calls == ["configure", "activate"]
