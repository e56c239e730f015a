"""The drive master (production core of drive_node) against the simulated drives."""

from __future__ import annotations

import time

import numpy as np
import pytest
from superb_drivers.drive.cia402 import State
from superb_drivers.drive.limits import TrajectoryRejected, resample
from superb_drivers.drive.master import HIST, DriveError


def cosine_move(joint: str, q0: float, delta: float, duration: float, period: float = 1e-3):
    t = np.arange(0.0, duration + 1e-12, period)
    q = q0 + 0.5 * delta * (1 - np.cos(np.pi * t / duration))
    return resample([joint], t, q[:, None], None, period)


def axis(rig, name):
    return next(a for a in rig.master.snapshot().axes if a.joint_name == name)


def moving(rig, wait, delta, duration, progress):
    """Enable, start a cosine move of actuator_2 and return its run once ``progress`` is done."""
    m = rig.master
    m.command(1)
    q1 = axis(rig, "actuator_2").position_setpoint
    run = m.start_profile(cosine_move("actuator_2", q1, delta, duration))
    wait(lambda: run.progress > progress or run.done.is_set(), 3.0, "profile under way")
    assert not run.done.is_set(), run.message
    return run, q1


def set_tpdo1_valid(master, k, valid):
    """CiA 301: bit 31 of a TPDO's COB-ID marks it not valid; drive k + 1 stops or resumes."""
    with master.sdo.lock:
        master.nodes[k].sdo[0x1800][1].raw = (0 if valid else 0x80000000) | (0x180 + k + 1)


def test_start_up_configures_the_drives(rig):
    snap = rig.master.snapshot()
    assert [a.state for a in snap.axes] == [State.SWITCH_ON_DISABLED] * 2
    assert all(a.heartbeat_ok for a in snap.axes)
    assert not snap.armed
    # the master wrote its configuration over SDO into the drives' object dictionaries
    d = rig.sim.drives[0]
    assert d.get(0x1006) == 1000
    assert d.get(0x6060) == 8
    assert d.get(0x1016, 1) == (127 << 16) | 500
    assert d.get(0x1A00, 0) == 3 and d.get(0x1A00, 1) == 0x60410010
    assert abs(snap.axes[0].position - rig.plant.position(0)) < 1e-5


def test_enable_run_profile_follows(rig, wait):
    m = rig.master
    assert "enabled" in m.command(1)
    snap = m.snapshot()
    assert snap.armed and all(a.state == State.OPERATION_ENABLED for a in snap.axes)
    q0 = axis(rig, "actuator_2").position_setpoint
    run = m.start_profile(cosine_move("actuator_2", q0, 0.3, 0.4))
    assert run.done.wait(5.0)
    assert run.success, run.message
    assert run.samples_sent == 401
    assert 0 < run.max_tracking_error < 5e-3
    wait(lambda: abs(rig.plant.position(1) - (q0 + 0.3)) < 2e-4, 2.0, "goal reached")
    assert abs(rig.plant.position(0) - axis(rig, "actuator_1").position_setpoint) < 1e-3


