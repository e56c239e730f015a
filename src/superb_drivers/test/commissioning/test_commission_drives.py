"""The drive checks against the simulated drives on a virtual bus, and the faults they must name:
a wrong device type, a refused PDO mapping, another master on the bus. The faults are made from
outside the simulated drives' code: their object dictionary (0x1000) and canopen LocalNode's
write callback hook."""

from __future__ import annotations

import struct

import canopen
from superb_drivers.commissioning import pdo
from superb_drivers.commissioning.drives import check_drives
from superb_drivers.commissioning.limits import configured_limits
from superb_drivers.commissioning.report import Check, failures
from superb_drivers.drive.bus import make_bus
from superb_drivers.drive.master import DriveMaster, MasterConfig
from superb_drivers.drive.units import COUNTS_PER_RAD

DRIVE_CHECKS = ["identity", "device_type", "eds_match", "csp_supported", "pdo_mapping",
                "position_limits", "max_torque", "heartbeat", "master_watchdog"]
SDO_ABORT_NOT_MAPPABLE = 0x06040041
# the objects the check writes: heartbeats, limits, master_watchdog's guards, mode and cycle
# period, every PDO communication and mapping entry
WRITTEN = [(0x1017, 0), (0x607D, 1), (0x607D, 2), (0x6072, 0), (0x1016, 1), (0x6007, 0),
           (0x605E, 0), (0x6060, 0), (0x1006, 0), (0x60C2, 1), (0x60C2, 2)] + [
    (index, sub) for index in (0x1400, 0x1401, 0x1800, 0x1801) for sub in (1, 2, 5)] + [
    (index, sub) for index in (0x1600, 0x1601, 0x1A00, 0x1A01) for sub in range(9)]


def run(settings) -> list[Check]:
    bus = make_bus(settings.interface, settings.channel)
    try:
        return check_drives(bus, settings)
    finally:
        bus.shutdown()


def od_values(drive) -> dict[tuple[int, int], int]:
    return {key: drive.get(*key) for key in WRITTEN}


def of(checks: list[Check], device_node: int) -> dict[str, Check]:
    return {c.name: c for c in checks if c.device.endswith(f"(node {device_node})")}


def test_simulated_drives_pass_and_are_left_as_found(sim_drives, drive_settings) -> None:
    before = [od_values(d) for d in sim_drives.drives.drives]
    checks = run(drive_settings)
    assert not failures(checks), [c for c in checks if not c.passed]
    for nid in (1, 2):
        assert list(of(checks, nid)) == DRIVE_CHECKS
    assert checks[0].name == "bus_free" and checks[0].passed
    # the limits read back are drive_node's, in SI
    lim = configured_limits(drive_settings)["actuator_2"]
    assert of(checks, 2)["position_limits"].value.startswith(
        f"[{lim.position_min:.4f}, {lim.position_max:.4f}] rad")
    heartbeat = of(checks, 1)["heartbeat"]
    assert "PRE-OPERATIONAL" in heartbeat.detail and "restored" in heartbeat.detail
    assert [od_values(d) for d in sim_drives.drives.drives] == before
    # master_watchdog started and enabled them: they are back to pre-operational, disabled
    assert all(d.node.nmt.state == "PRE-OPERATIONAL" for d in sim_drives.drives.drives)
    assert all(d.state == "SWITCH_ON_DISABLED" for d in sim_drives.drives.drives)


def test_wrong_device_type_is_named_and_nothing_is_written(sim_drives, drive_settings) -> None:
    drive = sim_drives.drives.drives[1]
    drive.node.data_store.setdefault(0x1000, {})[0] = struct.pack("<I", 0x00020191)
    writes: list[tuple[int, int]] = []
    drive.node.add_write_callback(
        lambda index, subindex, od, data: writes.append((index, subindex)))
    checks = run(drive_settings)
    node2 = of(checks, 2)
    assert not node2["device_type"].passed
    assert node2["device_type"].value == "0x00020191 (profile 401)"
    assert "not CiA 402" in node2["device_type"].detail
    assert not node2["configuration"].passed
    assert "pdo_mapping" not in node2 and "heartbeat" not in node2
    assert "master_watchdog" not in node2
    assert writes == []
    assert {c.name for c in failures(checks)} == {"device_type", "configuration"}
    assert all(c.passed for c in of(checks, 1).values())


def test_refused_pdo_mapping_is_named(sim_drives, drive_settings) -> None:
    """A drive that cannot map the torque actual value into a TPDO (SDO abort 0x06040041)."""
    drive = sim_drives.drives.drives[0]

    def refuse(index: int, subindex: int, od, data: bytes) -> None:
        if 0x1A00 <= index <= 0x1A01 and subindex > 0 \
                and struct.unpack("<I", data)[0] == 0x60770010:
            raise canopen.SdoAbortedError(SDO_ABORT_NOT_MAPPABLE)

    drive.node.add_write_callback(refuse)
    checks = run(drive_settings)
    mapping = of(checks, 1)["pdo_mapping"]
    assert not mapping.passed
    assert "PDO mapping refused: TPDO2 (0x1A01) refused" in mapping.detail
    assert "0x06040041" in mapping.detail
    assert [c.name for c in failures(checks)] == ["pdo_mapping"]
    assert of(checks, 2)["pdo_mapping"].passed


