"""Profile runs (drive.profile): ENABLE, a run that follows, runs refused before any motion, a
cancel with a controlled stop."""

from __future__ import annotations

import numpy as np
import pytest
from superb_drivers.drive.cia402 import State
from superb_drivers.drive.limits import TrajectoryRejected, resample


def test_enable_run_profile_follows(rig_factory, wait):
    """The tracking of master and servo on the nominal schedule: sim_rig's lock-step (the drives
    pumped in the SYNC thread, late cycles caught up and stamped when due). On the free-running
    rig the simulated drives follow the SYNCs' real time, so a SYNC made late by a loaded test
    machine is a hold of the drives and shows in the tracking error (docs/testing.md, "Rates
    and tolerances of the tests")."""
    rig = rig_factory(pumped=True, sync_catch_up=0.1)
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


def test_a_first_point_a_step_too_far_is_refused(rig_factory):
    """The step from the held setpoint into the first sample is checked like the others: within
    a wide ``start_tolerance`` it is still refused when it breaks the velocity limit."""
    rig = rig_factory(start_tolerance=0.1)
    m = rig.master
    m.command(1)
    q1 = rig.axis("actuator_2").position_setpoint
    sent = rig.sim.drives[1].stats.rpdos
    with pytest.raises(TrajectoryRejected, match=r"velocity 50\.000 rad/s at t=0\.000 s"):
        m.start_profile(rig.cosine_move("actuator_2", q1 + 0.05, 0.1, 1.0))
    assert not m.snapshot().running_profile
    assert m.wait_cycles(10) and rig.sim.drives[1].stats.rpdos > sent
    assert abs(rig.plant.position(1) - q1) < 1e-3  # nothing moved


def _cruise_to_the_limit(rig, q0: float, goal: float, speed: float = 5.0,
                         accel: float = 1000.0):
    """actuator_2 from rest at q0 to rest at ``goal`` (trapezoid: ramp, cruise at ``speed``)."""
    T = 1e-3
    ramp = speed / accel
    cruise = (goal - q0) / speed - ramp
    assert cruise > 0
    t = np.arange(0.0, 2 * ramp + cruise + 1e-12, T)
    v = np.minimum.reduce([accel * t, np.full_like(t, speed), accel * (t[-1] - t)])
    q = q0 + np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1])) * T))
    q[-1] = min(q[-1], goal)
    return resample(["actuator_2"], t, q[:, None], None, T)


def _cancel_near_the_limit(rig, wait, remaining: float):
    """Cruise actuator_2 at 5 rad/s towards its range's end; cancel (from the SYNC thread, at a
    set point of the run) ``remaining`` rad before the end of the range. Returns the run and the
    actuator_2 setpoints sent while it ran."""
    m = rig.master
    lim = rig.limits["actuator_2"]
    m.command(1)
    q0 = rig.axis("actuator_2").position_setpoint
    traj = _cruise_to_the_limit(rig, q0, lim.position_max - 0.005)
    sent: list[float] = []
    box: dict[str, object] = {}

    def on_setpoints(_stamp, q, _tau):
        run = box.get("run")
        if run is None or run.done.is_set():
            return
        sent.append(q[1])
        if q[1] > lim.position_max - remaining:
            m.cancel_profile(run)

    m.on_setpoints = on_setpoints
    box["run"] = run = m.start_profile(traj)
    assert run.done.wait(5.0)
    return run, sent, lim


def test_cancel_at_speed_near_the_limit_stops_inside_the_range(rig_factory, wait):
    """At 5 rad/s, 0.05 rad before the end of the range, ``cancel_deceleration`` (200 rad/s^2,
    0.0625 rad) would run past it: a harder ramp (up to the quick-stop one) stops inside."""
    # lock-stepped (drive/lock_step.py): on the wall clock a late SYNC of the loaded machine at
    # 5 rad/s was a following error beyond 0.05 rad, a safety stop instead of the cancel
    rig = rig_factory(pumped=True, lock_step=True, quick_stop_deceleration=1000.0)
    run, sent, lim = _cancel_near_the_limit(rig, wait, remaining=0.05)
    assert not run.success, run.message
    assert run.message.startswith("cancelled: controlled stop done ("), run.message
    assert max(sent) <= lim.position_max
    assert max(sent) > lim.position_max - 0.05  # it did brake from the cancel point
    assert rig.master.snapshot().armed  # a controlled stop: still enabled
    wait(lambda: abs(rig.plant.velocity(1)) < 0.01, 2.0, "at rest")
    assert rig.plant.position(1) <= lim.position_max


def test_cancel_that_no_ramp_can_stop_in_range_quick_stops_and_says_so(rig_factory, wait):
    """At 5 rad/s even the quick-stop ramp (500 rad/s^2: 0.025 rad) does not stop within 0.02
    rad: the drive's own quick stop goes out with the next SYNC, and the run says why."""
    rig = rig_factory(pumped=True, lock_step=True, quick_stop_deceleration=500.0)
    run, sent, lim = _cancel_near_the_limit(rig, wait, remaining=0.02)
    assert not run.success
    assert "no controlled stop of actuator_2" in run.message and "quick stop" in run.message
    assert max(sent) <= lim.position_max
    snap = rig.master.snapshot()
    assert not snap.armed and "no controlled stop" in snap.safety_message
    assert any("no controlled stop" in e for e in rig.events)
