"""The scalar one-sample forward kinematics equals the vectorised model function."""

import math

import numpy as np
import pytest
from superb_kinematics.kinematics import (
    KinematicsError,
    forward_kinematics,
    geometry,
    q_from_theta,
)
from superb_kinematics.scalar_kinematics import (
    TipSample,
    forward_kinematics_sample,
    sample_geometry,
)
from superb_kinematics.workspace import in_workspace, theta_grid

RTOL = 1e-12


def _scalar(params, q, qd, qdd):
    """The scalar function over rows of (n, 2) arrays, as (n, 12) in TipSample order."""
    geo = sample_geometry(params)
    return np.array([forward_kinematics_sample(geo, *map(float, (a[0], a[1], b[0], b[1],
                                                                 c[0], c[1])))
                     for a, b, c in zip(q, qd, qdd, strict=True)])


def _assert_equal(params, q, qd, qdd):
    """Every output within RTOL of the vectorised one, relative to its quantity's magnitude."""
    fk = forward_kinematics(params, q, qd, qdd)
    got = _scalar(params, q, qd, qdd)
    L = geometry(params).lengths
    thd2 = fk.theta_d**2
    groups = {  # name: (vectorised, columns, scale of the terms summed, per sample)
        "theta": (fk.theta, slice(0, 2), np.abs(fk.theta).max(-1) + 1.0),
        "theta_d": (fk.theta_d, slice(2, 4), np.abs(fk.theta_d).max(-1)),
        "theta_dd": (fk.theta_dd, slice(4, 6), np.abs(fk.theta_dd).max(-1) + thd2.max(-1)),
        "xy": (fk.xy, slice(6, 8), np.full(len(q), L.sum())),
        "xy_d": (fk.xy_d, slice(8, 10), (L * np.abs(fk.theta_d)).sum(-1)),
        "xy_dd": (fk.xy_dd, slice(10, 12), (L * (np.abs(fk.theta_dd) + thd2)).sum(-1)),
    }
    for name, (want, cols, scale) in groups.items():
        err = np.abs(got[:, cols] - want).max(-1)
        bad = err > RTOL * np.maximum(scale, 1e-300)
        assert not bad.any(), (name, q[bad][:3], err[bad][:3], scale[bad][:3])


def _rates(rng, n, params):
    vmax = params.actuators.velocity_limit
    return rng.uniform(-vmax, vmax, (n, 2)), rng.uniform(-5e3, 5e3, (n, 2))


@pytest.mark.parametrize("which", ["superb", "ds4_solved"])
def test_equals_vectorised_inside_the_workspace(which, request):
    params = request.getfixturevalue(which)
    rng = np.random.default_rng(23)
    lim, n = params.limits, 3000
    th = np.stack((rng.uniform(*lim.theta1, n), rng.uniform(*lim.theta2, n)), -1)
    assert in_workspace(params, th).all()
    q = q_from_theta(params, th)
    _assert_equal(params, q, *_rates(rng, n, params))


def test_equals_vectorised_on_the_workspace_edges(superb):
    grid = theta_grid(superb, 41)
    edges = np.concatenate((grid[0], grid[-1], grid[:, 0], grid[:, -1]))  # incl. the corners
    q = q_from_theta(superb, edges)
    rng = np.random.default_rng(5)
    qd, qdd = _rates(rng, len(q), superb)
    _assert_equal(superb, q, qd, qdd)
    _assert_equal(superb, q, np.zeros_like(q), np.zeros_like(q))  # at rest: exact zeros too
    got = _scalar(superb, q, np.zeros_like(q), np.zeros_like(q))
    assert (got[:, 2:6] == 0.0).all() and (got[:, 8:] == 0.0).all()


def test_equals_vectorised_outside_the_workspace(superb):
    """Neither function checks the limits: any finite q gives the same (wrapped) result."""
    rng = np.random.default_rng(7)
    n = 3000
    q = np.concatenate((rng.uniform(-np.pi, np.pi, (n, 2)), rng.uniform(-1e3, 1e3, (n, 2))))
    assert not in_workspace(superb, forward_kinematics(superb, q).theta).all()
    _assert_equal(superb, q, *_rates(rng, len(q), superb))


def test_equals_vectorised_across_the_theta_wrap(superb):
    """theta is wrapped into (theta_ref - pi, theta_ref + pi]: both sides of the seam agree."""
    ref = geometry(superb).theta_ref
    seam = []
    for d in (-1e-9, 1e-9, -1e-6, 1e-6):
        seam += [ref + np.array([np.pi + d, 0.0]), ref + np.array([0.0, np.pi + d]),
                 ref + np.pi + d]
    q = q_from_theta(superb, np.array(seam))
    rng = np.random.default_rng(11)
    _assert_equal(superb, q, *_rates(rng, len(q), superb))
    theta = _scalar(superb, q, np.zeros_like(q), np.zeros_like(q))[:, :2]
    assert ((theta > ref - np.pi) & (theta <= ref + np.pi)).all()
    assert (np.abs(theta - ref).max(-1) > np.pi - 2e-6).all()  # the poses are on the seam


def test_both_dofs_and_defaults(superb):
    """Each argument reaches its own DoF; rates default to zero."""
    geo = sample_geometry(superb)
    q = q_from_theta(superb, np.radians([40.0, 140.0]))
    rest = forward_kinematics_sample(geo, *q)
    assert isinstance(rest, TipSample) and rest.vx == rest.ax == rest.theta2_dd == 0.0
    only1 = forward_kinematics_sample(geo, q[0], q[1], 2.0, 0.0, 30.0, 0.0)
    only2 = forward_kinematics_sample(geo, q[0], q[1], 0.0, 2.0, 0.0, 30.0)
    assert only1.theta1_d != 0.0 and only1.theta2_d == 0.0 and only1.theta2_dd == 0.0
    assert only2.theta2_d != 0.0 and only2.theta1_d == 0.0 and only2.theta1_dd == 0.0
    assert sample_geometry(superb) is geo


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("slot", range(6))
def test_non_finite_input_raises(superb, bad, slot):
    """The vectorised function returns NaN for a non-finite input; the scalar one raises."""
    args = [*q_from_theta(superb, np.radians([45.0, 135.0])), 1.0, -1.0, 10.0, -10.0]
    args[slot] = bad
    with np.errstate(invalid="ignore"):
        fk = forward_kinematics(superb, np.array(args[0:2]), np.array(args[2:4]),
                                np.array(args[4:6]))
    assert not np.isfinite(np.concatenate((fk.xy_d, fk.xy_dd))).all()
    with pytest.raises(KinematicsError, match="finite"):
        forward_kinematics_sample(sample_geometry(superb), *args)
