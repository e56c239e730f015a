"""Feedback samples (drive.feedback, drive.history): one SYNC each, resumed after a silent axis,
TPDOs attributed to their SYNC."""

from __future__ import annotations

import time

import numpy as np
from superb_drivers.drive.master import HIST


def test_feedback_samples_are_one_sync_each(rig_factory, wait):
    """Position and velocity of a feedback sample come from the same SYNC, whose stamp it
    carries: the motion between two samples agrees with their stamps."""
    rig = rig_factory(pumped=True, sync_catch_up=0.1, sync_catch_up_in_profile=0.5)
    m = rig.master
    assert "enabled" in m.command(1)
    q0 = rig.axis("actuator_2").position_setpoint
    run = m.start_profile(rig.cosine_move("actuator_2", q0, 0.3, 0.4))
    samples = []
    deadline = time.monotonic() + 5.0
    while not run.done.is_set() and time.monotonic() < deadline:
        s = m.feedback_sample()
        if s is not None and (not samples or s.sync != samples[-1].sync):
            samples.append(s)
        time.sleep(0.0015)  # a 670 Hz poll of a 1 kHz loop: samples 1-3 cycles apart
    assert run.success, run.message
    t = np.array([s.stamp for s in samples])
    q = np.array([s.positions[1] for s in samples])
    qd = np.array([s.velocities[1] for s in samples])
    syncs = np.array([s.sync for s in samples])
    assert np.all(np.diff(syncs) > 0)
    T = m.config.sync_period
    assert np.abs(np.diff(t) - np.diff(syncs) * T).max() < 1e-6
    moving = (np.abs(qd[:-1]) > 0.2) & (np.abs(qd[1:]) > 0.2)
    assert moving.sum() > 50
    dt_motion = np.diff(q)[moving] / (0.5 * (qd[:-1] + qd[1:])[moving])
    err = np.abs(dt_motion - np.diff(t)[moving])
    # (positions and velocities taken from different SYNCs where the two happen to differ would
    # be whole periods off)
    assert np.median(err) < 0.05 * T and err.max() < 0.6 * T, (np.median(err), err.max())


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
