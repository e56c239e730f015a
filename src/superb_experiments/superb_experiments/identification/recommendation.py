"""From identified parameters to counter-mass changes: grams at the design position, an angle,
extra inertia, and the reactions predicted after the change.

Force balance of four-bar k (loop closure l1 e(theta + off) + l2 e(psi2) - l3 e(q) = P): the
first moments (complex numbers, each in its own frame) V_theta, V_coupler, V_link3 give a force
that does not depend on q exactly when they are c (l1 e^(i off), l2, -l3) for some complex c.
So a single-actuator move sees only the two complex residuals

    r_coupler = V_coupler - l2 V_theta / (l1 e^(i off)),   r_link3 = V_link3 + l3 V_theta / (...)

(``force_residuals``), which the estimation identifies. A point mass m at the coupler
counter-mass (distance p, angle a) changes V_coupler by m p e^(ia) and V_theta by m l1 e^(i off)
(the mass also rides on link 1's tip), so r_coupler by m (p e^(ia) - l2) and r_link3 by m l3;
one on link 3 changes r_link3 by -m p e^(ia). Setting both residuals to zero is four real
equations in the four unknowns (two masses, two angles), solved exactly. Then the two extra CoM
inertias are the least-squares fit that cancels the predicted moment of the recorded balanced
runs of that DoF. Uncertainties: linear propagation of the estimate's covariance (numerical
Jacobian of the whole solution).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from superb_kinematics.kinematics import geometry
from superb_kinematics.params import ModelParams

from superb_experiments.identification.regressor import (
    N_PARAMS,
    counter_mass_change,
    moment_index,
)

COUNTER_MASSES = ("coupler", "link3")


@dataclass
class CounterMassChange:
    dof: int
    name: str                 # coupler | link3 (as in params/superb.yaml)
    delta_mass_kg: float
    sigma_kg: float
    position_m: float         # design distance from the link's joint
    angle_deg: float          # off the link, counter-clockwise (the side of offset_m)
    sigma_angle_deg: float
    delta_inertia_kgm2: float
    sigma_inertia_kgm2: float


@dataclass
class DofRecommendation:
    dof: int
    changes: list[CounterMassChange]
    force_before_n: float      # predicted peak |F| of the recorded balanced runs, as identified
    moment_before_nm: float
    force_after_n: float       # ... after the change
    moment_after_nm: float
    unbalanced_force_n: float | None   # identified unbalanced build on the same trajectories
    unbalanced_moment_nm: float | None
    notes: list[str] = field(default_factory=list)
    change: np.ndarray | None = None   # (20,) the parameter change of the recommendation

    def reduction(self, after: float, unbalanced: float | None) -> float | None:
        if unbalanced is None or not unbalanced > 0:
            return None
        return float(1.0 - after / unbalanced)


def _complex(theta: np.ndarray, dof: int, group: str) -> complex:
    return complex(theta[moment_index(dof, group, 0)], theta[moment_index(dof, group, 1)])


def force_residuals(params: ModelParams, theta: np.ndarray, dof: int) -> np.ndarray:
    """(Re, Im) of r_coupler and r_link3 (kg m) of four-bar ``dof`` for parameters ``theta``."""
    geo = geometry(params)
    fb = params.four_bars[dof - 1]
    j = fb.l1 * np.exp(1j * geo.link_offset[dof - 1])
    c = _complex(theta, dof, "theta") / j
    r_cp = _complex(theta, dof, "coupler") - fb.l2 * c
    r_cr = _complex(theta, dof, "link3") + fb.l3 * c
    return np.array([r_cp.real, r_cp.imag, r_cr.real, r_cr.imag])


@lru_cache(maxsize=16)
def _force_residual_matrix(params: ModelParams, dof: int) -> np.ndarray:
    out = np.zeros((4, N_PARAMS))
    for i in range(N_PARAMS):
        e = np.zeros(N_PARAMS)
        e[i] = 1.0
        out[:, i] = force_residuals(params, e, dof)
    out.setflags(write=False)
    return out


def force_residual_matrix(params: ModelParams, dof: int) -> np.ndarray:
    """The linear map theta (20,) -> force_residuals (4,)."""
    return _force_residual_matrix(params, dof)


def mass_angle(along: float, across: float) -> tuple[float, float]:
    """A trim given as mass-equivalents along and across the link -> (mass, angle in
    (-pi/2, pi/2]): a negative mass is material removed."""
    mass = float(np.hypot(along, across))
    if along < 0.0 or (along == 0.0 and across < 0.0):
        mass = -mass
    angle = float(np.arctan(across / along)) if along != 0.0 else (np.pi / 2 if mass else 0.0)
    return mass, angle


@lru_cache(maxsize=16)
def _trim_basis(params: ModelParams, dof: int) -> np.ndarray:
    """(2 counter-masses, 4, 20): parameter change per unit of (mass, mass cos a, mass sin a,
    inertia) of a trim; ``counter_mass_change`` is linear in each of them."""
    out = np.zeros((2, 4, N_PARAMS))
    for k, name in enumerate(COUNTER_MASSES):
        at0 = counter_mass_change(params, dof, name, 1.0, 0.0, 0.0)
        at180 = counter_mass_change(params, dof, name, 1.0, np.pi, 0.0)
        at90 = counter_mass_change(params, dof, name, 1.0, np.pi / 2, 0.0)
        per_mass = 0.5 * (at0 + at180)
        out[k] = (per_mass, 0.5 * (at0 - at180), at90 - per_mass,
                  counter_mass_change(params, dof, name, 0.0, 0.0, 1.0))
    return out


def _trim(params: ModelParams, dof: int, x: np.ndarray, inertias: Sequence[float] = (0.0, 0.0)
          ) -> np.ndarray:
    """Parameter change of trims x = (along, across) of the coupler's then of link 3's
    counter-mass (kg: mass times cos / sin of its angle off the link)."""
    basis = _trim_basis(params, dof)
    mc, _ = mass_angle(x[0], x[1])
    ml, _ = mass_angle(x[2], x[3])
    return (np.array([mc, x[0], x[1], inertias[0]]) @ basis[0]
            + np.array([ml, x[2], x[3], inertias[1]]) @ basis[1])


ALL = (True, True)


def solve_masses(params: ModelParams, theta: np.ndarray, dof: int,
                 allowed: Sequence[bool] = ALL) -> np.ndarray:
    """Trims (along, across) of the ``allowed`` counter-masses (coupler, link3) that zero the
    force residuals (least squares when one is held); the others stay zero."""
    return _masses_for(params, dof, force_residuals(params, theta, dof), allowed)[0]


def _masses_for(params: ModelParams, dof: int, r0: np.ndarray, allowed: Sequence[bool] = ALL
                ) -> tuple[np.ndarray, np.ndarray]:
    """Trims for residuals ``r0``, and d trims / d r0 (4, 4) there."""
    free = np.repeat(np.asarray(allowed, dtype=bool), 2)
    # the residuals are linear in (mass, along, across) of each trim: precomputed, the solve
    # costs microseconds per evaluation
    L = force_residual_matrix(params, dof)
    B = np.einsum("rp,kcp->kcr", L, _trim_basis(params, dof))  # (2, 4, 4)
    A0 = np.stack((B[0, 0] + B[0, 1], B[0, 2], B[1, 0] + B[1, 1], B[1, 2]), 1) * free
    x0, *_ = np.linalg.lstsq(A0, -r0, rcond=None)
    def residual(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals after trims x and their Jacobian (4, 4)."""
        f, J = r0.copy(), np.zeros((4, 4))
        for k in (0, 1):
            al, ac = x[2 * k], x[2 * k + 1]
            m, _ = mass_angle(al, ac)
            f += m * B[k, 0] + al * B[k, 1] + ac * B[k, 2]
            h = abs(m)
            dm = np.sign(m) * np.array([al, ac]) / h if h > 0 else np.array([1.0, 0.0])
            J[:, 2 * k:2 * k + 2] = np.outer(B[k, 0], dm) + B[k, 1:3].T
        return f, J * free

    # Gauss-Newton with step halving (the map is smooth away from a zero trim); where no exact
    # solution exists it ends at the least-squares one
    tol = 1e-13  # kg m: far below anything a load cell can see
    x = x0.copy()
    f, J = residual(x)
    for _ in range(50):
        if np.max(np.abs(f)) < tol:
            break
        step = np.linalg.lstsq(J, -f, rcond=None)[0]
        for _half in range(12):
            fn, Jn = residual(x + step)
            if fn @ fn < f @ f:
                break
            step *= 0.5
        else:
            break  # no descent left: the least-squares point
        x = x + step
        gain = f @ f - fn @ fn
        f, J = fn, Jn
        if gain <= 1e-12 * (f @ f):
            break
    return x, -np.linalg.pinv(J)


