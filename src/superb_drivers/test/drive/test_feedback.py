"""Feedback samples (drive.feedback, drive.history): one SYNC each, resumed after a silent axis,
TPDOs attributed to their SYNC."""

from __future__ import annotations

import time

import numpy as np
from superb_drivers.drive.master import HIST


def test_feedback_samples_are_one_sync_each(rig_factory, wait):
    """Every SYNC has a sample with the position of that SYNC and its stamp; velocity and torque
    come from TPDO2, sent every 10th SYNC, and are held in between: at those SYNCs position and
    velocity are sampled together (the motion between two of them agrees with their stamps)."""
    from superb_drivers.drive.configure import TPDO2_EVERY

    rig = rig_factory(pumped=True, sync_catch_up=0.1, sync_catch_up_in_profile=0.5)
    m = rig.master
    assert "enabled" in m.command(1)
    q0 = rig.axis("actuator_2").position_setpoint
    run = m.start_profile(rig.cosine_move("actuator_2", q0, 0.3, 0.4))
    assert run.done.wait(5.0) and run.success, run.message
    newest = m.feedback_sample()
    assert newest is not None
    samples = [m.feedback_sample(at=n) for n in range(max(1, newest.sync - 450), newest.sync + 1)]
    assert all(s is not None for s in samples)  # complete at every SYNC, TPDO2 or not
    t = np.array([s.stamp for s in samples])
    q = np.array([s.positions[1] for s in samples])
    qd = np.array([s.velocities[1] for s in samples])
    tau = np.array([s.efforts[1] for s in samples])
    syncs = np.array([s.sync for s in samples])
    T = m.config.sync_period
    # stamped on the nominal schedule: consecutive SYNCs one period apart, except where the
    # schedule slipped (a stall longer than the catch-up bound: whole periods, each counted)
    slips = np.diff(t) - np.diff(syncs) * T
    slipped = np.abs(slips) > 1e-6
    periods = slips[slipped] / T
    assert np.all(np.abs(periods - np.round(periods)) < 1e-3) and np.all(periods > 0), periods
    assert np.round(periods).sum() <= m.lost_sync_cycles
    assert slipped.sum() <= 2, slips[slipped]  # (a machine that stalls more fails the rest too)
    moving = np.abs(qd) > 0.2
    assert moving.sum() > 100
    # the position is new at every SYNC of the motion; the velocity and torque only at the
    # SYNCs of a TPDO2, all of them TPDO2_EVERY apart
    assert np.all(np.diff(q)[moving[1:]] != 0)
    fresh = np.flatnonzero((np.diff(qd) != 0) | (np.diff(tau) != 0)) + 1
    assert len(fresh) > 20
    assert set(np.diff(fresh)) == {TPDO2_EVERY}, np.diff(fresh)
    # at those SYNCs position and velocity are one sample: dq / mean velocity = the stamps'
    # interval (a velocity held from another SYNC would be periods off)
    a, b = fresh[:-1], fresh[1:]
    both = moving[a] & moving[b]
    dt_motion = (q[b] - q[a])[both] / (0.5 * (qd[a] + qd[b]))[both]
    err = np.abs(dt_motion - (t[b] - t[a])[both])
    assert both.sum() > 15
    assert np.median(err) < 0.05 * TPDO2_EVERY * T and err.max() < 0.3 * TPDO2_EVERY * T, (
        np.median(err), err.max())


def test_feedback_samples_resume_after_an_axis_was_silent(rig_factory, wait):
    """An axis that stops answering and comes back does not stop the samples (joint_states)."""
    rig = rig_factory(pumped=True)
    m = rig.master
    wait(lambda: m.feedback_sample() is not None, 2.0, "a first feedback sample")
    rig.set_tpdo1_valid(1, False)  # drive 2 stops sending TPDO1
    time.sleep(0.8)  # the silence being simulated: longer than the 0.5 s after which it is stale
    during = m.feedback_sample()
    assert during is not None and during.sync >= m.snapshot().cycles - 10  # axis 1 goes on
    rig.set_tpdo1_valid(1, True)
    wait(lambda: rig.axis("actuator_2").feedback_sync > during.sync, 2.0, "drive 2 answering")
    wait(lambda: m.feedback_sample().sync >= rig.axis("actuator_2").feedback_sync - 2, 2.0,
         "samples with both axes again")
    # a TPDO is attributed to the newest SYNC sent before it, whatever came before
    n = m.snapshot().cycles - 5
    assert m.history.sync_of(float(m.history.sent[n % HIST]) + 1e-7) == n
    assert m.history.sync_of(123.4) == 0  # stamped on an interface's own clock: counted instead
    assert m.history.sync_of(None) == 0
