"""Supervision (drive.supervision, drive.frames): following error, heartbeat and feedback loss,
the drives' own reaction to a lost master, malformed frames counted."""

from __future__ import annotations

from superb_drivers.drive.cia402 import State


def test_following_error_limit_quick_stops(rig_factory, wait):
    rig = rig_factory(servo_gains=(50.0, 1.0, 0.0), following_error_limit=0.01)
    m = rig.master
    m.command(1, ["actuator_2"])
    q1 = rig.axis("actuator_2").position_setpoint
    run = m.start_profile(rig.cosine_move("actuator_2", q1, 0.4, 0.3))
    assert run.done.wait(3.0)
    assert not run.success and "following error" in run.message
    wait(lambda: rig.axis("actuator_2").state == State.SWITCH_ON_DISABLED, 3.0,
         "quick stop ramp completed")
    wait(lambda: abs(rig.plant.velocity(1)) < 0.05, 2.0, "axis at rest")


def test_drive_heartbeat_loss_aborts_the_run(rig, wait):
    run, _q1 = rig.moving(wait, 0.3, 1.0, progress=0.2)
    rig.sim.drives[0].node.nmt.stop_heartbeat()  # drive 1 falls silent
    assert run.done.wait(3.0)
    assert not run.success and "heartbeat of actuator_1" in run.message
    assert not rig.axis("actuator_1").heartbeat_ok


def test_feedback_loss_with_heartbeat_aborts_the_run(rig, wait):
    """A drive whose TPDOs stop while its heartbeat goes on: the master does not run blind."""
    run, _q1 = rig.moving(wait, 0.3, 1.0, progress=0.2)
    rig.set_tpdo1_valid(1, False)  # drive 2 stops sending TPDO1
    assert run.done.wait(3.0)
    assert not run.success and "no feedback (TPDO) from actuator_2" in run.message, run.message
    assert rig.axis("actuator_2").heartbeat_ok  # its heartbeat never stopped


def test_master_loss_stops_the_drives(rig, wait):
    """The drive side stops on its own when the master dies (heartbeat consumer 0x1016).

    In one process the master "dies" by stopping its setpoint loop and heartbeat without a word
    to the drives; the cross-process version (SIGKILL of drive_node) is in
    test/sim_rig/test_node.py.
    """
    m = rig.master
    m.command(1)
    q1 = rig.axis("actuator_2").position_setpoint
    run = m.start_profile(rig.cosine_move("actuator_2", q1, 0.5, 1.0))
    wait(lambda: run.progress > 0.4 or run.done.is_set(), 3.0, "mid-profile")
    assert not run.done.is_set(), run.message
    assert abs(rig.plant.velocity(1)) > 0.3
    m.loop.stop()
    m.heartbeat.close()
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


def test_an_axis_whose_tpdos_never_start_cannot_be_enabled_or_moved(rig_factory):
    """Silence from the start is no better than silence after feedback: ENABLE waits for fresh
    TPDOs from every axis and refuses, so no profile can start."""
    import pytest
    from superb_drivers.drive.limits import TrajectoryRejected
    from superb_drivers.drive.master import DriveError

    rig = rig_factory(mute_tpdos=(1,), state_timeout=0.5)
    m = rig.master
    assert m.wait_cycles(20)
    assert rig.axis("actuator_2").heartbeat_ok  # alive on NMT, mute on PDO
    for names in ([], ["actuator_2"], ["actuator_1"]):
        with pytest.raises(DriveError, match=r"no feedback \(TPDO\) from actuator_2"):
            m.command(1, names)
    snap = m.snapshot()
    assert not snap.armed and all(a.state == State.SWITCH_ON_DISABLED for a in snap.axes)
    with pytest.raises(TrajectoryRejected, match="not armed"):
        m.start_profile(rig.cosine_move("actuator_2", snap.axes[1].position, 0.1, 0.5))


def test_feedback_loss_of_a_locked_axis_aborts_the_run(rig, wait):
    """The lock-slip check reads TPDO1: a locked axis whose TPDO1 stops is not watched blind."""
    m = rig.master
    m.set_lock("actuator_1", True, confirmed=True)
    m.command(1)
    q1 = rig.axis("actuator_2").position_setpoint
    run = m.start_profile(rig.cosine_move("actuator_2", q1, 0.3, 1.0))
    wait(lambda: run.progress > 0.2 or run.done.is_set(), 3.0, "profile under way")
    assert not run.done.is_set(), run.message
    rig.set_tpdo1_valid(0, False)  # the locked drive 1 stops sending TPDO1 (TPDO2 goes on)
    assert run.done.wait(3.0)
    assert not run.success and "no feedback (TPDO) from actuator_1" in run.message, run.message


