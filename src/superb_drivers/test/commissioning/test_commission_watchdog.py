"""The master_watchdog check against the simulated drives on a virtual bus: it passes and reports
both reaction times, leaves the drives as found, and fails naming the cause for a drive whose
heartbeat consumer cannot be switched on, or whose abort connection option is fixed at 0 (no
reaction to a lost master). Those drives are made from their EDS (0x1016 sub 1 or 0x6007
read-only with a default of 0): the simulated drive then behaves as such a device does, the
check's writes are refused by its SDO server and the guard really stays off."""

from __future__ import annotations

import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import canopen
import pytest
from superb_drivers.commissioning.report import Check
from superb_drivers.commissioning.settings import DriveSettings, SettingsError, config_dir
from superb_drivers.commissioning.sim import SimulatedDevices
from superb_drivers.commissioning.watchdog import check_master_watchdog
from superb_drivers.drive import cia402 as c
from superb_drivers.drive.bus import make_bus

# what the check writes and must put back
RESTORED = [(0x1016, 1), (0x6007, 0), (0x605E, 0), (0x6060, 0), (0x1006, 0), (0x60C2, 1),
            (0x60C2, 2)] + [(0x1400, sub) for sub in (1, 2, 5)] + [(0x1600, sub)
                                                                    for sub in range(9)]
TIMES = re.compile(r"0x8130 after (\d+) ms, 0x8250 after (\d+) ms")


def od_values(drive) -> dict[tuple[int, int], int | float]:
    return {key: drive.get(*key) for key in RESTORED}


@contextmanager
def watchdog_on(devices: SimulatedDevices, settings: DriveSettings
                ) -> Iterator[tuple[canopen.Network, dict[int, canopen.RemoteNode]]]:
    bus = make_bus(settings.interface, settings.channel)
    network = canopen.Network(bus)
    network.connect()
    try:
        nodes = {}
        for nid in settings.node_ids:
            node = canopen.RemoteNode(nid, devices.eds or str(config_dir() / "etel_cia402.eds"))
            node.sdo.RESPONSE_TIMEOUT = settings.sdo_timeout
            network.add_node(node)
            nodes[nid] = node
        yield network, nodes
    finally:
        network.disconnect()


def run_on(devices: SimulatedDevices, nid: int = 1) -> Check:
    settings = devices.drive_settings(DriveSettings())
    with watchdog_on(devices, settings) as (network, nodes):
        return check_master_watchdog(network, nodes[nid], f"drive (node {nid})", settings)


def eds_with_fixed(tmp_path: Path, section: str, name: str) -> str:
    """The package's EDS with object ``section`` read-only at 0."""
    text = (config_dir() / "etel_cia402.eds").read_text()
    head = f"[{section}]\n"
    start = text.index(head)
    end = text.find("\n[", start + len(head))
    body = text[start:end]
    body = re.sub(r"AccessType=\w+", "AccessType=ro", body)
    body = re.sub(r"DefaultValue=\S+", "DefaultValue=0", body)
    path = tmp_path / name
    path.write_text(text[:start] + body + text[end:])
    return str(path)


def test_a_silent_master_stops_the_drive_and_it_is_left_as_found(sim_drives) -> None:
    drive = sim_drives.drives.drives[0]
    before = od_values(drive)
    check = run_on(sim_drives)
    assert check.passed, check
    assert check.name == "master_watchdog"
    found = TIMES.fullmatch(check.value)
    assert found, check.value
    heartbeat_ms, rpdo_ms = (int(v) for v in found.groups())
    settings = sim_drives.drive_settings(DriveSettings())
    # never before the drive's own time (its EMCY is a reaction to the silence), within the bound
    assert 200 <= heartbeat_ms <= (0.2 + settings.watchdog_margin) * 1000
    assert 50 <= rpdo_ms <= (0.05 + settings.watchdog_margin) * 1000
    assert drive.stats.emcys == [c.EMCY_HEARTBEAT, c.EMCY_RPDO_TIMEOUT]
    assert re.search(r"Heartbeat stopped: FAULT[A-Z_]*\. RPDO1 stopped: FAULT", check.detail)
    assert "Put back: FAULT_RESET" in check.detail and "Not put back" not in check.detail
    assert od_values(drive) == before
    assert drive.state == c.State.SWITCH_ON_DISABLED
    assert drive.node.nmt.state == "PRE-OPERATIONAL"
    # the drive held its position while enabled: nothing moved
    held = re.search(r"Held at rest: (\S+) rad", check.detail)
    assert held and float(held.group(1)) < 1e-3
    # the other drive was not touched
    assert sim_drives.drives.drives[1].stats.emcys == []


def test_a_drive_whose_consumer_stays_off_fails(tmp_path) -> None:
    eds = eds_with_fixed(tmp_path, "1016sub1", "no_consumer.eds")
    with SimulatedDevices(eds=eds, daq=False) as devices:
        check = run_on(devices)
        drive = devices.drives.drives[0]
        assert drive.get(0x1016, 1) == 0
        assert drive.state == c.State.SWITCH_ON_DISABLED
    assert not check.passed
    assert check.value.startswith("no 0x8130, 0x8250 after")
    assert "No EMCY 0x8130 (heartbeat consumer timeout) within 700 ms" in check.detail
    assert "the drive is SWITCH_ON_DISABLED" in check.detail
    assert "0x1016:1 = 0x007F00C8 refused" in check.detail  # 127 << 16 | 200 ms
    assert "0x1016:1 = 0x00000000: consumer heartbeat off" in check.detail
    assert drive.stats.emcys == [c.EMCY_RPDO_TIMEOUT]


def test_a_drive_that_does_not_react_to_a_lost_master_fails(tmp_path) -> None:
    eds = eds_with_fixed(tmp_path, "6007", "no_abort_reaction.eds")
    with SimulatedDevices(eds=eds, daq=False) as devices:
        check = run_on(devices)
        drive = devices.drives.drives[0]
        # enabled when the RPDOs stopped, it kept going: the check disabled it afterwards
        assert drive.state == c.State.SWITCH_ON_DISABLED
        assert drive.node.nmt.state == "PRE-OPERATIONAL"
    assert not check.passed
    assert check.value == "no 0x8130, no 0x8250"
    assert "RPDO1 stopped: OPERATION_ENABLED" in check.detail
    assert "0x6007 = 0: no reaction to a lost master" in check.detail
    assert drive.stats.emcys == []


def test_a_drive_found_in_fault_is_refused_and_not_written(sim_drives) -> None:
    drive = sim_drives.drives.drives[0]
    drive.fault(c.EMCY_GENERIC)
    writes: list[tuple[int, int]] = []
    drive.node.add_write_callback(
        lambda index, subindex, od, data: writes.append((index, subindex)))
    check = run_on(sim_drives)
    assert not check.passed and check.value == "not run"
    assert "The drive is FAULT" in check.detail and "Nothing was written" in check.detail
    assert writes == [] and drive.state == c.State.FAULT


def test_watchdog_settings_are_validated() -> None:
    with pytest.raises(SettingsError, match="master_node_id"):
        DriveSettings(master_node_id=1)  # a drive's node id
    with pytest.raises(SettingsError, match="master_heartbeat_period"):
        DriveSettings(master_heartbeat_period=0.2, drive_consumer_timeout=0.2)
    with pytest.raises(SettingsError, match="watchdog_margin"):
        DriveSettings(watchdog_margin=-0.1)
