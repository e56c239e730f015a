import numpy as np
import pytest
from superb_kinematics.dynamics import (
    base_reactions,
    bias_torque,
    centre_of_mass,
    forward_dynamics,
    inverse_dynamics,
    kinetic_energy,
    load_cell_forces,
    mass_matrix,
    reduced_inertia,
    shaking,
)
from superb_kinematics.kinematics import four_bar_state, geometry, q_from_theta

from superb_kinematics import balance


def test_ds4_resolved_balances_to_machine_precision(ds4_solved, two_input_motion):
    _, q, qd, qdd = two_input_motion(ds4_solved)
    bal = shaking(*base_reactions(ds4_solved, q, qd, qdd, "balanced"))
    unb = shaking(*base_reactions(ds4_solved, q, qd, qdd, "unbalanced"))
    assert unb.max_force_n > 0.1 and unb.max_moment_nm > 0.01
    assert bal.max_force_n < 1e-9 * unb.max_force_n
    assert bal.max_moment_nm < 1e-9 * unb.max_moment_nm


def test_superb_residual_shaking_is_small_not_zero(superb, two_input_motion):
    _, q, qd, qdd = two_input_motion(superb)
    bal = shaking(*base_reactions(superb, q, qd, qdd, "balanced"))
    unb = shaking(*base_reactions(superb, q, qd, qdd, "unbalanced"))
    assert 1e-6 < bal.max_force_n / unb.max_force_n < 0.05
    assert 1e-6 < bal.max_moment_nm / unb.max_moment_nm < 0.05


@pytest.mark.parametrize("build", ["balanced", "unbalanced"])
def test_force_equals_minus_total_mass_times_com_acceleration(superb, build, two_input_motion):
    t, q, qd, qdd = two_input_motion(superb, n=4001)
    fx, fy, _ = base_reactions(superb, q, qd, qdd, build)
    com = centre_of_mass(superb, q, build)
    m = balance.moving_mass(superb, build)
    acc = np.gradient(np.gradient(com, t, axis=0), t, axis=0)
    scale = np.abs(fx).max() + np.abs(fy).max()
    np.testing.assert_allclose(fx[5:-5], -m * acc[5:-5, 0], atol=2e-4 * scale)
    np.testing.assert_allclose(fy[5:-5], -m * acc[5:-5, 1], atol=2e-4 * scale)


def test_power_balance_and_energy(superb, two_input_motion):
    t, q, qd, qdd = two_input_motion(superb, n=4001)
    M = mass_matrix(superb, q, "unbalanced")
    T = 0.5 * np.einsum("ni,nij,nj->n", qd, M, qd)
    np.testing.assert_allclose(T, kinetic_energy(superb, q, qd, "unbalanced"), rtol=1e-12)
    tau = inverse_dynamics(superb, q, qd, qdd, "unbalanced", friction=False)
    power = np.sum(tau * qd, axis=-1)
    dT = np.gradient(T, t)
    np.testing.assert_allclose(power[5:-5], dT[5:-5], atol=2e-4 * np.abs(power).max())


def test_mass_matrix_symmetric_positive(superb, two_input_motion):
    _, q, _, _ = two_input_motion(superb, n=50)
    for build in ("balanced", "unbalanced"):
        M = mass_matrix(superb, q, build)
        np.testing.assert_allclose(M, np.swapaxes(M, -1, -2), atol=1e-15)
        assert np.all(np.linalg.eigvalsh(M) > 0)


def test_forward_dynamics_inverts_inverse_dynamics(superb, two_input_motion):
    _, q, qd, qdd = two_input_motion(superb, n=200)
    tau = inverse_dynamics(superb, q, qd, qdd)
    np.testing.assert_allclose(forward_dynamics(superb, q, qd, tau), qdd, atol=1e-9)
    single = forward_dynamics(superb, q[7], qd[7], tau[7])
    assert single.shape == (2,)
    np.testing.assert_allclose(single, qdd[7], atol=1e-9)
    h = bias_torque(superb, q, qd)
    np.testing.assert_allclose(inverse_dynamics(superb, q, qd, 0 * qdd), h, atol=1e-12)


def test_friction_opposes_motion(superb):
    q = q_from_theta(superb, np.radians([45.0, 135.0]))
    qd = np.array([2.0, -1.0])
    with_f = inverse_dynamics(superb, q, qd, np.zeros(2))
    without = inverse_dynamics(superb, q, qd, np.zeros(2), friction=False)
    assert np.all(np.sign(with_f - without) == np.sign(qd))


def _eq30_33(p, dof, q):
    """Printed eq. 30-33 (with their two cancelling sign errors) for four-bar ``dof``."""
    fb = p.four_bars[dof - 1]
    gam = fb.ground_angle
    c = balance.case_ii(p, dof)
    psi1 = four_bar_state(p, q).theta[..., dof - 1] + geometry(p).link_offset[dof - 1]
    if dof == 1:
        g, ps = q[..., 0] - gam, psi1
    else:  # four-bar 2 is written in mirrored angles
        g, ps = np.pi - q[..., 1] - gam, np.pi - psi1
    k12 = fb.l1 * np.sin(-ps + g + gam) / (fb.l2 * np.sin(ps - gam))
    k13 = fb.l1 * np.sin(g) / (fb.l3 * np.sin(ps - gam))
    i_o = (2 * fb.l1 * c.coupler_moment * np.cos(g) * k12 + fb.l1**2 * c.coupler_mass
           + c.inertia_o + c.coupler_inertia_joint * k12**2 + c.link3_inertia_pivot * k13**2)
    return i_o / k13**2


def test_reduced_inertia_matches_printed_eq33(superb):
    th = np.radians([[45.0, 135.0], [30.0, 135.0], [45.0, 150.0], [22.0, 158.0], [68, 112]])
    q = q_from_theta(superb, th)
    red = reduced_inertia(superb, q)
    for dof in (1, 2):
        np.testing.assert_allclose(red[:, dof - 1], _eq30_33(superb, dof, q), rtol=2e-5)
    assert red[0, 0] == pytest.approx(0.13, abs=0.005)  # appendix E: about 0.13 kg m^2


def test_moment_about_another_point(superb, two_input_motion):
    _, q, qd, qdd = two_input_motion(superb, n=100)
    fx, fy, m0 = base_reactions(superb, q, qd, qdd, "unbalanced")
    c = np.array([0.05, -0.2])
    _, _, mc = base_reactions(superb, q, qd, qdd, "unbalanced", point=c)
    np.testing.assert_allclose(mc, m0 - (c[0] * fy - c[1] * fx), atol=1e-12)
    _, _, mref = base_reactions(superb, q, qd, qdd, "unbalanced", point="load_cells")
    _fy_cell, f_lo, f_hi = load_cell_forces(superb, fx, fy, mref)
    np.testing.assert_allclose(f_lo + f_hi, fx, atol=1e-12)
    np.testing.assert_allclose((f_lo - f_hi) * superb.load_cells.x_cell_offset, mref,
                               atol=1e-12)
