"""The simulated plant: determinism, dynamics against the model, lock, listeners, encoder."""

import numpy as np
import pytest
from superb_drivers.drive.units import COUNTS_PER_RAD
from superb_drivers.sim.plant import ModelDynamics, ModelTermsGrid, make_plant
from superb_kinematics.dynamics import forward_dynamics


def test_deterministic_and_matches_forward_dynamics():
    a, b = make_plant(), make_plant()
    for plant in (a, b):
        plant.step(lambda t: (2.0, -1.0), 0.001)
    assert np.array_equal(a.state().q, b.state().q)
    # from rest, one 0.1 ms sub-step: qdd = M^-1 (tau - friction(0)); exact model terms
    p = make_plant(model_grid=None)
    s0 = p.state()
    p.step(lambda t: (2.0, -1.0), 1e-4)
    expected = forward_dynamics(p.dynamics.params, s0.q, s0.qd, np.array([2.0, -1.0]))
    assert np.allclose(p.state().qdd, expected, rtol=1e-9)


def test_at_rest_without_torque_and_unbalanced_differs():
    p = make_plant()
    q0 = p.state().q
    p.step(lambda t: (0.0, 0.0), 0.05)
    assert np.allclose(p.state().q, q0)
    bal, unb = make_plant(build="balanced"), make_plant(build="unbalanced")
    for plant in (bal, unb):
        plant.step(lambda t: (0.0, 5.0), 0.01)
    assert unb.state().q[1] != pytest.approx(bal.state().q[1], abs=1e-6)


def test_lock_holds_and_forced_motion_moves_it():
    p = make_plant()
    p.set_locked(0, True)
    q0 = p.position(0)
    p.step(lambda t: (20.0, 3.0), 0.02)
    assert p.position(0) == q0 and p.velocity(0) == 0.0
    assert p.velocity(1) > 0
    p.force_motion(0, 0.01, 0.02)
    p.step(lambda t: (0.0, 0.0), 0.03)
    assert p.position(0) == pytest.approx(q0 + 0.01, abs=1e-9)
    with pytest.raises(ValueError):
        p.force_motion(1, 0.01)  # not locked


def test_step_listener_gets_every_substep():
    p = make_plant()
    seen = []
    p.add_step_listener(lambda t, q, qd, qdd: seen.append((t, q.copy(), qdd.copy())))
    p.step(lambda t: (1.0, 1.0), 0.001)
    assert len(seen) == 10
    assert np.allclose(np.diff([s[0] for s in seen]), 1e-4)
    assert seen[-1][0] == pytest.approx(p.t)


def test_encoder_is_quantised():
    p = make_plant(q0=(0.1, -3.0))
    assert p.encoder_counts(0) == round(0.1 * COUNTS_PER_RAD)
    assert abs(p.encoder_counts(0) / COUNTS_PER_RAD - 0.1) <= 0.5 / COUNTS_PER_RAD


def test_set_build_swaps_the_dynamics_like_a_fresh_plant_of_that_build():
    swapped, fresh = make_plant(build="balanced"), make_plant(build="unbalanced")
    swapped.set_build("unbalanced")
    for plant in (swapped, fresh):
        plant.step(lambda t: (3.0, -2.0), 0.01)
    assert swapped.dynamics.build == "unbalanced"
    assert np.array_equal(swapped.state().q, fresh.state().q)
    with pytest.raises(ValueError):
        swapped.set_build("half")


@pytest.mark.parametrize("build", ["balanced", "unbalanced"])
def test_model_terms_grid_interpolates_the_model(build):
    p = make_plant(build=build)
    dyn = ModelDynamics(p.dynamics.params, build)
    grid = ModelTermsGrid(dyn)
    rng = np.random.default_rng(7)
    q0 = p.state().q
    qs = q0 + rng.uniform(-0.4, 0.4, (100, 2))
    exact = dyn.model_terms_at(qs)
    approx = np.array([grid(*q) for q in qs])
    assert np.abs(approx[:, :4] - exact[:, :4]).max() < 1e-4 * np.abs(exact[:, :4]).max()
    assert np.abs(approx[:, 4:] - exact[:, 4:]).max() < 1e-3 * np.abs(exact[:, 4:]).max()
    # on a grid node it is the model itself
    node = np.array([[40 * grid.spacing, 500 * grid.spacing]])
    assert np.allclose(grid(*node[0]), dyn.model_terms_at(node)[0], rtol=1e-12, atol=1e-15)


def test_grid_plant_moves_like_the_exact_plant():
    exact, fast = make_plant(model_grid=None), make_plant()
    for plant in (exact, fast):
        for _ in range(100):  # 0.2 s of a stiff push on both actuators
            plant.step(lambda t: (30.0, -20.0), 0.002)
    travel = np.abs(exact.state().q - make_plant().state().q)
    assert travel.min() > 0.05  # it did move across many grid cells
    assert np.allclose(fast.state().q, exact.state().q, rtol=0, atol=1e-5 * travel.max())