def test_a_drive_rebooting_mid_profile_stops_the_run(rig, wait):
    """A boot-up in the heartbeat channel: the drive lost its configuration (PDO mapping,
    limits, heartbeats); the axis faults until the master restarts, the run stops."""
    import pytest
    from superb_drivers.drive.master import DriveError

    run, _q1 = rig.moving(wait, 0.3, 1.0, progress=0.2)
    rig.sim.drives[1].reboot()  # the drive's own reset: boot-up sent
    assert run.done.wait(3.0)
    assert not run.success and "drive rebooted" in run.message, run.message
    snap = rig.master.snapshot()
    assert not snap.armed and "drive rebooted" in snap.safety_message
    assert snap.axes[1].fault and "drive rebooted" in snap.axes[1].nmt_fault
    wait(lambda: rig.axis("actuator_1").state == State.SWITCH_ON_DISABLED, 3.0,
         "quick stop of the other axis")
    rig.master.command(4)  # FAULT_RESET does not restore a lost configuration
    with pytest.raises(DriveError, match="drive rebooted"):
        rig.master.command(1)


def test_a_drive_leaving_operational_stops_the_run(rig, wait):
    """NMT STOPPED in the heartbeat (its PDOs stopped): a fault like a lost heartbeat."""
    run, _q1 = rig.moving(wait, 0.3, 1.0, progress=0.2)
    rig.sim.drives[0].node.nmt.state = "STOPPED"
    assert run.done.wait(3.0)
    assert not run.success and "left OPERATIONAL" in run.message, run.message
    assert "STOPPED" in run.message


def test_tpdo2_every_tenth_sync_is_fresh_feedback_and_its_loss_aborts_the_run(rig_factory,
                                                                             wait):
    """TPDO2 (velocity, torque) comes every 10th SYNC: at the real rig's feedback_timeout
    (0.05 s) that is fresh feedback, a profile runs; a drive whose TPDO2 alone stops (TPDO1 goes
    on) is still caught."""
    from superb_drivers.drive.configure import TPDO2_EVERY

    rig = rig_factory(feedback_timeout=0.05)
    m = rig.master
    a0, c0 = rig.axis("actuator_2"), m.snapshot().cycles
    assert m.wait_cycles(200)
    a1, c1 = rig.axis("actuator_2"), m.snapshot().cycles
    syncs = c1 - c0
    assert a1.feedback_count - a0.feedback_count >= syncs - 5
    tpdo2 = a1.velocity_count - a0.velocity_count
    assert abs(tpdo2 - syncs / TPDO2_EVERY) <= 2, (tpdo2, syncs)
    assert m.supervisor.stale(1) is None
    run, _q1 = rig.moving(wait, 0.3, 1.0, progress=0.2)
    with m.sdo.lock:  # drive 2's TPDO2 invalid (bit 31 of its COB-ID)
        m.nodes[1].sdo[0x1801][1].raw = 0x80000000 | 0x282
    assert run.done.wait(3.0)
    assert not run.success and "no feedback (TPDO) from actuator_2" in run.message, run.message
    assert rig.axis("actuator_2").feedback_count > a1.feedback_count  # TPDO1 went on


def test_a_burst_of_late_cycles_is_not_a_lost_tpdo2():
    """After a stall the late cycles run back to back: their TPDO1s come at once, the TPDO2
    only with the 10th of them. Its silence counts only once more than 11 TPDO1s came without
    it; a silent TPDO1 always counts."""
    from superb_drivers.drive.state import AxisStatus
    from superb_drivers.drive.supervision import last_feedback

    axis = AxisStatus("actuator_1", 1, feedback_count=103, feedback_time=10.6,
                      velocity_count=10, velocity_time=10.0, velocity_after=100)
    assert last_feedback(axis) == 10.6  # 3 TPDO1s of the burst since the last TPDO2
    axis.feedback_count = 111
    assert last_feedback(axis) == 10.6  # the 11th: its TPDO2 may follow it
    axis.feedback_count = 112
    assert last_feedback(axis) == 10.0  # overdue: the TPDO2's silence counts
    axis.velocity_time, axis.feedback_time = 10.7, 10.2
    assert last_feedback(axis) == 10.2  # the older of the two
