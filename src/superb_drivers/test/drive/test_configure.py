"""Start-up of the drives by the master (drive.configure): NMT reset, SDO configuration, PDO
mapping, checked in the simulated drives' object dictionaries."""

from __future__ import annotations

from superb_drivers.drive.cia402 import State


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
    # TPDO1 every SYNC: statusword, position actual; TPDO2 every 10th: velocity, torque actual
    assert [d.get(0x1A00, k) for k in range(3)] == [2, 0x60410010, 0x60640020]
    assert [d.get(0x1A01, k) for k in range(3)] == [2, 0x606C0020, 0x60770010]
    assert (d.get(0x1800, 2), d.get(0x1801, 2)) == (1, 10)
    assert [p.size for p in d.pdos.tpdos] == [6, 6]
    assert abs(snap.axes[0].position - rig.plant.position(0)) < 1e-5


def test_servo_gains_are_refused_unless_the_eds_declares_them(tmp_path):
    """0x2000-0x2002 are the project's own manufacturer objects: with an EDS without them the
    configuration fails before anything is written, naming the EDS and the objects."""
    import can
    import pytest
    from superb_drivers.drive.eds import default_eds_path
    from superb_drivers.drive.master import DriveError, DriveMaster, MasterConfig
    from superb_drivers.sim.drive import SimulatedDriveSet
    from superb_drivers.sim.plant import make_plant

    eds = tmp_path / "vendor.eds"
    sections = default_eds_path().read_text().split("\n[")
    eds.write_text("\n[".join(s for s in sections
                              if not s.startswith(("2000]", "2001]", "2002]"))))
    channel = f"servo-gains-{tmp_path.name}"
    sim = SimulatedDriveSet(make_plant("superb", "balanced"),
                            can.Bus(interface="virtual", channel=channel), (1, 2)).start()
    before = sim.drives[0].get(0x1006)
    master = DriveMaster(MasterConfig(eds=str(eds), servo_gains=(50.0, 1.0, 0.0)),
                         can.Bus(interface="virtual", channel=channel))
    try:
        with pytest.raises(DriveError) as refused:
            master.start()
    finally:
        master.close()
        sim.stop()
    assert f"the EDS {eds} does not declare (0x2000, 0x2001, 0x2002 missing)" in str(
        refused.value)
    assert sim.drives[0].get(0x1006) == before  # nothing written (the SYNC period: default)
