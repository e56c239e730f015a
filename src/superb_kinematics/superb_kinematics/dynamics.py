"""Planar rigid-body dynamics of the Super-B, vectorized over samples.

Method: every body CoM is a sum of rotating terms (bodies.py) whose first and second derivatives
with respect to the actuator angles are exact. From them:

- mass matrix  M(q) = sum_b m_b J_b^T J_b + I_b w_b^T w_b  (+ rotor), i.e. kinetic energy
  T = 1/2 qd^T M qd; the reduced inertia at actuator k is M_kk;
- actuator torques by the principle of virtual power (Kane/d'Alembert):
  tau = M(q) qdd + h(q, qd) + friction(qd), h holding the centripetal/Coriolis terms;
- reactions ON THE BASE (the wrench the mechanism, rotors included, exerts on the fixed frame
  through its bearings and motor stators): F = -sum m a, M_c = -sum (I alpha + (r - c) x m a).

Gravity is not modelled (the mechanism moves in a horizontal plane). Forces and points are in
the base frame of eq. 25; Mz is counter-clockwise positive (same in both frames).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from superb_kinematics.balance import check_build
from superb_kinematics.bodies import CONST, N_SOURCES, SOURCE_DOF, BodyTable, body_table
from superb_kinematics.kinematics import four_bar_state, geometry
from superb_kinematics.params import ModelParams

Point = tuple[float, float] | np.ndarray | str


@dataclass(frozen=True, eq=False)
class _Selectors:
    """Mass-weighted products of term vectors, aggregated per ordered pair of angle sources.

    For terms t, u of one body with sources s, r: alpha = m v_t . v_u, beta = m v_t x v_u. Then
    U_t . U_u = cos(x) alpha - sin(x) beta and U_t x U_u = cos(x) beta + sin(x) alpha with
    x = phi_r - phi_s, which is all the mass matrix, the bias torques and the moment need.
    """

    table: BodyTable
    src_s: np.ndarray        # (P,) first source of each pair
    src_r: np.ndarray        # (P,) second source (never the constant one)
    alpha: np.ndarray        # (P,)
    beta: np.ndarray         # (P,)
    w_mass: np.ndarray       # (P, 4) weight of d_s d_r C1 in M[k, l] (flattened k*2+l)
    w_tau: np.ndarray        # (P, 2) weight of pair p in tau[k] (dof of s)
    src_dof_inertia: np.ndarray  # (S, 2) I_s for the DoF of source s
    term_dof: np.ndarray     # (T,) dof of each term (constant terms -> 0, masked by d = 0)


@lru_cache(maxsize=64)
def _selectors(params: ModelParams, build: str) -> _Selectors:
    tab = body_table(params, check_build(build))
    tdof = SOURCE_DOF[tab.term_source]
    alpha = np.zeros((N_SOURCES, N_SOURCES))
    beta = np.zeros((N_SOURCES, N_SOURCES))
    for t, u, w in zip(tab.pair_t, tab.pair_u, tab.pair_w, strict=True):
        vt, vu = tab.term_vec[t], tab.term_vec[u]
        s, r = tab.term_source[t], tab.term_source[u]
        alpha[s, r] += w * (vt[0] * vu[0] + vt[1] * vu[1])
        beta[s, r] += w * (vt[0] * vu[1] - vt[1] * vu[0])
    pairs = [(s, r) for s in range(N_SOURCES) for r in range(N_SOURCES)
             if r != CONST and (alpha[s, r] != 0.0 or beta[s, r] != 0.0)]
    ss = np.array([p[0] for p in pairs], dtype=int)
    rr = np.array([p[1] for p in pairs], dtype=int)
    w_mass = np.zeros((len(pairs), 4))
    w_tau = np.zeros((len(pairs), 2))
    for i, (s, r) in enumerate(pairs):
        ks, kr = SOURCE_DOF[s], SOURCE_DOF[r]
        if ks >= 0:
            w_mass[i, 2 * ks + kr] = 1.0
            w_tau[i, ks] = 1.0
    sdi = np.zeros((N_SOURCES, 2))
    for s in range(N_SOURCES):
        if SOURCE_DOF[s] >= 0:
            sdi[s, SOURCE_DOF[s]] = tab.source_inertia[s]
    return _Selectors(tab, ss, rr, alpha[ss, rr], beta[ss, rr], w_mass, w_tau, sdi,
                      np.maximum(tdof, 0))


def _pair_products(sel: _Selectors, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """C1 = sum m U_t . U_u and C2 = sum m U_t x U_u per source pair, each (N, P)."""
    x = phi[:, sel.src_r] - phi[:, sel.src_s]
    c, s = np.cos(x), np.sin(x)
    return c * sel.alpha - s * sel.beta, c * sel.beta + s * sel.alpha


def _sources(params: ModelParams, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Angle, d/dq and d2/dq2 of the 7 angle sources, each (N, 7)."""
    fs = four_bar_state(params, q)
    n = q.shape[0]
    one, zero = np.ones(n), np.zeros(n)
    phi = np.stack((fs.theta[:, 0], fs.coupler[:, 0], q[:, 0],
                    fs.theta[:, 1], fs.coupler[:, 1], q[:, 1], zero), axis=-1)
    d = np.stack((fs.dtheta[:, 0], fs.dcoupler[:, 0], one,
                  fs.dtheta[:, 1], fs.dcoupler[:, 1], one, zero), axis=-1)
    dd = np.stack((fs.ddtheta[:, 0], fs.ddcoupler[:, 0], zero,
                   fs.ddtheta[:, 1], fs.ddcoupler[:, 1], zero, zero), axis=-1)
    return phi, d, dd


