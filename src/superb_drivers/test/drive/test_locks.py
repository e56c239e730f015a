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


def test_operator_workflow_lock_and_unlock_wait_for_the_confirmation(rig, wait):
    """Unconfirmed requests ask the operator; the axis stays held (disabled, no setpoints) and
    the plant's lock follows the confirmations, not the requests."""
    m = rig.master
    m.command(1)
    msg = m.set_lock("actuator_1", True, confirmed=False)
    assert "waiting for the operator to fit the lock" in msg
    a = rig.axis("actuator_1")
    assert a.state == State.SWITCH_ON_DISABLED and a.lock_pending and not a.locked
    assert not rig.plant.locked(0)  # not fitted yet
    with pytest.raises(DriveError, match="locked"):
        m.command(1, ["actuator_1"])
    assert m.wait_cycles(3)  # a setpoint sent before the request may still be in flight
    rpdos = rig.sim.drives[0].stats.rpdos
    assert m.wait_cycles(10)
    assert rig.sim.drives[0].stats.rpdos == rpdos  # held: no setpoints
    assert "locked at" in m.set_lock("actuator_1", True, confirmed=True)
    a = rig.axis("actuator_1")
    assert a.locked and not a.lock_pending and rig.plant.locked(0)
    # unlock: asked, still locked and disabled until the operator confirms the removal
    msg = m.set_lock("actuator_1", False, confirmed=False)
    assert "waiting for the operator to remove the lock" in msg
    a = rig.axis("actuator_1")
    assert a.locked and a.lock_pending and rig.plant.locked(0)
    with pytest.raises(DriveError, match="locked"):
        m.command(1, ["actuator_1"])
    assert "unlocked" in m.set_lock("actuator_1", False, confirmed=True)
    a = rig.axis("actuator_1")
    assert not a.locked and not a.lock_pending and not rig.plant.locked(0)
    assert "enabled" in m.command(1, ["actuator_1"])
    assert "already unlocked" in m.set_lock("actuator_1", False, confirmed=False)


def test_lock_rules_without_a_bus():
    from superb_drivers.drive.locks import AxisLock

    lk = AxisLock("actuator_1")
    assert lk.request(False, confirmed=False).message.endswith("already unlocked")
    change = lk.request(True, confirmed=False)
    assert change.disable and change.actuate is None and lk.held and not lk.locked
    # the operator was asked to fit it, then the request is withdrawn: it may be in already
    lk.request(False, confirmed=False)
    assert lk.held and lk.pending == "remove"
    assert lk.request(False, confirmed=True).actuate is False and not lk.held
    assert lk.request(True, confirmed=True).actuate is True and lk.locked and not lk.pending
