import numpy as np
import pytest
from superb_kinematics.params import load_params
from superb_kinematics.workspace import theta_grid

from superb_kinematics import balance


def test_eq1_holds_with_payload_only(superb):
    e = balance.eq1_sides(superb)
    assert abs(e.relative_residual) < 5e-6
    without = balance.eq1_sides(superb, include_payload=False)
    assert abs(without.relative_residual) > 0.1  # the payload is needed (docs/model.md)


def test_cim_inertia_constant_only_when_balanced(superb):
    th = theta_grid(superb, 21)
    bal = balance.cim_inertia_about_origin(superb, th)
    unb = balance.cim_inertia_about_origin(superb, th, "unbalanced")
    assert np.ptp(bal) / bal.mean() < 1e-5
    assert np.ptp(unb) / unb.mean() > 1e-2


def test_ds4_counter_masses_resolve_to_the_table():
    ds4 = load_params("ds4")
    solved = balance.solve_counter_masses(ds4)
    for fb_tab, fb_sol in zip(ds4.four_bars, solved.four_bars, strict=True):
        for a, b in ((fb_tab.coupler_cm, fb_sol.coupler_cm), (fb_tab.link3_cm, fb_sol.link3_cm)):
            assert b.mass == pytest.approx(a.mass, rel=2e-5)
            assert b.inertia == pytest.approx(a.inertia, rel=2e-5)
    for dof in (1, 2):
        c = balance.case_ii(solved, dof)
        for r in (c.residual_eq9, c.residual_eq10, c.residual_eq11, c.residual_eq12):
            assert abs(r) < 1e-12


def test_superb_case_ii_residuals(superb, superb_printed):
    c1, c2 = balance.case_ii(superb, 1), balance.case_ii(superb, 2)
    assert abs(c1.residual_eq9) < 1e-5 and abs(c1.residual_eq10) < 1e-5
    assert abs(c2.residual_eq10) < 1e-5
    # DoF 2 coupler counter-mass a few percent heavy (docs/model.md)
    solved = balance.solve_counter_masses(superb).four_bars[1].coupler_cm.mass
    assert 0.01 < superb.four_bars[1].coupler_cm.mass / solved - 1 < 0.05
    assert -c2.residual_eq9 / c2.coupler_moment > 1e-3
    p1 = balance.case_ii(superb_printed, 1)
    assert abs(p1.residual_eq10) > 0.05  # printed reading is not force balanced


def test_moving_mass_ratio_is_9_9(superb):
    assert balance.moving_mass_ratio(superb) == pytest.approx(9.9, abs=0.01)


def test_theta_m_matches_eq24_signs(superb):
    tm1, tm2 = balance.theta_m(superb)
    assert 0 < tm1 < np.pi / 2 and -np.pi / 2 < tm2 < 0
