"""Shared fixtures: parameter sets are loaded once per test session."""

import numpy as np
import pytest
from superb_kinematics.balance import solve_counter_masses
from superb_kinematics.params import load_params


@pytest.fixture(scope="session")
def superb():
    return load_params("superb")


@pytest.fixture(scope="session")
def superb_printed():
    return load_params("superb", counter_mass_reading="printed")


@pytest.fixture(scope="session")
def ds4_solved():
    return solve_counter_masses(load_params("ds4"))


def _two_input_motion(params, n=1500, seed=0):
    """An arbitrary smooth motion of both actuators about the workspace centre (exact rates)."""
    from superb_kinematics.kinematics import q_from_theta

    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n)
    qc = q_from_theta(params, np.radians([45.0, 135.0]))
    q, qd, qdd = (np.repeat(qc[None], n, 0), np.zeros((n, 2)), np.zeros((n, 2)))
    for k in range(2):
        for _ in range(3):
            a, f, ph = rng.uniform(0.02, 0.08), rng.uniform(0.5, 4.0), rng.uniform(0, 6.28)
            w = 2 * np.pi * f
            q[:, k] += a * np.sin(w * t + ph)
            qd[:, k] += a * w * np.cos(w * t + ph)
            qdd[:, k] -= a * w * w * np.sin(w * t + ph)
    return t, q, qd, qdd


@pytest.fixture(scope="session")
def two_input_motion():
    """Factory fixture: two_input_motion(params, n=..., seed=...) -> (t, q, qd, qdd)."""
    return _two_input_motion
