"""The DAQ checks against the simulated DAQ on a virtual CAN FD bus, read through the production
backend and pipeline, and the faults they must name: a counter gap (the simulated DAQ's gap
injection), a missing and an implausible calibration file."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import yaml
from superb_drivers.commissioning.daq import check_daq, make_backend
from superb_drivers.commissioning.report import Check, failures
from superb_drivers.commissioning.settings import config_dir

LINK_CHECKS = ["daq_link", "sample_rate", "counter_continuity", "frames_valid", "daq_status"]
CELLS = ("y", "x_neg", "x_pos")


def named(checks: list[Check]) -> dict[tuple[str, str], Check]:
    return {(c.device, c.name): c for c in checks}


def test_simulated_daq_passes(daq_settings) -> None:
    checks = check_daq(make_backend(daq_settings), daq_settings)
    assert not failures(checks), [c for c in checks if not c.passed]
    names = named(checks)
    assert [c.name for c in checks if c.device == "daq"] == [
        "calibration_file", "calibration_plausible", *LINK_CHECKS]
    for cell in CELLS:
        noise = names[(f"cell {cell}", "noise_floor")]
        # the simulated environmental vibration: ~0.13 N RMS per cell (docs/loadcells.md)
        rms = float(noise.value.split()[0])
        assert 0.08 < rms < 0.2
        assert names[(f"cell {cell}", "saturation_headroom")].passed
    rate = float(names[("daq", "sample_rate")].value.split()[0])
    assert abs(rate / 10000.0 - 1) < 0.002


def test_counter_gap_is_named(sim_daq, daq_settings, wait) -> None:
    backend = make_backend(daq_settings)
    backend.start()  # receiving from now on: the check reads from this queue
    sent = sim_daq.daq.frames_sent
    # two sends of the DAQ after the reader opened: frames before the gap are in its queue
    wait(lambda: sim_daq.daq.frames_sent > sent, 5.0, "a first send of the simulated DAQ")
    sent = sim_daq.daq.frames_sent
    wait(lambda: sim_daq.daq.frames_sent > sent, 5.0, "a second send of the simulated DAQ")
    sim_daq.daq.inject_gap(37)
    checks = check_daq(backend, daq_settings)
    assert [c.name for c in failures(checks)] == ["counter_continuity"]
    gap = named(checks)[("daq", "counter_continuity")]
    assert gap.value.startswith("1 gaps (37 samples missing)")
    assert "gaps of [37] samples" in gap.detail


def test_missing_calibration_file_is_named(daq_settings, tmp_path) -> None:
    missing = tmp_path / "loadcells.yaml"
    settings = replace(daq_settings, calibration_file=str(missing))
    checks = check_daq(make_backend(settings), settings)
    assert [c.name for c in failures(checks)] == ["calibration_file"]
    cal = named(checks)[("daq", "calibration_file")]
    assert cal.value == "missing"
    assert f"no calibration file at {missing}" in cal.detail
    # the link is still checked; the per-cell checks need the gains and were not run
    assert [c.name for c in checks[1:]] == LINK_CHECKS
    assert not any(c.device.startswith("cell") for c in checks)


def test_implausible_gain_is_named(daq_settings, tmp_path) -> None:
    data = yaml.safe_load((config_dir() / "loadcells.yaml").read_text())
    data["loadcells"]["cells"][2]["sensitivity"] = 1.0e-9  # 44.5 N = 44.5e9 counts
    path: Path = tmp_path / "loadcells.yaml"
    path.write_text(yaml.safe_dump(data))
    settings = replace(daq_settings, calibration_file=str(path), seconds=0.6)
    checks = check_daq(make_backend(settings), settings)
    plausible = named(checks)[("daq", "calibration_plausible")]
    assert not plausible.passed
    assert plausible.detail.startswith("x_pos: sensitivity 1e-09 N/count puts its 44.5 N range "
                                       "on 44500000000 counts")


def test_silent_daq_is_named(sim_daq, daq_settings) -> None:
    sim_daq.daq.disconnect()  # the simulated DAQ stops answering
    checks = check_daq(make_backend(daq_settings), daq_settings)
    link = named(checks)[("daq", "daq_link")]
    assert [c.name for c in failures(checks)] == ["daq_link"]
    assert link.value == "no frames"
    assert link.detail.startswith(f"no valid frame from the DAQ on virtual:{sim_daq.daq_channel}")
    assert checks[-1] is link  # nothing else to check without samples
