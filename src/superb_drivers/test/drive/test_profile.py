"""Profile runs (drive.profile): ENABLE, a run that follows, runs refused before any motion, a
cancel with a controlled stop."""

from __future__ import annotations

import pytest
from superb_drivers.drive.cia402 import State
from superb_drivers.drive.limits import TrajectoryRejected, resample


def test_enable_run_profile_follows(rig, wait):
    m = rig.master
    assert "enabled" in m.command(1)
    snap = m.snapshot()
    assert snap.armed and all(a.state == State.OPERATION_ENABLED for a in snap.axes)
    q0 = rig.axis("actuator_2").position_setpoint
    run = m.start_profile(rig.cosine_move("actuator_2", q0, 0.3, 0.4))
    assert run.done.wait(5.0)
    assert run.success, run.message
    assert run.samples_sent == 401
    assert 0 < run.max_tracking_error < 5e-3
    wait(lambda: abs(rig.plant.position(1) - (q0 + 0.3)) < 2e-4, 2.0, "goal reached")
    assert abs(rig.plant.position(0) - rig.axis("actuator_1").position_setpoint) < 1e-3


def test_profiles_past_a_limit_are_refused_before_motion(rig):
    m = rig.master
    q1 = rig.axis("actuator_2").position
    with pytest.raises(TrajectoryRejected, match="not armed"):
        m.start_profile(rig.cosine_move("actuator_2", q1, 0.1, 0.5))
    m.command(1)
    sent_before = rig.sim.drives[1].stats.rpdos
    lim = rig.limits["actuator_2"]
    cases = {
        "outside the actuator range": rig.cosine_move("actuator_2", q1,
                                                      lim.position_max - q1 + 0.05, 2.0),
        "acceleration": rig.cosine_move("actuator_2", q1, 0.3, 0.02),  # 24 rad/s, 3700 rad/s^2
        "starts at": rig.cosine_move("actuator_2", q1 + 0.05, 0.1, 1.0),
        "unknown joint": rig.cosine_move("psi_9", q1, 0.1, 1.0),
    }
    cases["velocity"] = resample(["actuator_2"], [0.0, 0.02], [[q1], [q1 + 0.7]], None, 1e-3)
    for reason, traj in cases.items():
        with pytest.raises(TrajectoryRejected, match=reason):
            m.start_profile(traj)
    ff = rig.cosine_move("actuator_2", q1, 0.1, 1.0)
    ff.torques[:] = 500.0
    with pytest.raises(TrajectoryRejected, match="feedforward torque"):
        m.start_profile(ff)
    # nothing moved: the setpoints stayed at the hold position
    m.wait_cycles(20)
    assert rig.sim.drives[1].stats.rpdos > sent_before  # still streaming hold setpoints
    assert abs(rig.plant.position(1) - q1) < 1e-4
    assert not m.snapshot().running_profile


def test_cancel_gives_a_controlled_stop(rig, wait):
    m = rig.master
    run, q1 = rig.moving(wait, 0.5, 1.0, progress=0.4)
    m.cancel_profile(run)
    assert run.done.wait(3.0)
    assert not run.success and "cancelled" in run.message
    snap = m.snapshot()
    assert snap.armed and snap.axes[1].state == State.OPERATION_ENABLED  # still enabled
    wait(lambda: abs(rig.plant.velocity(1)) < 0.01, 2.0, "at rest")
    assert q1 < rig.plant.position(1) < q1 + 0.5
