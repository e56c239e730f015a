"""SimulatedDriveSet's time: plant time follows the SYNCs' stamps, whatever their spacing."""

from __future__ import annotations

import itertools

import can
import pytest
from superb_drivers.sim.drive import SimulatedDriveSet
from superb_drivers.sim.plant import make_plant

_CHANNELS = itertools.count()
T = 1e-3


@pytest.fixture
def drive_set():
    plant = make_plant("superb", "balanced")
    bus = can.Bus(interface="virtual", channel=f"driveset-{next(_CHANNELS)}")
    drives = SimulatedDriveSet(plant, bus, (1, 2), free_run=False)
    yield drives
    bus.shutdown()


def test_plant_time_keeps_to_the_sync_stamps_late_or_early(drive_set):
    plant = drive_set.plant
    t0 = 1_000_000.0
    assert drive_set._follow_sync_time(t0, T, 0.0) == T  # the first SYNC sets the base
    plant.step(lambda _t: (0.0, 0.0), T)
    # on time: one period
    assert drive_set._follow_sync_time(t0 + T, T, 0.0) == pytest.approx(T)
    plant.step(lambda _t: (0.0, 0.0), T)
    # the next one 2.5 ms late: the drives held their targets meanwhile, simulated before the
    # state at that SYNC is sampled
    before = plant.t
    assert drive_set._follow_sync_time(t0 + 4.5 * T, T, 0.0) == pytest.approx(T)
    assert plant.t - before == pytest.approx(2.5 * T, abs=plant.substep)
    plant.step(lambda _t: (0.0, 0.0), T)
    # the next one early (back on the master's schedule): the plant is ahead, a shorter step
    step = drive_set._follow_sync_time(t0 + 5.0 * T, T, 0.0)
    assert step == pytest.approx(0.5 * T, abs=plant.substep)
    plant.step(lambda _t: (0.0, 0.0), step)
    # where the next SYNC on schedule (t0 + 6 ms) finds it
    assert plant.t == pytest.approx((t0 + 6.0 * T) - drive_set._sync_time_base, abs=1e-6)


def test_a_stall_longer_than_a_hold_rebases_instead_of_running_the_plant_on(drive_set):
    plant = drive_set.plant
    t0 = 2_000_000.0
    drive_set._follow_sync_time(t0, T, 0.0)
    plant.step(lambda _t: (0.0, 0.0), T)
    before = plant.t
    assert drive_set._follow_sync_time(t0 + 1.0, T, 0.0) == T  # 1 s: the watchdog's business
    assert plant.t == before
    assert drive_set._follow_sync_time(t0 + 1.0 + T, T, 0.0) == pytest.approx(T)
