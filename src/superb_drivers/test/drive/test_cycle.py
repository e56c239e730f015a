"""The SYNC cycle (drive.cycle): late cycles, catch-up mode (simulation), pumped drives."""

from __future__ import annotations

import numpy as np


def test_catch_up_runs_late_cycles_on_the_nominal_schedule(rig_factory, wait):
    rig = rig_factory(pumped=True, sync_catch_up=0.1)
    m = rig.master
    assert "enabled" in m.command(1)  # setpoints are reported while an axis is enabled
    wait(lambda: len(rig.setpoints) > 20, 2.0, "setpoints")
    for _ in range(3):
        rig.stall(0.04)
        assert m.wait_cycles(20)
    assert m.lost_sync_cycles == 0
    assert m.sync_lateness().max() > 0.03  # the stalls did make cycles late
    # the cycles run back to back after a stall, before their feedback is read, are no feedback
    # loss (feedback_timeout 0.05 s is shorter than the stalls)
    assert m.snapshot().safety_message == "", m.snapshot().safety_message
    d = rig.stamp_intervals()
    # stamped with their due times (a unix time in a double resolves ~0.2 us)
    assert np.abs(d - m.config.sync_period).max() < 1e-6
    # the pumped drives handled every SYNC in the master's thread before its cycle ended (read
    # in this order: the loop goes on between the two reads)
    cycles = m.snapshot().cycles
    assert rig.sim.syncs_done >= cycles
    # feedback carries the stamp of the SYNC it answers (read first: a SYNC's setpoints are
    # reported before it is sent)
    fb_stamp = rig.axis("actuator_1").feedback_stamp
    stamps = np.array([s for s, _q in rig.setpoints])
    assert np.abs(stamps - fb_stamp).min() < 1e-9


def test_without_catch_up_late_cycles_are_skipped_and_counted(rig_factory, wait):
    rig = rig_factory(pumped=True)
    m = rig.master
    assert "enabled" in m.command(1)
    wait(lambda: len(rig.setpoints) > 20, 2.0, "setpoints")
    rig.stall(0.04)
    assert m.wait_cycles(20)
    assert m.lost_sync_cycles >= 30
    assert rig.stamp_intervals().max() > 0.03  # the gap is in the stamps


def test_catch_up_is_bounded_at_rest_and_longer_while_a_profile_runs(rig_factory, wait):
    rig = rig_factory(pumped=True, sync_catch_up=0.02, sync_catch_up_in_profile=0.2)
    m = rig.master
    assert "enabled" in m.command(1)
    wait(lambda: len(rig.setpoints) > 20, 2.0, "setpoints")
    rig.stall(0.06)  # at rest: beyond the bound, the schedule slips
    assert m.wait_cycles(20)
    lost_at_rest = m.lost_sync_cycles
    assert lost_at_rest >= 30
    q0 = rig.axis("actuator_2").position_setpoint
    run = m.start_profile(rig.cosine_move("actuator_2", q0, 0.2, 0.4))
    first = len(rig.setpoints)
    wait(lambda: run.index > 150, 3.0, "profile under way")
    rig.stall(0.06)  # mid-motion: within the profile's bound, every cycle is run
    assert run.done.wait(5.0)
    last, lost_after = len(rig.setpoints), m.lost_sync_cycles  # at rest again from here on
    assert run.success, run.message
    assert lost_after == lost_at_rest
    assert run.samples_sent == 401 and run.max_tracking_error < 5e-3
    during = np.diff(np.array([st for st, _q in rig.setpoints[first:last]]))
    assert during.size > 390
    assert np.abs(during - m.config.sync_period).max() < 1e-6
