"""Mechanical locks (drive.locks): a locked axis gets no setpoints, a slip of the lock stops the
run."""

from __future__ import annotations

import pytest
from superb_drivers.drive.cia402 import State
from superb_drivers.drive.limits import TrajectoryRejected
from superb_drivers.drive.master import DriveError


def test_locked_axis_gets_no_setpoints_and_a_slip_faults_the_run(rig, wait):
    m = rig.master
    msg = m.set_lock("actuator_1", True, confirmed=True)
    assert "locked" in msg and rig.plant.locked(0)
    with pytest.raises(DriveError, match="locked"):
        m.command(1, ["actuator_1"])
    m.command(1)  # enables the unlocked axis only
    snap = m.snapshot()
    assert snap.axes[0].state == State.SWITCH_ON_DISABLED and snap.axes[0].locked
    assert snap.axes[1].state == State.OPERATION_ENABLED
    rpdos_locked = rig.sim.drives[0].stats.rpdos
    q_locked = rig.plant.position(0)
    with pytest.raises(TrajectoryRejected, match="locked"):
        m.start_profile(rig.cosine_move("actuator_1", q_locked, 0.1, 1.0))
    q1 = rig.axis("actuator_2").position_setpoint
    run = m.start_profile(rig.cosine_move("actuator_2", q1, 0.3, 1.0))
    wait(lambda: run.progress > 0.3 or run.done.is_set(), 3.0, "profile under way")
    assert not run.done.is_set(), run.message
    assert rig.plant.position(0) == q_locked  # held by the lock
    rig.plant.force_motion(0, 0.01, 0.02)  # the lock slips
    assert run.done.wait(3.0)
    assert not run.success and "locked axis actuator_1 moved" in run.message
    assert rig.sim.drives[0].stats.rpdos == rpdos_locked  # never a setpoint
    wait(lambda: rig.axis("actuator_2").state == State.SWITCH_ON_DISABLED, 3.0,
         "quick stop of the moving axis")
    assert not m.snapshot().armed
