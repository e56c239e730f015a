"""The command line: settings from the configuration files, ``main(argv)`` in-process with
``--sim`` (python-can's virtual bus works only inside one process), exit codes, and the
installed executable itself (``ros2 run superb_drivers commission --sim --json``)."""

from __future__ import annotations

import json
import re

import pytest
import yaml
from superb_drivers.commissioning import cli
from superb_drivers.commissioning.settings import (
    DaqSettings,
    SettingsError,
    config_dir,
    daq_settings_from_file,
    drive_settings_from_file,
)

DRIVE_NAMES = {"bus_free", "identity", "device_type", "eds_match", "csp_supported",
               "pdo_mapping", "position_limits", "max_torque", "heartbeat", "master_watchdog",
               "bus_load"}
DAQ_NAMES = {"calibration_file", "calibration_plausible", "daq_link", "sample_rate",
             "counter_continuity", "frames_valid", "daq_status", "noise_floor",
             "saturation_headroom"}


def test_settings_come_from_the_nodes_files(tmp_path) -> None:
    drive = drive_settings_from_file(config_dir() / "drives.yaml")
    assert (drive.interface, drive.channel, drive.node_ids) == ("socketcan", "can0", (1, 2))
    assert drive.range_margin == 0.02 and drive.rpdo_deadline == 0.05
    assert (drive.master_node_id, drive.master_heartbeat_period,
            drive.drive_consumer_timeout) == (127, 0.02, 0.2)
    calibration = config_dir() / "loadcells.yaml"
    assert daq_settings_from_file(calibration) == DaqSettings(calibration_file=str(calibration))
    params = tmp_path / "loadcell_node.yaml"
    params.write_text(yaml.safe_dump({"loadcell_node": {"ros__parameters": {
        "interface": "pcan", "channel": "PCAN_USBBUS1", "arbitration_id": 161,
        "calibration_file": "/lab/cells.yaml", "tare_max_std": 0.2, "block_size": 100}}}))
    daq = daq_settings_from_file(params)
    assert (daq.interface, daq.channel, daq.arbitration_id) == ("pcan", "PCAN_USBBUS1", 161)
    assert (daq.calibration_file, daq.noise_limit) == ("/lab/cells.yaml", 0.2)
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"drive_node": {"ros__parameters": {"node_ids": "one"}}}))
    with pytest.raises(SettingsError, match="node_ids"):
        drive_settings_from_file(bad)


def test_flags_override_the_files() -> None:
    ns = cli.parse_args(["--channel", "can1", "--node-ids", "3", "4", "--daq-seconds", "5",
                         "--no-daq-fd"])
    drive, daq = cli.load_settings(ns)
    assert (drive.interface, drive.channel, drive.node_ids) == ("socketcan", "can1", (3, 4))
    assert drive.range_margin == 0.02  # the rest from config/drives.yaml
    assert (daq.seconds, daq.fd) == (5.0, False)


def test_help_and_bad_arguments(capsys) -> None:
    with pytest.raises(SystemExit) as done:
        cli.main(["--help"])
    assert done.value.code == 0
    assert "--daq-seconds" in capsys.readouterr().out
    assert cli.main(["--no-drives", "--no-daq"]) == 2
    assert cli.main(["--node-ids", "1", "2", "3"]) == 2  # three ids, two joint names


def test_sim_passes_in_process(capsys) -> None:
    assert cli.main(["--sim", "--json", "--daq-seconds", "1"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["passed"] and report["failed"] == 0
    names = {c["name"] for c in report["checks"]}
    assert names == DRIVE_NAMES | DAQ_NAMES
    devices = {c["device"] for c in report["checks"]}
    assert {"drive actuator_1 (node 1)", "drive actuator_2 (node 2)", "daq", "cell y"} <= devices
    assert set(report["checks"][0]) == {"name", "device", "passed", "value", "expected",
                                        "detail"}
    # both reaction times of each drive's own guards, measured on the simulated drives
    watchdogs = [c["value"] for c in report["checks"] if c["name"] == "master_watchdog"]
    assert len(watchdogs) == 2
    assert all(re.fullmatch(r"0x8130 after \d+ ms, 0x8250 after \d+ ms", v) for v in watchdogs)


def test_a_failure_exits_non_zero_and_is_in_the_table(capsys, tmp_path) -> None:
    missing = tmp_path / "none.yaml"
    assert cli.main(["--sim", "--no-drives", "--daq-seconds", "0.6", "--calibration-file",
                     str(missing)]) == 1
    table = capsys.readouterr().out
    line = next(ln for ln in table.splitlines() if "calibration_file" in ln)
    assert line.split()[:3] == ["daq", "calibration_file", "FAIL"]
    assert f"no calibration file at {missing}" in table
    assert "FAILED: daq: calibration_file" in table.splitlines()[-1]


def test_unopenable_buses_are_named(capsys) -> None:
    assert cli.main(["--json", "--interface", "socketcan", "--channel", "nocan9",
                     "--daq-interface", "socketcan", "--daq-channel", "nocan8"]) == 1
    checks = {(c["device"], c["name"]): c for c in json.loads(capsys.readouterr().out)["checks"]}
    bus = checks[("drive bus", "bus")]
    assert not bus["passed"] and "nocan9" in bus["expected"]
    link = checks[("daq", "daq_link")]
    assert (link["passed"], link["value"]) == (False, "bus not opened")
    assert link["detail"].startswith("socketcan:nocan8")
    # the calibration file is checked without the DAQ
    assert checks[("daq", "calibration_file")]["passed"]
    assert len(checks) == 4


def test_executable_sim_json(ros_graph) -> None:
    """The installed entry point, as ``ros2 run superb_drivers commission --sim --json``."""
    done = ros_graph.run("superb_drivers", "commission", "--sim", "--json", "--daq-seconds",
                         "1", timeout=240)
    assert done.returncode == 0, done.stdout + done.stderr
    report = json.loads(done.stdout)
    assert report["passed"] and {c["name"] for c in report["checks"]} == DRIVE_NAMES | DAQ_NAMES
