"""The simulated rig's as-built parameters: the shipped thesis overlay, the plant and the simulated
DAQ use them, the nominal model does not change."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from superb_drivers.sim.as_built import load_rig_params, shipped
from superb_drivers.sim.daq import SimulatedDaq
from superb_drivers.sim.plant import make_plant
from superb_kinematics.dynamics import base_reactions
from superb_kinematics.params import load_params
from superb_kinematics.profiles import plan_single_actuator

START = {1: (30.0, 135.0), 2: (45.0, 150.0)}
GOAL = {1: (60.0, 135.0), 2: (45.0, 120.0)}


def _reductions(params, dof: int) -> tuple[float, float]:
    nominal = load_params()
    tr = plan_single_actuator(nominal, dof, np.radians(START[dof]), np.radians(GOAL[dof]), 1.6)
    out = []
    for build in ("balanced", "unbalanced"):
        fx, fy, mz = base_reactions(params, tr.q, tr.qd, tr.qdd, build, point="load_cells")
        out.append((np.max(np.hypot(fx, fy)), np.max(np.abs(mz))))
    return 1 - out[0][0] / out[1][0], 1 - out[0][1] / out[1][1]


def test_thesis_overlay_ships_and_differs_like_the_thesis() -> None:
    assert "thesis" in shipped()
    rig = load_rig_params("superb", "thesis")
    assert rig.name == "thesis" and len(rig.sha256) == 64
    nominal = load_params()
    # the nominal model predicts 99-100 % for both DoF; the as-built DoF 1 is clearly worse
    # than DoF 2 (thesis: 93.6 % vs 97.2 % measured)
    for dof in (1, 2):
        assert _reductions(nominal, dof)[0] > 0.99
    f1, _ = _reductions(rig.params, 1)
    f2, _ = _reductions(rig.params, 2)
    assert f1 < 0.97
    assert f2 > 0.99
    # the comments quote the thesis and say these are assumptions
    text = (Path(__file__).resolve().parents[2] / "superb_drivers" / "as_built"
            / "thesis.yaml").read_text()
    assert text.count("assumption") >= 5 and "too light" in text and "0.2 deg" in text
    assert load_rig_params("superb", "").name == "nominal"


def test_plant_and_daq_use_the_as_built(tmp_path: Path) -> None:
    cells = tmp_path / "cells.yaml"
    cells.write_text("set: {load_cells: {cell_gains: [1.02, 1.0, 0.99], "
                     "cell_offsets_n: [0.5, 0.0, -0.25]}}\n")
    rig = load_rig_params("superb", ["thesis", str(cells)])
    plant = make_plant(rig.params, "balanced", (0.0, -2.8))
    assert plant.dynamics.params is rig.params
    daq = SimulatedDaq.for_plant(plant)
    reference = SimulatedDaq.for_plant(make_plant(load_params(), "balanced", (0.0, -2.8)))
    try:
        # the same seeded precision, times the as-built gains; pre-tension plus the offsets
        assert np.allclose(daq.gains / reference.gains, [1.02, 1.0, 0.99])
        assert np.allclose(np.subtract(daq.config.preload_n, reference.config.preload_n),
                           [0.5, 0.0, -0.25])
        q = np.array([[0.0, -2.8]])
        qd, qdd = np.array([[2.0, 0.0]]), np.array([[300.0, 0.0]])
        got = daq._reactions(q, qd, qdd)
        want = np.stack(base_reactions(rig.params, q, qd, qdd, point="load_cells"), -1)
        assert np.allclose(got, want)
        assert not np.allclose(got, reference._reactions(q, qd, qdd), atol=1e-3)
    finally:
        daq.motion.close()  # type: ignore[attr-defined]
        reference.motion.close()  # type: ignore[attr-defined]


def test_cells_encode_with_the_as_built_geometry_and_a_known_load(tmp_path: Path) -> None:
    """The simulated cells are the overlay's (gains, offsets, lever arm), the calibration the
    node decodes with stays nominal: a known load decoded with it shows the difference."""
    lever = tmp_path / "lever.yaml"
    lever.write_text("set: {load_cells: {x_cell_offset_m: 0.14, "
                     "cell_gains: [1.0, 1.0, 0.98]}}\n")
    rig = load_rig_params("superb", str(lever))
    plant = make_plant(rig.params, "balanced", (0.0, -2.8))
    daq = SimulatedDaq.for_plant(plant)
    nominal = SimulatedDaq.for_plant(make_plant(load_params(), "balanced", (0.0, -2.8)))
    try:
        assert daq.calibration == nominal.calibration  # what the node decodes with
        assert [c.position for c in daq.geometry.cells] == [(0.0, 0.0), (0.0, -0.14),
                                                            (0.0, 0.14)]
        assert nominal.geometry == nominal.calibration
        wrench = np.array([[0.0, 0.0, 1.4]])  # a pure moment: on the x cells only
        # Mz = lever (F_x_low - F_x_high): +-Mz / (2 lever) on the as-built x cells, not the
        # calibration's +-Mz / 0.26
        assert np.allclose(daq.geometry.cells_from_wrench(wrench), [[0.0, 5.0, -5.0]])
        assert np.allclose(nominal.geometry.cells_from_wrench(wrench),
                           [[0.0, 1.4 / 0.26, -1.4 / 0.26]])
        # a known load reaches the cells through the as-built gains: the decoded change
        daq.config = replace(daq.config, vibration_n=0.0, noise_n=0.0)
        daq._vibration = type(daq._vibration)(daq.config.sample_rate, 0.0, 0.0,
                                              np.random.default_rng(0))
        daq._t_start = 0.0
        k = np.arange(10)
        before = daq.calibration.forces(daq._acquire(k)[0])
        daq.apply_load((0.0, 0.0, 1.4))
        after = daq.calibration.forces(daq._acquire(k + 10)[0])
        daq.apply_load(None)
        removed = daq.calibration.forces(daq._acquire(k + 20)[0])
        change = np.mean(after - before, axis=0)
        assert np.allclose(change, [0.0, 5.0 * daq.gains[1], -5.0 * daq.gains[2]], atol=1e-3)
        assert daq.gains[2] == pytest.approx(0.98, rel=2e-3)
        assert np.allclose(removed, before, atol=1e-3)
    finally:
        daq.motion.close()  # type: ignore[attr-defined]
        nominal.motion.close()  # type: ignore[attr-defined]


def test_unknown_as_built_is_refused() -> None:
    with pytest.raises(ValueError, match="neither a shipped overlay"):
        load_rig_params("superb", "thesis_typo")
