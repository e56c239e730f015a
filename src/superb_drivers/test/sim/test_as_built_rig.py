"""The simulated rig's as-built parameters: the shipped thesis overlay, the plant and the simulated
DAQ use them, the nominal model does not change."""

from __future__ import annotations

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


def test_unknown_as_built_is_refused() -> None:
    with pytest.raises(ValueError, match="neither a shipped overlay"):
        load_rig_params("superb", "thesis_typo")
