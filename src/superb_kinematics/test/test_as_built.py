"""As-built overlays: merge order, derived values frozen, trims, key checks, identity hash."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from superb_kinematics.as_built import (
    AsBuiltError,
    load_as_built,
    parse_as_built_list,
    trim_counter_mass,
)
from superb_kinematics.balance import theta_m
from superb_kinematics.dynamics import base_reactions, load_cell_reference
from superb_kinematics.kinematics import geometry, q_from_theta
from superb_kinematics.params import load_params


def _write(tmp_path: Path, name: str, doc: dict) -> str:
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc))
    return str(path)


def test_nominal_is_the_set_itself() -> None:
    ab = load_as_built("")
    assert ab.name == "nominal" and ab.sha256 == "" and ab.sources == ()
    nominal = load_params()
    assert ab.params.four_bars == nominal.four_bars
    assert load_as_built(None).params.actuators == nominal.actuators
    assert parse_as_built_list("none") == [] and parse_as_built_list(" a, b ,") == ["a", "b"]


def test_set_add_and_derived_values_frozen(tmp_path: Path) -> None:
    nominal = load_params()
    ov = _write(tmp_path, "heavy", {
        "set": {"four_bars": {"dof1": {"link1": {"mass_kg": 0.6}}}},
        "add": {"counter_masses": {"corrected": {"dof2": {"link3": {"mass_kg": -0.1}}}},
                "four_bars": {"dof2": {"theta_m_deg": 0.25}},
                "load_cells": {"cell_gains": [0.01, 0.0, -0.02]}}})
    ab = load_as_built(ov)
    p = ab.params
    assert p.four_bars[0].link1.mass == 0.6
    assert p.four_bars[1].link3_cm.mass == pytest.approx(nominal.four_bars[1].link3_cm.mass - 0.1)
    assert p.load_cells.cell_gains == pytest.approx((1.01, 1.0, 0.98))
    # link 1 of DoF 1 is heavier, but it stays welded where the design put it: theta_m and
    # the load-cell reference are the nominal ones, DoF 2's link 1 turned by 0.25 deg
    off = geometry(p).link_offset - geometry(nominal).link_offset
    assert off[0] == pytest.approx(0.0, abs=1e-12)
    assert off[1] == pytest.approx(-math.radians(0.25), abs=1e-12)
    assert math.degrees(p.four_bars[1].theta_m) == pytest.approx(
        math.degrees(theta_m(nominal)[1]) + 0.25)
    assert np.allclose(load_cell_reference(p), load_cell_reference(nominal), atol=1e-12)
    assert p.four_bars[0].ground_angle == pytest.approx(nominal.four_bars[0].ground_angle)
    assert ab.name == "heavy" and len(ab.sha256) == 64


def test_overlays_compose_in_order(tmp_path: Path) -> None:
    a = _write(tmp_path, "a", {"set": {"actuators": {"rotor_inertia_kgm2": 0.004}}})
    b = _write(tmp_path, "b", {"add": {"actuators": {"rotor_inertia_kgm2": 0.0005}}})
    assert load_as_built([a, b]).params.actuators.rotor_inertia == pytest.approx(0.0045)
    assert load_as_built(f"{b},{a}").params.actuators.rotor_inertia == pytest.approx(0.004)
    ab = load_as_built([a, b])
    assert ab.name == "a+b"
    # the hash is of the overlays' content, not of their formatting or comments
    Path(a).write_text("# a comment\nset:\n  actuators:\n    rotor_inertia_kgm2: 0.004\n")
    assert load_as_built([a, b]).sha256 == ab.sha256
    assert load_as_built([b, a]).sha256 != ab.sha256


def test_trim_is_an_exact_point_mass() -> None:
    cm = {"position_m": 0.3, "offset_m": 0.0, "mass_kg": 0.7, "inertia_kgm2": 0.002}
    same = trim_counter_mass(cm, 0.05, 0.0, 0.0)
    assert same["position_m"] == pytest.approx(0.3) and same["offset_m"] == pytest.approx(0.0)
    assert same["mass_kg"] == pytest.approx(0.75) and same["inertia_kgm2"] == pytest.approx(0.002)
    # 90 deg: first moment across the link = m * distance; inertia about the joint grows by m d^2
    side = trim_counter_mass(cm, 0.05, 90.0, 1e-4)
    assert side["mass_kg"] * side["offset_m"] == pytest.approx(0.05 * 0.3)
    assert side["mass_kg"] * side["position_m"] == pytest.approx(0.7 * 0.3)
    j_before = 0.002 + 0.7 * 0.3**2
    j_after = side["inertia_kgm2"] + side["mass_kg"] * (side["position_m"] ** 2
                                                      + side["offset_m"] ** 2)
    assert j_after == pytest.approx(j_before + 0.05 * 0.3**2 + 1e-4)
    with pytest.raises(AsBuiltError, match="leaves"):
        trim_counter_mass(cm, -0.8, 0.0, 0.0)


def test_trim_moves_the_plant_reactions(tmp_path: Path) -> None:
    """A trim changes the counter-mass' contribution exactly like a heavier counter-mass."""
    nominal = load_params()
    trim = _write(tmp_path, "t", {"trim": {"dof1": {"coupler": {"mass_kg": 0.03}}}})
    add = _write(tmp_path, "m", {"add": {"counter_masses": {"corrected": {
        "dof1": {"coupler": {"mass_kg": 0.03}}}}}})
    q = q_from_theta(nominal, np.radians([[30.0, 135.0], [50.0, 135.0]]))
    qd, qdd = np.array([[2.0, 0.0], [1.0, 0.0]]), np.array([[200.0, 0.0], [-100.0, 0.0]])
    ra = base_reactions(load_as_built(trim).params, q, qd, qdd, point="load_cells")
    rb = base_reactions(load_as_built(add).params, q, qd, qdd, point="load_cells")
    rn = base_reactions(nominal, q, qd, qdd, point="load_cells")
    assert np.allclose(np.stack(ra), np.stack(rb), atol=1e-12)
    assert not np.allclose(np.stack(ra), np.stack(rn), atol=1e-3)


