"""The drive master's front (superb_drivers.drive.front): both masters, the in-process
``DriveMaster`` on a virtual bus with simulated drives in this process and ``CyclicMaster`` on
the point-to-point link to simulated drives in a process of their own, meet
``DriveMasterFront`` member by member and behave the same through it."""

from __future__ import annotations

import inspect
import os
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
from superb_drivers.drive.bus import make_bus
from superb_drivers.drive.bus_timing import CycleLoad
from superb_drivers.drive.config import MasterConfig
from superb_drivers.drive.cyclic_messages import BusSpec
from superb_drivers.drive.front import DriveMasterFront, ProfileHandle
from superb_drivers.drive.limits import model_axis_limits, resample
from superb_drivers.drive.master import DriveMaster
from superb_drivers.drive.remote import CyclicMaster
from superb_drivers.drive.state import DriveError, FeedbackSample, Snapshot
from superb_drivers.sim.drive import SimulatedDriveSet
from superb_drivers.sim.plant import make_plant

from .conftest import JOINTS, wait_for


@dataclass
class ForeignRun:
    """A handle that meets ProfileHandle but that no master returned."""

    progress: float = 0.0
    tracking_error: float = 0.0
    max_tracking_error: float = 0.0
    samples_sent: int = 0
    success: bool = False
    message: str = ""
    errors: list[float] = field(default_factory=list)
    done: threading.Event = field(default_factory=threading.Event)


def protocol_members(proto: type) -> dict[str, Any]:
    """The members ``proto`` declares: name -> its function or property."""
    return {name: value for name, value in vars(proto).items()
            if not name.startswith("_") and (callable(value) or isinstance(value, property))}


def parameters(fn: Any) -> list[tuple[str, Any, Any]]:
    """(name, kind, default) of each parameter: what a caller relies on (annotations are
    mypy's part, checked statically)."""
    return [(p.name, p.kind, p.default) for p in inspect.signature(fn).parameters.values()]


def config() -> MasterConfig:
    from superb_kinematics.params import load_params

    l1, l2 = model_axis_limits(load_params("superb"))
    # generous communication timeouts: the test machine is shared and often overloaded
    return MasterConfig(joint_names=JOINTS, node_ids=(1, 2),
                        limits={"actuator_1": l1, "actuator_2": l2},
                        drive_heartbeat_timeout=1.0, drive_consumer_timeout=1.0,
                        rpdo_deadline=0.5, feedback_timeout=0.5, sdo_timeout=2.0,
                        state_timeout=5.0)


@pytest.fixture(params=["in_process", "cyclic_process"])
def master(request: pytest.FixtureRequest) -> Iterator[DriveMasterFront]:
    """A master of each kind, not yet configured, on simulated drives; closed afterwards."""
    front: DriveMasterFront
    if request.param == "in_process":
        channel = f"fronttest-{time.monotonic_ns()}"
        plant = make_plant("superb", "balanced")
        sim = SimulatedDriveSet(plant, make_bus("virtual", channel), (1, 2)).start()
        front = DriveMaster(config(), make_bus("virtual", channel),
                            lock_actuator=plant.set_locked)
        try:
            yield front
        finally:
            front.close()
            sim.stop()
    else:
        drives = request.getfixturevalue("drives")
        front = CyclicMaster(config(), BusSpec("unix-p2p", drives), priority=0)
        try:
            yield front
        finally:
            front.close()


def test_every_member_of_the_front_is_there_with_its_signature(master: DriveMasterFront) -> None:
    members = protocol_members(DriveMasterFront)
    assert {"configure", "activate", "deactivate", "close", "start", "command", "set_lock",
            "restore_locks", "start_profile", "cancel_profile", "snapshot", "feedback_sample",
            "sync_periods", "sync_lateness", "wait_cycles", "bus_load", "config", "configured",
            "active", "axes", "lost_sync_cycles", "cycle_pid", "realtime", "on_setpoints",
            "record"} <= set(members)
    cls = type(master)
    for name, declared in members.items():
        # (looked up without running a property: an unconfigured master has no state yet)
        own = inspect.getattr_static(master, name, None)
        assert own is not None, f"{cls.__name__} has no {name}"
        if isinstance(declared, property):
            if declared.fset is not None:  # settable in the front: a settable property here
                assert isinstance(own, property) and own.fset is not None, name
            continue
        assert parameters(getattr(cls, name)) == parameters(declared), (
            f"{cls.__name__}.{name}{inspect.signature(getattr(cls, name))} != "
            f"{inspect.signature(declared)}")


def test_a_short_session_runs_the_same_through_the_front(master: DriveMasterFront) -> None:
    assert not master.configured and not master.active
    assert master.configure() is master and master.configured and not master.active
    assert master.activate() is master and master.active
    assert master.wait_cycles(20)
    wait_for(lambda: master.feedback_sample() is not None, 5.0, "feedback")
    assert isinstance(master.feedback_sample(), FeedbackSample)
    assert master.cycle_pid > 0 and (master.cycle_pid == os.getpid()) == isinstance(
        master, DriveMaster)
    wait_for(lambda: master.realtime, 5.0, "the real-time set-up reported")

    assert "locked" in master.set_lock("actuator_1", True, True)
    with pytest.raises(DriveError):
        master.command(1, ["actuator_1"])  # a locked axis is never enabled
    master.command(1, ["actuator_2"])
    snap = master.snapshot()
    assert isinstance(snap, Snapshot) and snap.armed
    assert [a.joint_name for a in master.axes] == list(JOINTS)
    assert snap.axes[0].locked and not snap.axes[0].enabled and snap.axes[1].enabled

    streamed: list[float] = []
    master.on_setpoints = lambda stamp, _q, _tau: streamed.append(stamp)
    record: list[tuple[float, ...]] = []
    master.record = record
    q0 = snap.axes[1].position
    t = np.linspace(0.0, 0.5, 51)
    q = q0 + 0.1 * (0.5 - 0.5 * np.cos(np.pi * t / 0.5))
    traj = resample(["actuator_2"], t, q[:, None], None, master.config.sync_period)
    since = time.time()
    run: ProfileHandle = master.start_profile(traj)
    with pytest.raises(DriveError, match="not a profile run of this master"):
        master.cancel_profile(ForeignRun())
    assert run.done.wait(20.0), "profile did not end"
    assert run.success, run.message
    assert run.progress == pytest.approx(1.0) and run.samples_sent == traj.samples
    assert 0.0 <= run.tracking_error <= run.max_tracking_error < 0.01
    # every cycle's error, also across the cyclic process' link
    assert len(run.errors) > traj.samples // 2 and max(run.errors) == run.max_tracking_error
    wait_for(lambda: abs(master.snapshot().axes[1].position - (q0 + 0.1)) < 2e-3, 5.0,
             "actuator_2 at the goal")
    wait_for(lambda: len(streamed) >= traj.samples and len(record) >= traj.samples, 5.0,
             "the setpoints streamed and recorded")
    master.on_setpoints = None
    master.record = None
    assert master.on_setpoints is None and master.record is None

    assert master.sync_periods(last=50).size == 50
    assert master.sync_lateness(last=50).size == 50
    assert isinstance(master.lost_sync_cycles, int)
    load = master.bus_load(master.config.sync_period, since=since)
    assert isinstance(load, CycleLoad) and load.exact.cycles > 100
    master.config = master.config  # a run-time change goes through on both

    master.deactivate()
    assert master.configured and not master.active
    snap = master.snapshot()
    assert not snap.armed and not any(a.enabled for a in snap.axes)
    master.close()
    master.close()  # idempotent
    assert not master.active