def test_profiles_past_a_limit_are_refused_before_motion(rig):
    m = rig.master
    q1 = axis(rig, "actuator_2").position
    with pytest.raises(TrajectoryRejected, match="not armed"):
        m.start_profile(cosine_move("actuator_2", q1, 0.1, 0.5))
    m.command(1)
    sent_before = rig.sim.drives[1].stats.rpdos
    lim = rig.limits["actuator_2"]
    cases = {
        "outside the actuator range": cosine_move("actuator_2", q1, lim.position_max - q1 + 0.05,
                                                  2.0),
        "acceleration": cosine_move("actuator_2", q1, 0.3, 0.02),  # 24 rad/s, 3700 rad/s^2
        "starts at": cosine_move("actuator_2", q1 + 0.05, 0.1, 1.0),
        "unknown joint": cosine_move("psi_9", q1, 0.1, 1.0),
    }
    cases["velocity"] = resample(["actuator_2"], [0.0, 0.02], [[q1], [q1 + 0.7]], None, 1e-3)
    for reason, traj in cases.items():
        with pytest.raises(TrajectoryRejected, match=reason):
            m.start_profile(traj)
    ff = cosine_move("actuator_2", q1, 0.1, 1.0)
    ff.torques[:] = 500.0
    with pytest.raises(TrajectoryRejected, match="feedforward torque"):
        m.start_profile(ff)
    # nothing moved: the setpoints stayed at the hold position
    m.wait_cycles(20)
    assert rig.sim.drives[1].stats.rpdos > sent_before  # still streaming hold setpoints
    assert abs(rig.plant.position(1) - q1) < 1e-4
    assert not m.snapshot().running_profile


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
        m.start_profile(cosine_move("actuator_1", q_locked, 0.1, 1.0))
    q1 = axis(rig, "actuator_2").position_setpoint
    run = m.start_profile(cosine_move("actuator_2", q1, 0.3, 1.0))
    wait(lambda: run.progress > 0.3 or run.done.is_set(), 3.0, "profile under way")
    assert not run.done.is_set(), run.message
    assert rig.plant.position(0) == q_locked  # held by the lock
    rig.plant.force_motion(0, 0.01, 0.02)  # the lock slips
    assert run.done.wait(3.0)
    assert not run.success and "locked axis actuator_1 moved" in run.message
    assert rig.sim.drives[0].stats.rpdos == rpdos_locked  # never a setpoint
    wait(lambda: axis(rig, "actuator_2").state == State.SWITCH_ON_DISABLED, 3.0,
         "quick stop of the moving axis")
    assert not m.snapshot().armed


def test_following_error_limit_quick_stops(rig_factory, wait):
    rig = rig_factory(servo_gains=(50.0, 1.0, 0.0), following_error_limit=0.01)
    m = rig.master
    m.command(1, ["actuator_2"])
    q1 = axis(rig, "actuator_2").position_setpoint
    run = m.start_profile(cosine_move("actuator_2", q1, 0.4, 0.3))
    assert run.done.wait(3.0)
    assert not run.success and "following error" in run.message
    wait(lambda: axis(rig, "actuator_2").state == State.SWITCH_ON_DISABLED, 3.0,
         "quick stop ramp completed")
    wait(lambda: abs(rig.plant.velocity(1)) < 0.05, 2.0, "axis at rest")


def test_cancel_gives_a_controlled_stop(rig, wait):
    m = rig.master
    run, q1 = moving(rig, wait, 0.5, 1.0, progress=0.4)
    m.cancel_profile(run)
    assert run.done.wait(3.0)
    assert not run.success and "cancelled" in run.message
    snap = m.snapshot()
    assert snap.armed and snap.axes[1].state == State.OPERATION_ENABLED  # still enabled
    wait(lambda: abs(rig.plant.velocity(1)) < 0.01, 2.0, "at rest")
    assert q1 < rig.plant.position(1) < q1 + 0.5


def test_drive_heartbeat_loss_aborts_the_run(rig, wait):
    run, _q1 = moving(rig, wait, 0.3, 1.0, progress=0.2)
    rig.sim.drives[0].node.nmt.stop_heartbeat()  # drive 1 falls silent
    assert run.done.wait(3.0)
    assert not run.success and "heartbeat of actuator_1" in run.message
    assert not axis(rig, "actuator_1").heartbeat_ok


def test_feedback_loss_with_heartbeat_aborts_the_run(rig, wait):
    """A drive whose TPDOs stop while its heartbeat goes on: the master does not run blind."""
    run, _q1 = moving(rig, wait, 0.3, 1.0, progress=0.2)
    set_tpdo1_valid(rig.master, 1, False)  # drive 2 stops sending TPDO1
    assert run.done.wait(3.0)
    assert not run.success and "no feedback (TPDO) from actuator_2" in run.message, run.message
    assert axis(rig, "actuator_2").heartbeat_ok  # its heartbeat never stopped