#: an inertia trim may take at most this fraction of a counter-mass' design CoM inertia away:
#: asking for more means the moment left is not a counter-mass inertia error (it would also
#: make the trimmed counter-mass' inertia negative)
MAX_INERTIA_REMOVED = 0.5


def _inertia_columns(params: ModelParams, dof: int, Y_moment: np.ndarray) -> np.ndarray:
    return np.stack([Y_moment @ _trim(params, dof, np.zeros(4), unit) for unit in
                     ((1.0, 0.0), (0.0, 1.0))], axis=1)


def inertia_lower_bounds(params: ModelParams, dof: int) -> np.ndarray:
    fb = params.four_bars[dof - 1]
    return -MAX_INERTIA_REMOVED * np.array([fb.coupler_cm.inertia, fb.link3_cm.inertia])


def solve_inertias(params: ModelParams, theta: np.ndarray, dof: int, masses: np.ndarray,
                   Y_moment: np.ndarray, allowed: Sequence[bool] = ALL
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Extra CoM inertias (coupler, link3) that best cancel the moment rows ``Y_moment``, each
    at least ``inertia_lower_bounds`` (a counter-mass not ``allowed`` keeps 0); and which of
    them are free (not at a bound)."""
    target = -(Y_moment @ (theta + _trim(params, dof, masses)))
    cols = _inertia_columns(params, dof, Y_moment)
    ok = np.asarray(allowed, dtype=bool)
    lb = np.where(ok, inertia_lower_bounds(params, dof), 0.0)
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for free in ((True, True), (True, False), (False, True), (False, False)):
        f = np.array(free)
        if np.any(f & ~ok):
            continue
        x = lb.copy()
        if f.any():
            rhs = target - cols[:, ~f] @ lb[~f]
            x[f] = np.linalg.lstsq(cols[:, f], rhs, rcond=None)[0]
        if np.any(x < lb - 1e-15):
            continue
        cost = float(np.sum((cols @ x - target) ** 2))
        if best is None or cost < best[0] - 1e-18:
            best = (cost, x, f)
        if f.all():
            break  # the unconstrained solution is feasible
    assert best is not None  # (False, False) is always feasible
    return best[1], best[2]


def solve(params: ModelParams, theta: np.ndarray, dof: int, Y_moment: np.ndarray,
          allowed: Sequence[bool] = ALL) -> np.ndarray:
    """(along_c, across_c, I_c, along_l, across_l, I_l) for balanced parameters ``theta``."""
    x = solve_masses(params, theta, dof, allowed)
    inertia, _ = solve_inertias(params, theta, dof, x, Y_moment, allowed)
    return np.array([x[0], x[1], inertia[0], x[2], x[3], inertia[1]])


def change_vector(params: ModelParams, dof: int, u: np.ndarray) -> np.ndarray:
    """Parameter change (20,) of a solution u of :func:`solve`."""
    return _trim(params, dof, np.array([u[0], u[1], u[3], u[4]]), (u[2], u[5]))


def propagate(params: ModelParams, theta: np.ndarray, cov: np.ndarray, dof: int,
              Y_moment: np.ndarray, allowed: Sequence[bool] = ALL
              ) -> tuple[np.ndarray, np.ndarray]:
    """Solution and its covariance (6, 6) from the parameters' covariance (20, 20).

    The chain rule through what the solution depends on (the four force residuals, then the
    moment rows), so that the directions the runs do not excite (large or undefined variance)
    cannot leak in through numerical noise.
    """
    u0 = solve(params, theta, dof, Y_moment, allowed)
    L = force_residual_matrix(params, dof)
    r0 = L @ theta
    x0 = np.array([u0[0], u0[1], u0[3], u0[4]])
    _, dx_dr = _masses_for(params, dof, r0, allowed)
    h = 1e-7
    Jx = dx_dr @ L                                          # (4, 20)
    T = np.zeros((N_PARAMS, 4))                             # d trim / d x
    for i in range(4):
        e = np.zeros(4)
        e[i] = h
        T[:, i] = (_trim(params, dof, x0 + e) - _trim(params, dof, x0 - e)) / (2 * h)
    cols = _inertia_columns(params, dof, Y_moment)
    _, free = solve_inertias(params, theta, dof, x0, Y_moment, allowed)
    JI = np.zeros((2, N_PARAMS))  # an inertia held at its bound does not move
    if free.any():
        JI[free] = -np.linalg.pinv(cols[:, free]) @ Y_moment @ (np.eye(N_PARAMS) + T @ Jx)
    J = np.stack((Jx[0], Jx[1], JI[0], Jx[2], Jx[3], JI[1]))
    return u0, J @ cov @ J.T


def peaks(Y: np.ndarray, theta: np.ndarray) -> tuple[float, float]:
    """Peak |F| and |Mz| of the reactions Y @ theta (Y: (n, 3, 20))."""
    w = Y @ theta
    return float(np.max(np.hypot(w[:, 0], w[:, 1]))), float(np.max(np.abs(w[:, 2])))


def recommend_dof(params: ModelParams, dof: int, theta_bal: np.ndarray, cov_bal: np.ndarray,
                  Y_runs: Sequence[np.ndarray], theta_unb: np.ndarray | None,
                  allowed: Sequence[bool] = ALL) -> DofRecommendation:
    """Recommendation for four-bar ``dof`` from its balanced runs' regressors ``Y_runs``; only
    the ``allowed`` counter-masses (coupler, link3) change."""
    Ym = np.concatenate([Y[:, 2, :] for Y in Y_runs])
    u, cov_u = propagate(params, theta_bal, cov_bal, dof, Ym, allowed)
    su = np.sqrt(np.clip(np.diag(cov_u), 0.0, None))
    fb = params.four_bars[dof - 1]
    changes = []
    for k, (name, cm) in enumerate((("coupler", fb.coupler_cm), ("link3", fb.link3_cm))):
        i = 3 * k
        mass, angle = mass_angle(u[i], u[i + 1])
        h = max(abs(mass), 1e-12)
        g_mass = np.array([u[i], u[i + 1]]) / h * np.sign(mass or 1.0)
        g_angle = np.array([-u[i + 1], u[i]]) / h**2
        c2 = cov_u[i:i + 2, i:i + 2]
        changes.append(CounterMassChange(
            dof=dof, name=name, delta_mass_kg=mass,
            sigma_kg=float(np.sqrt(max(g_mass @ c2 @ g_mass, 0.0))),
            position_m=float(np.hypot(cm.position, cm.offset)), angle_deg=float(np.degrees(angle)),
            sigma_angle_deg=float(np.degrees(np.sqrt(max(g_angle @ c2 @ g_angle, 0.0)))),
            delta_inertia_kgm2=float(u[i + 2]), sigma_inertia_kgm2=float(su[i + 2])))
    notes = []
    x = np.array([u[0], u[1], u[3], u[4]])
    _, free = solve_inertias(params, theta_bal, dof, x, Ym, allowed)
    for k, name in enumerate(COUNTER_MASSES):
        if not free[k] and allowed[k]:
            notes.append(f"DoF {dof} {name}: the inertia change is held at -"
                         f"{MAX_INERTIA_REMOVED:.0%} of the counter-mass' design inertia; the "
                         "moment asks for more, which is not a counter-mass inertia error")
    after = theta_bal + change_vector(params, dof, u)
    fbf, mbf, faf, maf = 0.0, 0.0, 0.0, 0.0
    fu, mu = (0.0, 0.0) if theta_unb is not None else (None, None)
    for Y in Y_runs:
        f, m = peaks(Y, theta_bal)
        fbf, mbf = max(fbf, f), max(mbf, m)
        f, m = peaks(Y, after)
        faf, maf = max(faf, f), max(maf, m)
        if theta_unb is not None:
            f, m = peaks(Y, theta_unb)
            fu, mu = max(fu, f), max(mu, m)  # type: ignore[type-var]
    return DofRecommendation(dof=dof, changes=changes, force_before_n=fbf, moment_before_nm=mbf,
                             force_after_n=faf, moment_after_nm=maf, unbalanced_force_n=fu,
                             unbalanced_moment_nm=mu, notes=notes,
                             change=change_vector(params, dof, u))


def overlay(recommendations: Sequence[DofRecommendation], campaign: str) -> dict:
    """The recommendation as an as-built overlay (``trim`` section, superb_kinematics.as_built)."""
    trim: dict[str, dict[str, dict[str, float]]] = {}
    for rec in recommendations:
        trim[f"dof{rec.dof}"] = {
            c.name: {"mass_kg": round(c.delta_mass_kg, 7), "angle_deg": round(c.angle_deg, 4),
                     "inertia_kgm2": round(c.delta_inertia_kgm2, 9)} for c in rec.changes}
    return {"name": f"recommended-{campaign}",
            "description": f"counter-mass changes identified from campaign {campaign}",
            "trim": trim}