def _flat(x: np.ndarray) -> tuple[np.ndarray, tuple[int, ...]]:
    x = np.asarray(x, dtype=float)
    if x.shape[-1] != 2:
        raise ValueError(f"expected an array of shape (..., 2), got {x.shape}")
    return x.reshape(-1, 2), x.shape[:-1]


def _src_rates(qd: np.ndarray) -> np.ndarray:
    """Actuator rate driving each source (N, 7); zero for the constant source."""
    out = qd[:, np.clip(SOURCE_DOF, 0, 1)]
    out[:, CONST] = 0.0
    return out


def _terms(sel: _Selectors, phi: np.ndarray, d: np.ndarray,
           dd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Term vectors U (N,T,2), dU/dq_k D (N,T,2) and the q_k^2 part DD (N,T,2)."""
    tab = sel.table
    src = tab.term_source
    c, s = np.cos(phi[:, src]), np.sin(phi[:, src])
    vx, vy = tab.term_vec[:, 0], tab.term_vec[:, 1]
    ux = c * vx - s * vy
    uy = s * vx + c * vy
    ds, dds = d[:, src], dd[:, src]
    dx, dy = -ds * uy, ds * ux
    ddx = -dds * uy - ds * ds * ux
    ddy = dds * ux - ds * ds * uy
    return (np.stack((ux, uy), -1), np.stack((dx, dy), -1), np.stack((ddx, ddy), -1))


def _mass_and_bias(params: ModelParams, q: np.ndarray, qd: np.ndarray | None,
                   build: str) -> tuple[np.ndarray, np.ndarray]:
    sel = _selectors(params, build)
    phi, d, dd = _sources(params, q)
    c1, c2 = _pair_products(sel, phi)
    ds, dr = d[:, sel.src_s], d[:, sel.src_r]
    M = ((ds * dr * c1) @ sel.w_mass).reshape(-1, 2, 2)
    rot = (d * d) @ sel.src_dof_inertia
    M[:, 0, 0] += rot[:, 0]
    M[:, 1, 1] += rot[:, 1]
    if qd is None:
        return M, np.zeros_like(q)
    rs = _src_rates(qd)
    rate = d * rs
    acc0 = dd * rs * rs
    bias = (ds * (acc0[:, sel.src_r] * c1 - rate[:, sel.src_r] ** 2 * c2)) @ sel.w_tau
    bias += (d * acc0) @ sel.src_dof_inertia
    return M, bias


def mass_matrix(params: ModelParams, q: np.ndarray, build: str = "balanced") -> np.ndarray:
    """Mass matrix (..., 2, 2) in kg m^2 at actuator angles q, rotor inertia included."""
    qf, lead = _flat(q)
    M, _ = _mass_and_bias(params, qf, None, build)
    return M.reshape((*lead, 2, 2))


def reduced_inertia(params: ModelParams, q: np.ndarray, build: str = "balanced") -> np.ndarray:
    """Inertia seen by each actuator alone (..., 2) = 2 T / qd_k^2 with the other one locked."""
    M = mass_matrix(params, q, build)
    return np.stack((M[..., 0, 0], M[..., 1, 1]), axis=-1)


def kinetic_energy(params: ModelParams, q: np.ndarray, qd: np.ndarray,
                   build: str = "balanced") -> np.ndarray:
    """Kinetic energy (...) in J, summed body by body (independent of the mass matrix code)."""
    qf, lead = _flat(q)
    qdf, _ = _flat(qd)
    sel = _selectors(params, build)
    tab = sel.table
    phi, d, dd = _sources(params, qf)
    _, D, _ = _terms(sel, phi, d, dd)
    v_terms = D * qdf[:, sel.term_dof][:, :, None]
    T = np.zeros(qf.shape[0])
    owner = np.repeat(np.arange(len(tab.bodies)), [len(b.terms) for b in tab.bodies])
    rates = d * _src_rates(qdf)
    for i, body in enumerate(tab.bodies):
        v = v_terms[:, owner == i].sum(axis=1)
        T += 0.5 * body.mass * np.einsum("nc,nc->n", v, v)
        T += 0.5 * body.inertia * rates[:, body.turns_with] ** 2
    return T.reshape(lead)


def friction_torque(params: ModelParams, qd: np.ndarray) -> np.ndarray:
    """Joint friction (..., 2): viscous * qd + coulomb * tanh(qd / smoothing)."""
    f = params.friction
    qd = np.asarray(qd, dtype=float)
    return f.viscous * qd + f.coulomb * np.tanh(qd / f.smoothing)


def bias_torque(params: ModelParams, q: np.ndarray, qd: np.ndarray, build: str = "balanced",
                friction: bool = True) -> np.ndarray:
    """h(q, qd) (..., 2): torque needed at qdd = 0 (centripetal/Coriolis, plus friction)."""
    qf, lead = _flat(q)
    qdf, _ = _flat(qd)
    _, h = _mass_and_bias(params, qf, qdf, build)
    if friction:
        h = h + friction_torque(params, qdf)
    return h.reshape((*lead, 2))


def inverse_dynamics(params: ModelParams, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                     build: str = "balanced", friction: bool = True) -> np.ndarray:
    """Actuator torques (..., 2) in Nm for the motion q, qd, qdd (rad, rad/s, rad/s^2)."""
    qf, lead = _flat(q)
    qdf, _ = _flat(qd)
    qddf, _ = _flat(qdd)
    M, h = _mass_and_bias(params, qf, qdf, build)
    tau = np.einsum("nkl,nl->nk", M, qddf) + h
    if friction:
        tau = tau + friction_torque(params, qdf)
    return tau.reshape((*lead, 2))


def forward_dynamics(params: ModelParams, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                     build: str = "balanced", friction: bool = True) -> np.ndarray:
    """Actuator accelerations qdd = M^-1 (tau - h(q, qd)) (..., 2) for applied torques tau."""
    qf, lead = _flat(q)
    qdf, _ = _flat(qd)
    tauf, _ = _flat(tau)
    M, h = _mass_and_bias(params, qf, qdf, build)
    if friction:
        h = h + friction_torque(params, qdf)
    r = tauf - h
    a, b, c, e = M[:, 0, 0], M[:, 0, 1], M[:, 1, 0], M[:, 1, 1]
    det = a * e - b * c
    qdd = np.stack(((e * r[:, 0] - b * r[:, 1]) / det, (-c * r[:, 0] + a * r[:, 1]) / det), -1)
    return qdd.reshape((*lead, 2))


def centre_of_mass(params: ModelParams, q: np.ndarray, build: str = "balanced") -> np.ndarray:
    """Centre of mass of all moving bodies (..., 2), base frame (eq. 25)."""
    qf, lead = _flat(q)
    tab = body_table(params, check_build(build))
    phi, _, _ = _sources(params, qf)
    c, s = np.cos(phi), np.sin(phi)
    vx, vy = tab.source_moment[:, 0], tab.source_moment[:, 1]
    mx = np.sum(c * vx - s * vy, axis=-1)
    my = np.sum(s * vx + c * vy, axis=-1)
    com = -np.stack((mx, my), -1) / tab.total_mass  # minus: frame M -> base frame
    return com.reshape((*lead, 2))


def load_cell_reference(params: ModelParams) -> np.ndarray:
    """Load-cell reference point (base frame): the configured one or the balanced CoM."""
    ref = params.load_cells.reference_point
    if ref is not None:
        return np.asarray(ref, dtype=float)
    geo = geometry(params)
    return centre_of_mass(params, geo.q_ref, "balanced")


def _point(params: ModelParams, point: Point) -> np.ndarray:
    if isinstance(point, str):
        if point == "origin":
            return np.zeros(2)
        if point in ("load_cells", "load_cell", "reference"):
            return load_cell_reference(params)
        raise ValueError(f"point: expected (x, y), 'origin' or 'load_cells', got {point!r}")
    p = np.asarray(point, dtype=float)
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise ValueError(f"point: expected two finite numbers, got {point!r}")
    return p


def base_reactions(params: ModelParams, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                   build: str = "balanced", point: Point = (0.0, 0.0)
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Force (Fx, Fy) [N] and moment Mz [Nm] about ``point`` exerted by the mechanism ON the base.

    Base frame of eq. 25; ``point`` is (x, y) in that frame, "origin" or "load_cells".
    """
    qf, lead = _flat(q)
    qdf, _ = _flat(qd)
    qddf, _ = _flat(qdd)
    sel = _selectors(params, build)
    tab = sel.table
    phi, d, dd = _sources(params, qf)
    rs, accs = _src_rates(qdf), _src_rates(qddf)
    rate = d * rs                      # angular velocity of each source
    acc = d * accs + dd * rs * rs      # angular acceleration of each source
    # Force from the aggregated first moments: sum m a = sum_s (acc J - rate^2) R(phi_s) V_s
    c, s = np.cos(phi), np.sin(phi)
    vx, vy = tab.source_moment[:, 0], tab.source_moment[:, 1]
    rx, ry = c * vx - s * vy, s * vx + c * vy
    max_ = np.sum(-acc * ry - rate * rate * rx, axis=-1)
    may = np.sum(acc * rx - rate * rate * ry, axis=-1)
    # Moment about O: sum over bodies of m r x a (source-pair products) plus I alpha.
    c1, c2 = _pair_products(sel, phi)
    rxa = np.sum(acc[:, sel.src_r] * c1 - rate[:, sel.src_r] ** 2 * c2, axis=-1)
    i_alpha = acc @ tab.source_inertia
    mz_o = -(rxa + i_alpha)
    # frame M -> base frame: rotate by 180 deg (force flips sign, moment unchanged)
    fx, fy = max_, may  # on the base in M: -sum m a; rotated into the base frame: +sum m a
    cpt = _point(params, point)
    mz = mz_o - (cpt[0] * fy - cpt[1] * fx)
    return fx.reshape(lead), fy.reshape(lead), mz.reshape(lead)


@dataclass(frozen=True)
class Shaking:
    """Shaking force max sqrt(Fx^2 + Fy^2) [N] and shaking moment max |Mz| [Nm] of a run."""

    max_force_n: float
    max_moment_nm: float


def shaking(fx: np.ndarray, fy: np.ndarray, mz: np.ndarray) -> Shaking:
    return Shaking(float(np.max(np.hypot(fx, fy))), float(np.max(np.abs(mz))))


def load_cell_forces(params: ModelParams, fx: np.ndarray, fy: np.ndarray,
                     mz_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split a base wrench (moment about the reference point) into the three cell readings.

    Returns (f_y, f_x_low, f_x_high): the x cells sit at y_ref -/+ x_cell_offset, so that
    f_x_low + f_x_high = Fx and (f_x_low - f_x_high) * offset = Mz.
    """
    d = params.load_cells.x_cell_offset
    fx = np.asarray(fx, dtype=float)
    mz_ref = np.asarray(mz_ref, dtype=float)
    return np.asarray(fy, dtype=float), 0.5 * (fx + mz_ref / d), 0.5 * (fx - mz_ref / d)