def test_master_loss_stops_the_drives(rig, wait):
    """The drive side stops on its own when the master dies (heartbeat consumer 0x1016).

    In one process the master "dies" by stopping its setpoint loop and heartbeat without a word
    to the drives; the cross-process version (SIGKILL of drive_node) is in test_sim_rig.py.
    """
    m = rig.master
    m.command(1)
    q1 = axis(rig, "actuator_2").position_setpoint
    run = m.start_profile(cosine_move("actuator_2", q1, 0.5, 1.0))
    wait(lambda: run.progress > 0.4 or run.done.is_set(), 3.0, "mid-profile")
    assert not run.done.is_set(), run.message
    assert abs(rig.plant.velocity(1)) > 0.3
    m.loop.stop()
    m._hb_task.stop()
    d = rig.sim.drives[1]
    wait(lambda: d.state == State.FAULT, 3.0, "drive fault after master loss")
    assert d.stats.emcys and d.stats.emcys[0] in (0x8130, 0x8250)
    wait(lambda: abs(rig.plant.velocity(1)) < 0.05, 2.0, "axis at rest")


def test_malformed_frames_are_counted_not_fatal(rig, wait):
    import can

    m = rig.master
    bus = can.Bus(interface="virtual", channel=rig.channel)
    try:
        bus.send(can.Message(arbitration_id=0x181, data=b"\x01\x02", is_extended_id=False))
        bus.send(can.Message(arbitration_id=0x701, data=b"\x05\x05", is_extended_id=False))
        bus.send(can.Message(arbitration_id=0x081, data=b"\x00", is_extended_id=False))
        bus.send(can.Message(arbitration_id=0x456, data=b"x", is_extended_id=False))
        bus.send(can.Message(arbitration_id=0x1234567, data=b"", is_extended_id=True))
        wait(lambda: m.snapshot().malformed_frames >= 3, 2.0, "malformed frames counted")
        wait(lambda: m.snapshot().unexpected_frames >= 2, 2.0, "unexpected frames counted")
    finally:
        bus.shutdown()
    assert m.snapshot().malformed_frames == 3
    assert m.snapshot().unexpected_frames == 2
    assert "enabled" in m.command(1)  # still fully working
    assert m.wait_cycles(10)


# --- SYNC schedule: late cycles, catch-up mode (simulation), pumped drives ------------------------
def stall(rig, seconds):
    """Block the master's SYNC loop for ``seconds`` (its next cycle waits for the state lock), as a
    descheduled or GIL-starved host does. The sleep is the stall being simulated."""
    with rig.master.state.lock:
        time.sleep(seconds)


def stamp_intervals(rig):
    return np.diff(np.array([s for s, _q in rig.setpoints]))


def test_catch_up_runs_late_cycles_on_the_nominal_schedule(rig_factory, wait):
    rig = rig_factory(pumped=True, sync_catch_up=0.1)
    m = rig.master
    assert "enabled" in m.command(1)  # setpoints are reported while an axis is enabled
    wait(lambda: len(rig.setpoints) > 20, 2.0, "setpoints")
    for _ in range(3):
        stall(rig, 0.04)
        assert m.wait_cycles(20)
    assert m.lost_sync_cycles == 0
    assert m.sync_lateness().max() > 0.03  # the stalls did make cycles late
    # the cycles run back to back after a stall, before their feedback is read, are no feedback
    # loss (feedback_timeout 0.05 s is shorter than the stalls)
    assert m.snapshot().safety_message == "", m.snapshot().safety_message
    d = stamp_intervals(rig)
    # stamped with their due times (a unix time in a double resolves ~0.2 us)
    assert np.abs(d - m.config.sync_period).max() < 1e-6
    # the pumped drives handled every SYNC in the master's thread before its cycle ended (read
    # in this order: the loop goes on between the two reads)
    cycles = m.snapshot().cycles
    assert rig.sim.syncs_done >= cycles
    # feedback carries the stamp of the SYNC it answers (read first: a SYNC's setpoints are
    # reported before it is sent)
    fb_stamp = axis(rig, "actuator_1").feedback_stamp
    stamps = np.array([s for s, _q in rig.setpoints])
    assert np.abs(stamps - fb_stamp).min() < 1e-9