def test_layout_is_the_one_drive_master_maps_and_a_running_master_blocks_writes(
        sim_drives, drive_settings) -> None:
    """DRIVE_NODE_PDOS against what DriveMaster really writes to a drive; while the master
    runs (SYNC on the bus), the check writes nothing."""
    from superb_drivers.drive.limits import model_axis_limits
    from superb_kinematics.params import load_params

    lims = model_axis_limits(load_params("superb"))
    cfg = MasterConfig(joint_names=("actuator_1", "actuator_2"), node_ids=(1, 2),
                       limits=dict(zip(("actuator_1", "actuator_2"), lims, strict=True)),
                       drive_heartbeat_timeout=1.0, drive_consumer_timeout=1.0,
                       rpdo_deadline=drive_settings.rpdo_deadline, sync_period=0.01)
    master = DriveMaster(cfg, make_bus("virtual", sim_drives.drive_channel))
    master.start()
    try:
        deadline_ms = round(cfg.rpdo_deadline * 1000)
        for drive in sim_drives.drives.drives:
            for spec in pdo.DRIVE_NODE_PDOS:
                cob = int(drive.get(spec.comm_index, 1))
                assert bool(cob & pdo.PDO_INVALID) != spec.enabled, spec.name
                if spec.enabled:
                    assert cob & 0x7FF == spec.cob_base + drive.id
                if spec.trans_type is not None:
                    assert drive.get(spec.comm_index, 2) == spec.trans_type
                if spec.event_timer:
                    assert drive.get(spec.comm_index, 5) == deadline_ms
                mapped = [int(drive.get(spec.map_index, k))
                          for k in range(1, int(drive.get(spec.map_index, 0)) + 1)]
                assert mapped == [i << 16 | s << 8 | b for i, s, b in spec.entries], spec.name
        mapped_limits = [int(d.get(0x607D, 2)) for d in sim_drives.drives.drives]
        checks = run(drive_settings)
    finally:
        master.close()
    free = checks[0]
    assert free.name == "bus_free" and not free.passed
    assert "0x080" in free.value and "stop drive_node first" in free.detail
    # read-only checks still ran, nothing was written (the master's limits are still there)
    assert of(checks, 1)["device_type"].passed and "pdo_mapping" not in of(checks, 1)
    assert "master_watchdog" not in of(checks, 1)
    assert [int(d.get(0x607D, 2)) for d in sim_drives.drives.drives] == mapped_limits
    assert mapped_limits[1] == round(lims[1].position_max * COUNTS_PER_RAD)


def test_absent_drive_is_named(sim_drives, drive_settings) -> None:
    from dataclasses import replace

    settings = replace(drive_settings, node_ids=(1, 5), sdo_timeout=0.1)
    checks = run(settings)
    node5 = of(checks, 5)
    assert list(node5) == ["identity"]
    assert not node5["identity"].passed
    assert "no SDO response" in node5["identity"].detail
    assert "node id 5" in node5["identity"].detail


def test_speed_limit_objects_are_checked_when_the_eds_has_them(tmp_path) -> None:
    """An EDS with 0x607F (max profile velocity, inc/s): the drive's value must not be below
    drive_node's velocity limit."""
    from superb_drivers.commissioning.settings import DriveSettings, config_dir
    from superb_drivers.commissioning.sim import SimulatedDevices

    eds = (config_dir() / "etel_cia402.eds").read_text()
    section = ("\n[607F]\nParameterName=Max profile velocity\nObjectType=0x7\n"
               "DataType=0x0007\nAccessType=rw\nDefaultValue=1000000\nPDOMapping=0\n")
    path = tmp_path / "with_607f.eds"
    path.write_text(eds + section)
    with SimulatedDevices(eds=str(path), daq=False) as devices:
        settings = devices.drive_settings(DriveSettings(range_margin=0.02))
        checks = run(settings)
    check = of(checks, 1)["max_profile_velocity"]
    # 1e6 inc/s = 5.99 rad/s, below the model's 30 rad/s actuator velocity limit
    assert not check.passed
    assert check.value == f"1e+06 inc/s = {1e6 / COUNTS_PER_RAD:.2f} rad/s"
    assert "velocity_limit" in check.detail


def test_bus_load_of_drive_nodes_cycle_is_measured_on_the_bus(sim_drives, drive_settings
                                                              ) -> None:
    """The bus load check runs drive_node's cycle (SYNC, RPDO1 per drive, the drives' TPDOs,
    heartbeats) and reports its load; the drives are left as found (the test above), and a
    lower budget or a slower cycle shows in the result."""
    import re
    from dataclasses import replace

    def mean_of(check: Check) -> float:
        found = re.match(r"mean ([0-9.]+)%", check.value)
        assert found, check.value
        return float(found.group(1)) / 100

    checks = run(drive_settings)
    load = checks[-1]
    assert (load.name, load.device) == ("bus_load", "drive bus")
    assert load.passed, load
    assert "worst-case stuffing mean" in load.value and "restored" in load.detail
    # SYNC and the two RPDO1 alone are a quarter of the bus: the drives' TPDOs were counted
    assert 0.40 < mean_of(load) <= 0.5
    assert all(d.node.nmt.state == "PRE-OPERATIONAL" for d in sim_drives.drives.drives)
    tight = run(replace(drive_settings, bus_load_limit=0.3))[-1]
    assert not tight.passed and "more than 30% of the bus" in tight.detail
    slow = run(replace(drive_settings, sync_rate=500.0))[-1]
    assert slow.passed and abs(mean_of(slow) - mean_of(load) / 2) < 0.03, (slow, load)
