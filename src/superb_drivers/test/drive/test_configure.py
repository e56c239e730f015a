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