@pytest.mark.parametrize(("doc", "message"), [
    ({"set": {"four_bars": {"dof1": {"link1": {"mas_kg": 1.0}}}}},
     r"set\.four_bars\.dof1\.link1\.mas_kg: unknown key \(known: com_m, inertia_kgm2, mass_kg\)"),
    ({"add": {"four_bars": {"dof3": {}}}}, r"add\.four_bars\.dof3: unknown key"),
    ({"sett": {}}, r"sett: unknown key"),
    ({"set": {"name": "x"}}, r"set\.name: unknown key"),
    ({"set": {"actuators": {"rotor_inertia_kgm2": "big"}}}, r"expected a number"),
    ({"add": {"load_cells": {"cell_gains": [1.0]}}}, r"expected a list of 3 numbers"),
    ({"trim": {"dof1": {"link2": {"mass_kg": 0.1}}}}, r"trim\.dof1\.link2: unknown key"),
    ({"trim": {"dof1": {"coupler": {"grams": 1}}}}, r"trim\.dof1\.coupler\.grams: unknown key"),
    ({"set": {"actuators": {"rotor_inertia_kgm2": -1.0}}}, r"rotor_inertia_kgm2: must be >= 0"),
    ({"base": "ds4"}, r"base: the overlay is for 'ds4'"),
])
def test_bad_overlays_name_the_key(tmp_path: Path, doc: dict, message: str) -> None:
    with pytest.raises(AsBuiltError, match=message):
        load_as_built(_write(tmp_path, "bad", doc))


def test_missing_overlay_is_named() -> None:
    with pytest.raises(AsBuiltError, match="neither a shipped overlay"):
        load_as_built("no_such_overlay")
