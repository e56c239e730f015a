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
    assert d.get(0x1A00, 0) == 3 and d.get(0x1A00, 1) == 0x60410010
    assert abs(snap.axes[0].position - rig.plant.position(0)) < 1e-5
