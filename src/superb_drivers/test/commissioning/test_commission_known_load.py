"""The known-load check of the cells (issue 22): calibration errors of the as-built cells
(``cell_gains``, ``cell_offsets_n`` of an overlay) are found and the cell named, by the
production backend and pipeline reading the simulated DAQ with a known load put on the base.

The simulated cells are built from the overlay, the node's calibration is the nominal one, so
the check cannot pass by construction: with zero errors in the overlay nothing is detected, with
errors exactly the wrong cells fail, by the overlay's amounts.
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from superb_drivers.commissioning.cli import main
from superb_drivers.commissioning.daq import KnownLoad, check_daq, known_load_checks, make_backend
from superb_drivers.commissioning.report import Check, failures
from superb_drivers.commissioning.settings import DaqSettings
from superb_drivers.commissioning.sim import SimulatedDevices
from superb_drivers.loadcell.calibration import default_calibration

CELLS = ("y", "x_neg", "x_pos")


def _overlay(tmp_path: Path, gains: list[float], offsets: list[float]) -> str:
    path = tmp_path / "cells.yaml"
    path.write_text(f"set: {{load_cells: {{cell_gains: {gains}, cell_offsets_n: {offsets}}}}}\n")
    return f"thesis,{path}"  # the mechanism's deviations do not matter at rest


def _check(as_built: str) -> dict[tuple[str, str], Check]:
    with SimulatedDevices(drives=False, as_built=as_built) as devices:
        settings = devices.daq_settings(replace(DaqSettings(), seconds=1.0))
        checks = check_daq(make_backend(settings), settings, devices.known_load())
    assert not [c for c in checks if c.device == "daq" and not c.passed], checks
    return {(c.device, c.name): c for c in checks}


def _number(check: Check) -> float:
    m = re.match(r"([+-][0-9.]+)", check.value)
    assert m, check.value
    return float(m.group(1))


def test_zero_errors_detect_nothing(tmp_path: Path) -> None:
    checks = _check(_overlay(tmp_path, [1.0, 1.0, 1.0], [0.0, 0.0, 0.0]))
    assert not failures(checks.values()), [c for c in checks.values() if not c.passed]
    for cell in CELLS:
        # the cells' own precision (+-0.1 %) and the rest noise, nothing more
        assert abs(_number(checks[(f"cell {cell}", "known_load_gain")])) < 0.2
        assert abs(_number(checks[(f"cell {cell}", "rest_offset")])) < 0.05


def test_gain_and_offset_errors_are_named(tmp_path: Path) -> None:
    checks = _check(_overlay(tmp_path, [1.0, 1.02, 1.0], [0.0, 0.0, 0.5]))
    failed = sorted((c.device, c.name) for c in failures(checks.values()))
    assert failed == [("cell x_neg", "known_load_gain"), ("cell x_pos", "rest_offset")]
    gain = checks[("cell x_neg", "known_load_gain")]
    assert _number(gain) == pytest.approx(2.0, abs=0.2)  # percent
    assert gain.detail.startswith(f"cell x_neg reads {gain.value.split()[0]} %")
    offset = checks[("cell x_pos", "rest_offset")]
    assert _number(offset) == pytest.approx(0.5, abs=0.05)  # N
    assert offset.detail.startswith(f"cell x_pos rests {offset.value.split()[0]} N")


def test_known_load_core_and_an_unloaded_cell() -> None:
    cal = default_calibration()
    load = KnownLoad(wrench=(10.0, 0.0, 0.0), apply=lambda: None, remove=lambda: None,
                     rest_n=(1.0, 0.0, 0.0))
    rest = np.array([1.0, 0.0, -0.3])
    # a pull along x at the reference point: 5 N on each x cell, nothing on the y cell;
    # x_pos reads 1 % low
    loaded = rest + np.array([0.0, 5.0, 4.95])
    got = {(c.device, c.name): c for c in known_load_checks(cal, rest, loaded, load)}
    assert got[("cell y", "known_load_gain")].passed
    assert got[("cell y", "known_load_gain")].value == "not measured"
    assert got[("cell x_neg", "known_load_gain")].passed
    assert not got[("cell x_pos", "known_load_gain")].passed
    assert _number(got[("cell x_pos", "known_load_gain")]) == pytest.approx(-1.0)
    assert [d for (d, n), c in got.items() if n == "rest_offset" and not c.passed] == \
        ["cell x_pos"]


def test_commission_sim_cli_names_the_cell(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                           ) -> None:
    overlay = _overlay(tmp_path, [0.97, 1.0, 1.0], [0.0, 0.0, 0.0])
    code = main(["--sim", "--no-drives", "--daq-seconds", "1", "--known-load", "10", "10", "0",
                 "--as-built", overlay, "--json"])
    out = capsys.readouterr().out
    assert code == 1, out
    import json

    failed = [(c["device"], c["name"]) for c in json.loads(out)["checks"] if not c["passed"]]
    assert failed == [("cell y", "known_load_gain")]
