"""The SYNC cycle (drive.cycle): late cycles, catch-up mode (simulation), pumped drives."""

from __future__ import annotations

import numpy as np

# The catch-up tests run at a 4 ms SYNC period. After a stall the late cycles run back to back
# and the schedule gains (period - cost of a cycle) per cycle: a simulated cycle (drives and
# plant, pumped in the SYNC thread) costs ~0.45 ms at 1 ms here, ~0.9 ms at 4 ms. At 1 ms a
# 2-core CI machine, or this one with a core shared, never caught up (cycles lost, the test
# failed); at 4 ms a machine 3x slower still does. The bounds are far above the stalls too.
CATCH_UP_PERIOD = 0.004


def test_catch_up_runs_late_cycles_on_the_nominal_schedule(rig_factory, wait):
    rig = rig_factory(pumped=True, sync_catch_up=1.0, sync_period=CATCH_UP_PERIOD,
                      feedback_timeout=0.05)
    m = rig.master
    assert "enabled" in m.command(1)  # setpoints are reported while an axis is enabled
    wait(lambda: len(rig.setpoints) > 20, 2.0, "setpoints")
    for _ in range(3):
        rig.stall(0.04)
        assert m.wait_cycles(20)
    assert m.lost_sync_cycles == 0
    assert m.sync_lateness().max() > 0.03  # the stalls did make cycles late
    # the cycles run back to back after a stall, before their feedback is read, are no feedback
    # loss (feedback_timeout 0.05 s is close to the 0.04 s stalls plus the catch-up)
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
    rig = rig_factory(pumped=True, sync_catch_up=0.02, sync_catch_up_in_profile=1.0,
                      sync_period=CATCH_UP_PERIOD)
    m = rig.master
    assert "enabled" in m.command(1)
    wait(lambda: len(rig.setpoints) > 20, 2.0, "setpoints")
    lost_before = m.lost_sync_cycles
    rig.stall(0.06)  # at rest: beyond the bound, the schedule slips
    assert m.wait_cycles(20)
    assert m.lost_sync_cycles - lost_before >= 10  # 0.06 s is 15 cycles
    q0 = rig.axis("actuator_2").position_setpoint
    # a long profile with the stall early in it: the loop must have caught up before the
    # profile ends, or the cycles still late at rest are skipped (the at-rest bound)
    cycles_before = m.snapshot().cycles
    run = m.start_profile(rig.cosine_move("actuator_2", q0, 0.2, 1.5, CATCH_UP_PERIOD))
    first = len(rig.setpoints)
    wait(lambda: run.index > 25, 3.0, "profile under way")
    rig.stall(0.06)  # mid-motion: within the profile's bound, every cycle is run
    assert run.done.wait(5.0)
    last = len(rig.setpoints)
    cycles = m.snapshot().cycles - cycles_before
    assert run.success, run.message
    assert run.samples_sent == 376 and run.max_tracking_error < 5e-3
    # every cycle of the run on the nominal schedule: no stamp gap, so no cycle skipped. (Not
    # read from lost_sync_cycles: that also counts any pause of this process longer than the
    # 20 ms at-rest bound before or after the run, e.g. a garbage collection on CI.)
    during = np.diff(np.array([st for st, _q in rig.setpoints[first:last]]))
    assert during.size > 370
    assert np.abs(during - m.config.sync_period).max() < 1e-6
    # and the mid-motion stall did make cycles late: they were caught up, not absent
    assert m.sync_lateness(cycles).max() > 0.05
