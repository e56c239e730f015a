import numpy as np
import pytest
from superb_kinematics.dynamics import base_reactions, inverse_dynamics, shaking
from superb_kinematics.kinematics import forward_kinematics
from superb_kinematics.profiles import (
    G,
    ProfileLimitError,
    ProfileLimits,
    chirp_profile,
    plan_end_effector,
    plan_single_actuator,
)

R = np.radians


def test_appendix_e_21g_move_reductions(superb):
    """Appendix E: psi_1 s-curve from theta = (30, 135) deg at 21 G: 98.4 % moment reduction."""
    tr = plan_single_actuator(superb, 1, R([30, 135]), R([60, 135]), peak_tip_accel_g=21.0,
                              rate_hz=10000.0)
    assert tr.peak_tip_accel_g == pytest.approx(21.0, rel=2e-3)
    assert tr.peak_torque_nm < 131.0
    bal = shaking(*base_reactions(superb, tr.q, tr.qd, tr.qdd, "balanced"))
    unb = shaking(*base_reactions(superb, tr.q, tr.qd, tr.qdd, "unbalanced"))
    moment_red = 1 - bal.max_moment_nm / unb.max_moment_nm
    force_red = 1 - bal.max_force_n / unb.max_force_n
    assert moment_red == pytest.approx(0.984, abs=0.01)
    assert force_red > 0.99


def test_single_actuator_profile_is_consistent(superb):
    tr = plan_single_actuator(superb, 2, R([45, 150]), R([45, 120]), peak_tip_accel_g=1.5,
                              rate_hz=2000.0)
    assert np.all(np.diff(tr.t) > 0) and tr.t[1] == pytest.approx(5e-4)
    np.testing.assert_allclose(tr.theta[0], R([45, 150]), atol=1e-12)
    np.testing.assert_allclose(tr.theta[-1], R([45, 120]), atol=1e-9)
    assert np.all(tr.q[:, 0] == tr.q[0, 0]) and np.all(tr.qd[:, 0] == 0)  # locked actuator
    np.testing.assert_allclose(tr.qd[[0, -1]], 0.0, atol=1e-9)
    fk = forward_kinematics(superb, tr.q, tr.qd, tr.qdd)
    assert np.max(np.hypot(*fk.xy_dd.T)) / G == pytest.approx(tr.peak_tip_accel_g)
    np.testing.assert_allclose(tr.tau_ff, inverse_dynamics(superb, tr.q, tr.qd, tr.qdd))
    np.testing.assert_allclose(np.gradient(tr.q[:, 1], tr.t), tr.qd[:, 1],
                               atol=2e-3 * np.abs(tr.qd).max())


def test_limits_mode_respects_ruckig_limits(superb):
    lim = ProfileLimits(max_velocity=2.0, max_acceleration=40.0, max_jerk=2000.0)
    tr = plan_single_actuator(superb, 1, R([30, 135]), R([60, 135]), limits=lim)
    assert np.abs(tr.qd[:, 0]).max() <= 2.0 + 1e-9
    assert np.abs(tr.qdd[:, 0]).max() <= 40.0 + 1e-9
    assert np.abs(tr.qd[:, 0]).max() == pytest.approx(2.0, rel=1e-3)  # cruise reached


@pytest.mark.parametrize("kwargs, name", [
    (dict(dof=1, start_theta=R([30, 135]), goal_theta=R([75, 135]), peak_tip_accel_g=2.0),
     "workspace"),
    (dict(dof=1, start_theta=R([30, 135]), goal_theta=R([60, 135]), peak_tip_accel_g=40.0),
     "torque"),
    (dict(dof=1, start_theta=R([30, 135]), goal_theta=R([60, 135]), peak_tip_accel_g=2.0,
          limits=ProfileLimits(0.5, 1.0, 100.0)), "velocity"),
    (dict(dof=1, start_theta=R([30, 135]), goal_theta=R([60, 140]), peak_tip_accel_g=2.0),
     "input"),
    (dict(dof=1, start_theta=[np.nan, 1.0], goal_theta=R([60, 135]), peak_tip_accel_g=2.0),
     "input"),
])
def test_refusals_name_the_limit(superb, kwargs, name):
    with pytest.raises(ProfileLimitError) as info:
        plan_single_actuator(superb, **kwargs)
    assert info.value.limit_name == name


def test_end_effector_move_is_straight(superb):
    x0, x1 = np.array([-0.05, -0.40]), np.array([0.06, -0.33])
    tr = plan_end_effector(superb, x0, x1, peak_tip_accel_g=3.0, rate_hz=5000.0)
    u = (x1 - x0) / np.linalg.norm(x1 - x0)
    rel = tr.tip_xy - x0
    np.testing.assert_allclose(rel[:, 0] * u[1] - rel[:, 1] * u[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(tr.tip_xy[-1], x1, atol=1e-9)
    assert tr.peak_tip_accel_g == pytest.approx(3.0, rel=1e-2)


def test_chirp_profile(superb):
    tr = chirp_profile(superb, 1, R([45, 135]), 5.0, 50.0, 1.0, 0.002, 5000.0)
    assert tr.t[-1] == pytest.approx(1.0)
    np.testing.assert_allclose(tr.qd[[0, -1]], 0.0, atol=1e-9)
    np.testing.assert_allclose(tr.q[:, 1], tr.q[0, 1])
    np.testing.assert_allclose(np.gradient(tr.q[:, 0], tr.t), tr.qd[:, 0],
                               atol=5e-3 * np.abs(tr.qd).max())
    np.testing.assert_allclose(np.gradient(tr.qd[:, 0], tr.t), tr.qdd[:, 0],
                               atol=5e-3 * np.abs(tr.qdd).max())
    with pytest.raises(ProfileLimitError) as info:
        chirp_profile(superb, 1, R([45, 135]), 5.0, 50.0, 1.0, 0.5, 5000.0)
    assert info.value.limit_name in ("workspace", "velocity", "torque")
