"""sim.substeps.step_drives: the fused sub-step loop gives bit-identical results to the plant
stepped with each drive's own servo loop, in every mode a drive cycle meets: tracking, torque
saturation, a following error with its fault-reaction ramp, an idle drive, a locked axis, a
chunk listener."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator

import can
import canopen
import pytest
import superb_drivers.sim.drive as sim_drive
from superb_drivers.drive import cia402 as c
from superb_drivers.drive.eds import default_eds_path
from superb_drivers.drive.units import COUNTS_PER_RAD
from superb_drivers.sim.drive import SimulatedDriveSet
from superb_drivers.sim.plant import make_plant
from superb_drivers.sim.substeps import step_drives, torques_of

from .test_drive_protocol import drive_to_enabled, map_default_pdos

_CHANNELS = itertools.count()
T = 1e-3


class Rig:
    """A simulated drive set on its own virtual bus, enabled over SDO, cycled by the test."""

    def __init__(self, fused: bool) -> None:
        channel = f"substeps-{next(_CHANNELS)}"
        self.net = canopen.Network(can.Bus(interface="virtual", channel=channel))
        self.net.connect()
        self.plant = make_plant("superb", "balanced")
        self.chunks: list[float] = []
        self.plant.add_chunk_listener(lambda t, q, qd, qdd: self.chunks.extend(q[:, 0]))
        self.set = SimulatedDriveSet(self.plant, can.Bus(interface="virtual", channel=channel),
                                     (1, 2), free_run=False)
        self.fused = fused
        self.set.start()
        self.nodes = []
        for nid in (1, 2):
            rn = canopen.RemoteNode(nid, str(default_eds_path()))
            self.net.add_node(rn)
            rn.nmt.state = "OPERATIONAL"
            self.nodes.append(rn)

    def enable(self, wait) -> None:
        wait(lambda: all(d.node.nmt.state == "OPERATIONAL" for d in self.set.drives), 5.0,
             "operational")
        for rn in self.nodes:
            map_default_pdos(rn)
            rn.sdo[c.MODES_OF_OPERATION].raw = c.MODE_CSP
            drive_to_enabled(rn, wait)

    def cycle(self, targets: tuple[float, float] | None = None) -> None:
        if targets is not None:
            for d, q in zip(self.set.drives, targets, strict=True):
                d._store(c.TARGET_POSITION, 0, round(q * COUNTS_PER_RAD))
        step = step_drives if self.fused else (
            lambda plant, drives, duration, host_time=None: plant.step(
                torques_of(drives, plant.substep), duration, host_time))
        original = sim_drive.step_drives
        sim_drive.step_drives = step  # type: ignore[assignment]
        try:
            with self.set._lock:
                self.set._run_cycle(T, new_setpoint=True, send_tpdos=False)
        finally:
            sim_drive.step_drives = original

    def snapshot(self) -> tuple[object, ...]:
        p = self.plant
        servos = tuple((d.servo.velocity, d.servo.integral, d.servo.error,
                        d.servo.torque_command, d.servo.limit_active, d.state)
                       for d in self.set.drives)
        return (p.t, tuple(p._q), tuple(p._qd), tuple(p._qdd), tuple(p._tau), servos)

    def close(self) -> None:
        self.set.stop()
        self.net.disconnect()


@pytest.fixture
def rigs(wait) -> Iterator[tuple[Rig, Rig]]:
    pair = (Rig(fused=False), Rig(fused=True))
    for r in pair:
        r.enable(wait)
    yield pair
    for r in pair:
        r.close()


def run_both(rigs: tuple[Rig, Rig], targets: list[tuple[float, float] | None]
             ) -> list[tuple[object, ...]]:
    """Cycle both rigs through ``targets``, comparing their states after every cycle; the
    states."""
    seen = []
    for k, target in enumerate(targets):
        for r in rigs:
            r.cycle(target)
        snap = rigs[0].snapshot()
        assert snap == rigs[1].snapshot(), f"cycle {k}"
        seen.append(snap)
    assert rigs[0].chunks == rigs[1].chunks
    assert len(rigs[0].chunks) == 10 * len(targets)  # the listener saw every sub-step
    return seen


def test_tracking_a_motion_then_saturating_the_torque_is_bit_identical(rigs) -> None:
    q0 = tuple(rigs[0].plant._q)
    motion = [(q0[0] + 0.3 * (1 - math.cos(k * 0.01)), q0[1] - 0.1 * math.sin(k * 0.02))
              for k in range(300)]
    jump = [(q0[0] + 0.3, q0[1] + 0.8)] * 30  # a step: the torque saturates
    seen = run_both(rigs, [*motion, *jump])
    tau_max = rigs[1].set.drives[1]._config()["tau_max"]
    assert any(abs(servos[1][3]) == tau_max for *_, servos in seen)  # type: ignore[index]


def test_a_following_error_ramp_and_fault_are_bit_identical(rigs) -> None:
    for r in rigs:  # a tight following-error window: the jump below trips it
        for d in r.set.drives:
            d._store(c.FOLLOWING_ERROR_WINDOW, 0, 200)
            d._cfg = {}
    q0 = tuple(rigs[0].plant._q)
    run_both(rigs, [(q0[0] + 0.05, q0[1])] * 5 + [None] * 400)
    states = [d.state for d in rigs[1].set.drives]
    assert c.State.FAULT in states or c.State.FAULT_REACTION_ACTIVE in states


def test_a_locked_axis_and_an_idle_drive_are_bit_identical(rigs) -> None:
    for r in rigs:
        r.plant.set_locked(1, True)
        r.set.drives[0].state = c.State.SWITCHED_ON  # idle: no torque, velocity estimated
    q0 = tuple(rigs[0].plant._q)
    run_both(rigs, [(q0[0], q0[1] + 0.01 * k) for k in range(100)])
    assert rigs[1].plant._qd[1] == 0.0
