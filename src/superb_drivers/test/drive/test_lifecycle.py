"""The master's life cycle (configure, activate, deactivate, close) and recovery after a drive
power cycle, against the simulated drives (drive_node's transitions call these)."""

from __future__ import annotations

import can
import pytest
from superb_drivers.drive import cia402 as c
from superb_drivers.drive.master import DriveError, DriveMaster, MasterConfig
from superb_drivers.drive.state import State

from .conftest import JOINTS, Rig, wait_for


def new_master(rig: Rig, **config: object) -> DriveMaster:
    """A second master on the rig's bus (the first one closed), as a recovery makes one."""
    cfg = MasterConfig(joint_names=JOINTS, node_ids=(1, 2), limits=rig.limits,
                       drive_heartbeat_timeout=0.5, drive_consumer_timeout=0.5,
                       rpdo_deadline=0.2, **config)  # type: ignore[arg-type]
    return DriveMaster(cfg, can.Bus(interface="virtual", channel=rig.channel),
                       lock_actuator=rig.plant.set_locked, on_event=rig.events.append)


def test_deactivate_stops_sync_and_disables_then_activate_resumes(rig_factory) -> None:
    rig = rig_factory()
    m = rig.master
    m.command(1)
    assert all(a.enabled for a in m.snapshot().axes)
    m.deactivate()
    assert not m.active and m.configured
    snap = m.snapshot()
    assert not snap.armed and not any(a.enabled for a in snap.axes)
    assert all(d.state == State.SWITCH_ON_DISABLED for d in rig.sim.drives)
    assert not m.wait_cycles(1, timeout=0.3)  # no SYNC sent while inactive
    syncs = rig.sim.syncs_done  # (the last one sent has been handled by now)
    assert not m.wait_cycles(1, timeout=0.3)
    assert rig.sim.syncs_done == syncs
    assert all(d.node.nmt.state == "PRE-OPERATIONAL" for d in rig.sim.drives)
    assert not [e for e in rig.events if "left OPERATIONAL" in e]  # our own NMT command
    m.activate()
    assert m.wait_cycles(20, timeout=5.0)
    assert m.command(1).startswith("enabled")


def test_deactivate_aborts_a_running_profile(rig_factory) -> None:
    rig = rig_factory()
    run, _q1 = rig.moving(wait_for, delta=0.3, duration=1.5, progress=0.1)
    rig.master.deactivate()
    assert run.done.is_set() and not run.success
    assert "deactivated" in run.message


def test_configure_fails_naming_the_drive_when_none_answers() -> None:
    channel = "lifecycle-empty-bus"
    from superb_drivers.drive.limits import model_axis_limits
    from superb_kinematics.params import load_params

    l1, l2 = model_axis_limits(load_params("superb"))
    cfg = MasterConfig(joint_names=JOINTS, node_ids=(1, 2),
                       limits={"actuator_1": l1, "actuator_2": l2}, sdo_timeout=0.1,
                       boot_timeout=0.2)
    m = DriveMaster(cfg, can.Bus(interface="virtual", channel=channel))
    try:
        with pytest.raises(DriveError, match="node 1"):
            m.configure()
        with pytest.raises(DriveError, match="not configured"):
            m.activate()
    finally:
        m.close()


def test_power_cycled_drive_is_seen_and_a_new_master_recovers_it(rig_factory) -> None:
    rig = rig_factory()
    m = rig.master
    drive = rig.sim.drives[1]
    assert drive.get(c.PRODUCER_HEARTBEAT) != 0  # configured by the master
    rig.sim.power_cycle(1, off_time=0.6)
    wait_for(lambda: any("heartbeat of actuator_2" in e for e in rig.events), 3.0,
             "the lost heartbeat seen")
    wait_for(lambda: any("drive rebooted" in e or a.nmt_fault
                         for e in rig.events for a in m.snapshot().axes), 5.0,
             "the boot-up seen")
    # the drive came back with its power-on configuration
    assert drive.powered and drive.node.nmt.state == "PRE-OPERATIONAL"
    assert drive.get(c.PRODUCER_HEARTBEAT) == 0
    with pytest.raises(DriveError, match="rebooted"):
        m.command(1)
    m.deactivate()
    with pytest.raises(DriveError, match="rebooted"):
        m.activate()  # this master's configuration is gone from the drive
    m.close()
    rig.master = new = new_master(rig)
    new.start()
    snap = new.snapshot()
    assert not snap.armed and not any(a.enabled for a in snap.axes)  # nothing moves on its own
    assert drive.get(c.PRODUCER_HEARTBEAT) != 0
    assert new.command(1).startswith("enabled")
    q1 = rig.axis("actuator_2").position_setpoint
    run = new.start_profile(rig.cosine_move("actuator_2", q1, 0.1, 0.5))
    assert run.done.wait(10.0) and run.success, run.message


def test_a_powered_off_drive_is_silent() -> None:
    from superb_drivers.sim.drive import SimulatedDriveSet
    from superb_drivers.sim.plant import make_plant

    channel = "lifecycle-silent-drive"
    sim = SimulatedDriveSet(make_plant("superb", "balanced"),
                            can.Bus(interface="virtual", channel=channel), (1,)).start()
    probe = can.Bus(interface="virtual", channel=channel)
    try:
        sim.drives[0].power_off()
        while probe.recv(0.05) is not None:
            pass
        # SDO upload of 0x1000 and an NMT reset: no answer, no boot-up
        probe.send(can.Message(arbitration_id=0x601, data=[0x40, 0x00, 0x10, 0, 0, 0, 0, 0],
                               is_extended_id=False))
        probe.send(can.Message(arbitration_id=0x000, data=[0x81, 1], is_extended_id=False))
        assert probe.recv(0.3) is None
        sim.drives[0].power_on()
        boot = probe.recv(1.0)
        assert boot is not None and boot.arbitration_id == 0x701 and bytes(boot.data) == b"\0"
    finally:
        probe.shutdown()
        sim.stop()