def test_without_catch_up_late_cycles_are_skipped_and_counted(rig_factory, wait):
    rig = rig_factory(pumped=True)
    m = rig.master
    assert "enabled" in m.command(1)
    wait(lambda: len(rig.setpoints) > 20, 2.0, "setpoints")
    stall(rig, 0.04)
    assert m.wait_cycles(20)
    assert m.lost_sync_cycles >= 30
    assert stamp_intervals(rig).max() > 0.03  # the gap is in the stamps


def test_catch_up_is_bounded_at_rest_and_longer_while_a_profile_runs(rig_factory, wait):
    rig = rig_factory(pumped=True, sync_catch_up=0.02, sync_catch_up_in_profile=0.2)
    m = rig.master
    assert "enabled" in m.command(1)
    wait(lambda: len(rig.setpoints) > 20, 2.0, "setpoints")
    stall(rig, 0.06)  # at rest: beyond the bound, the schedule slips
    assert m.wait_cycles(20)
    lost_at_rest = m.lost_sync_cycles
    assert lost_at_rest >= 30
    q0 = axis(rig, "actuator_2").position_setpoint
    run = m.start_profile(cosine_move("actuator_2", q0, 0.2, 0.4))
    first = len(rig.setpoints)
    wait(lambda: run.index > 150, 3.0, "profile under way")
    stall(rig, 0.06)  # mid-motion: within the profile's bound, every cycle is run
    assert run.done.wait(5.0)
    last, lost_after = len(rig.setpoints), m.lost_sync_cycles  # at rest again from here on
    assert run.success, run.message
    assert lost_after == lost_at_rest
    assert run.samples_sent == 401 and run.max_tracking_error < 5e-3
    during = np.diff(np.array([st for st, _q in rig.setpoints[first:last]]))
    assert during.size > 390
    assert np.abs(during - m.config.sync_period).max() < 1e-6


def test_feedback_samples_are_one_sync_each(rig_factory, wait):
    """Position and velocity of a feedback sample come from the same SYNC, whose stamp it
    carries: the motion between two samples agrees with their stamps."""
    rig = rig_factory(pumped=True, sync_catch_up=0.1, sync_catch_up_in_profile=0.5)
    m = rig.master
    assert "enabled" in m.command(1)
    q0 = axis(rig, "actuator_2").position_setpoint
    run = m.start_profile(cosine_move("actuator_2", q0, 0.3, 0.4))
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
    set_tpdo1_valid(m, 1, False)  # drive 2 stops sending TPDO1
    time.sleep(0.8)  # the silence being simulated: longer than the 0.5 s after which it is stale
    during = m.feedback_sample()
    assert during is not None and during.sync >= m.snapshot().cycles - 10  # axis 1 goes on
    set_tpdo1_valid(m, 1, True)
    wait(lambda: axis(rig, "actuator_2").feedback_sync > during.sync, 2.0, "drive 2 answering")
    wait(lambda: m.feedback_sample().sync >= axis(rig, "actuator_2").feedback_sync - 2, 2.0,
         "samples with both axes again")
    # a TPDO is attributed to the newest SYNC sent before it, whatever came before
    n = m.snapshot().cycles - 5
    assert m.history.sync_of(float(m.history.sent[n % HIST]) + 1e-7) == n
    assert m.history.sync_of(123.4) == 0  # stamped on an interface's own clock: counted instead
    assert m.history.sync_of(None) == 0
