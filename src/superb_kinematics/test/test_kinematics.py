import numpy as np
import pytest
from superb_kinematics.kinematics import (
    forward_kinematics,
    four_bar_state,
    geometry,
    inverse_kinematics,
    jacobian,
    q_from_theta,
    singularity_margin,
    theta_from_q,
    theta_from_tip,
    tip_position,
)
from superb_kinematics.workspace import in_workspace, theta_grid, workspace_bounds

from superb_kinematics import balance


def test_q_theta_round_trip_over_workspace(superb):
    th = theta_grid(superb, 41)
    q = q_from_theta(superb, th)
    assert q.shape == th.shape
    np.testing.assert_allclose(theta_from_q(superb, q), th, atol=1e-12)


def test_fk_ik_round_trip(superb):
    rng = np.random.default_rng(1)
    lim = superb.limits
    th = np.stack((rng.uniform(*lim.theta1, 2000), rng.uniform(*lim.theta2, 2000)), -1)
    xy = tip_position(superb, th)
    ik = inverse_kinematics(superb, xy)
    np.testing.assert_allclose(forward_kinematics(superb, ik.q).xy, xy, atol=1e-12)
    np.testing.assert_allclose(ik.theta, th, atol=1e-10)


def test_tip_frame_is_eq25(superb):
    xy = tip_position(superb, np.radians([45.0, 135.0]))
    np.testing.assert_allclose(xy, [0.0, -0.3 * np.sqrt(2)], atol=1e-12)


def _eq21(fb, q, g):
    """Printed eq. 21-22 for link-1 angle psi1 (g = g_k of eq. 22)."""
    L1, L2 = fb.l1, fb.l2
    A = L1 * np.sin(g)
    B = L1**2 - 2 * np.cos(g) * L1 * L2 + L2**2
    D = 2 * L1**2 - 2 * L2 * np.cos(g) * L1
    psi2 = (g + fb.ground_angle + 2 * np.pi - np.arccos(D / (2 * np.sqrt(B) * L1))
            - np.arctan(A / (L2 - L1 * np.cos(g))))
    return psi2 - g - np.pi


def test_printed_eq21_to_24_match(superb):
    fb1, fb2 = superb.four_bars
    tm1, tm2 = balance.theta_m(superb)
    th = theta_grid(superb, 15).reshape(-1, 2)
    q = q_from_theta(superb, th)
    psi1_1 = _eq21(fb1, q[:, 0], q[:, 0] - fb1.ground_angle)
    psi1_2 = _eq21(fb2, q[:, 1], np.pi - q[:, 1] - fb2.ground_angle)  # mirrored four-bar
    t1 = tm1 + psi1_1 - np.pi                                           # eq. 23
    t2 = tm2 - psi1_2 + 2 * np.pi
    wrap = lambda a: np.angle(np.exp(1j * a))  # noqa: E731
    np.testing.assert_allclose(wrap(t1 - th[:, 0]), 0.0, atol=1e-12)
    np.testing.assert_allclose(wrap(t2 - th[:, 1]), 0.0, atol=1e-12)


def test_printed_eq26_27_match(superb):
    fb1, fb2 = superb.four_bars
    g1, g2 = fb1.ground_angle, fb2.ground_angle
    tm1, tm2 = balance.theta_m(superb)
    L1, L2 = geometry(superb).lengths
    th = theta_grid(superb, 15).reshape(-1, 2)
    q1, q2 = q_from_theta(superb, th).T
    a, b = fb2.l1, fb2.l2
    c2, s2 = np.cos(q2 + g2), np.sin(q2 + g2)
    ang2 = (tm2 - g2 + np.arctan(a * s2 / (b + a * c2))
            + np.arccos((a + b * c2) / np.sqrt(a * a + 2 * c2 * a * b + b * b)))
    a, b = fb1.l1, fb1.l2
    c1, s1 = np.cos(q1 - g1), np.sin(q1 - g1)
    ang1 = (tm1 + g1 - np.arccos((a - b * c1) / np.sqrt(a * a - 2 * c1 * a * b + b * b))
            - np.arctan(a * s1 / (b - a * c1)))
    xe = L2 * np.cos(ang2) - L1 * np.cos(ang1)
    ye = L2 * np.sin(ang2) - L1 * np.sin(ang1)
    np.testing.assert_allclose(np.stack((xe, ye), -1), tip_position(superb, th), atol=1e-12)


def test_jacobian_matches_finite_differences(superb):
    q = q_from_theta(superb, np.radians([[40.0, 140.0], [25.0, 150.0], [66.0, 115.0]]))
    jac = jacobian(superb, q)
    h = 1e-6
    for k in range(2):
        dq = np.zeros(2)
        dq[k] = h
        fd = (tip_position(superb, theta_from_q(superb, q + dq))
              - tip_position(superb, theta_from_q(superb, q - dq))) / (2 * h)
        np.testing.assert_allclose(jac[..., k], fd, atol=1e-8)


def test_angle_derivatives_match_finite_differences(superb):
    q = q_from_theta(superb, np.radians([[40.0, 140.0], [25.0, 150.0]]))
    h = 1e-5
    fs, fp, fm = (four_bar_state(superb, q + s * h) for s in (0.0, 1.0, -1.0))
    np.testing.assert_allclose(fs.dtheta, (fp.theta - fm.theta) / (2 * h), atol=1e-8)
    np.testing.assert_allclose(fs.ddtheta, (fp.dtheta - fm.dtheta) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(fs.dcoupler, (fp.coupler - fm.coupler) / (2 * h), atol=1e-8)
    np.testing.assert_allclose(fs.ddcoupler, (fp.dcoupler - fm.dcoupler) / (2 * h), atol=1e-7)


def test_tip_velocity_and_acceleration_match_finite_differences(superb):
    t = np.linspace(0, 0.2, 2001)
    qc = q_from_theta(superb, np.radians([45.0, 135.0]))
    q = qc + np.stack((0.2 * np.sin(9 * t), 0.15 * np.cos(13 * t)), -1)
    qd = np.stack((1.8 * np.cos(9 * t), -1.95 * np.sin(13 * t)), -1)
    qdd = np.stack((-16.2 * np.sin(9 * t), -25.35 * np.cos(13 * t)), -1)
    fk = forward_kinematics(superb, q, qd, qdd)
    v = np.gradient(fk.xy, t, axis=0)
    a = np.gradient(fk.xy_d, t, axis=0)
    np.testing.assert_allclose(fk.xy_d[2:-2], v[2:-2], atol=1e-5)
    np.testing.assert_allclose(fk.xy_dd[2:-2], a[2:-2], atol=1e-3)
    ik = inverse_kinematics(superb, fk.xy, fk.xy_d, fk.xy_dd)
    np.testing.assert_allclose(ik.qd, qd, atol=1e-10)
    np.testing.assert_allclose(ik.qdd, qdd, atol=1e-8)


def test_singularity_margin_and_workspace(superb):
    th = theta_grid(superb, 31)
    margin = singularity_margin(superb, q_from_theta(superb, th))
    assert margin.min() > 0.5  # well away from the four-bar singularities
    assert in_workspace(superb, th).all()
    assert not in_workspace(superb, np.radians([75.0, 135.0]))
    ws = workspace_bounds(superb)
    assert ws["x_m"][0] < 0 < ws["x_m"][1] and ws["y_m"][1] < 0


def test_unreachable_tip_raises(superb):
    with pytest.raises(ValueError, match="out of reach"):
        theta_from_tip(superb, np.array([0.0, -0.7]))
