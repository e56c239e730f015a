import math

import pytest
import yaml
from superb_kinematics.params import ParamsError, eq19_ground_angle, load_params


def test_builtin_sets_load_with_si_units(superb):
    ds4 = load_params("ds4")
    assert superb.beams["beam_1"].length == pytest.approx(0.300)
    assert superb.payload.mass == pytest.approx(0.01244)
    assert superb.actuators.rotor_inertia == pytest.approx(0.00336)
    assert superb.actuators.torque_limit == pytest.approx(131.0)
    assert ds4.beams["beam_3s"].mass == pytest.approx(2.8275)
    assert superb.limits.theta1 == pytest.approx((math.radians(20), math.radians(70)))


def test_ground_angle_defaults_to_eq19(superb):
    for fb in superb.four_bars:
        assert math.degrees(fb.ground_angle) == pytest.approx(65.15, abs=0.005)
        assert 2 * fb.l4 * math.cos(fb.ground_angle) == pytest.approx(0.378, abs=5e-4)
    assert eq19_ground_angle(0.155, 0.45, math.radians(45)) == superb.four_bars[0].ground_angle


def test_counter_mass_readings_swap_rows(superb, superb_printed):
    c, p = superb.four_bars, superb_printed.four_bars
    assert c[0].link3_cm.mass == pytest.approx(1.48427)
    assert c[1].coupler_cm.mass == pytest.approx(0.72514)
    assert p[0].link3_cm.mass == pytest.approx(0.72514)
    assert p[1].coupler_cm.mass == pytest.approx(1.48427)
    assert p[0].link3_cm.position == c[0].link3_cm.position


def _dump(tmp_path, data):
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture
def raw():
    from importlib import resources

    text = (resources.files("superb_kinematics") / "params" / "superb.yaml").read_text()
    return yaml.safe_load(text)


def test_loads_from_file_path(tmp_path, raw):
    p = load_params(_dump(tmp_path, raw))
    assert p.name == "superb"


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d["cim"]["beams"]["beam_3"].pop("mass_kg"), "cim.beams.beam_3.mass_kg"),
    (lambda d: d["payload"].update(mass_kg=-1.0), "payload.mass_kg"),
    (lambda d: d["four_bars"]["dof2"]["coupler"].update(com_m="abc"),
     "four_bars.dof2.coupler.com_m"),
    (lambda d: d["four_bars"]["dof1"].update(l3_m=0.2), "four_bars.dof1.l1_m/l3_m"),
    (lambda d: d["cim"]["beams"]["beam_4"].update(length_m=0.25), "beam_4/beam_1"),
    (lambda d: d["limits"].update(theta1_deg=[70, 20]), "limits.theta1_deg"),
    (lambda d: d["actuators"].update(torque_limit_nm=float("nan")),
     "actuators.torque_limit_nm"),
])
def test_invalid_fields_are_named(tmp_path, raw, mutate, field):
    mutate(raw)
    with pytest.raises(ParamsError, match=field.replace(".", r"\.")):
        load_params(_dump(tmp_path, raw))


def test_unknown_set_and_reading_rejected():
    with pytest.raises(ParamsError, match="neither a built-in"):
        load_params("no_such_set")
    with pytest.raises(ParamsError, match="counter_mass_reading"):
        load_params("superb", counter_mass_reading="guess")
