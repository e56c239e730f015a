"""The base reactions of the Super-B as a linear function of its inertial parameters.

Derived from the model of ``superb_kinematics`` (bodies.py, dynamics.py): every body's CoM is a
sum of terms R(phi_s) v, one per angle source s (theta_k, the coupler angle psi2_k, the crank
angle q_k of each four-bar, or a constant pivot). With the kinematics fixed (lengths, ground
angles, the four-bars' closed form), the wrench on the base is linear in, per DoF k:

- ``theta.mx, theta.my``: first moment (kg m) of everything turning with theta_k (the imaginary
  beam, link 1, the coupler's mass at its joint), in the theta_k frame;
- ``coupler.mx, coupler.my``: first moment of the coupler and its counter-mass about the link-1
  joint, in the coupler frame (x from that joint toward link 3);
- ``link3.mx, link3.my``: first moment of link 3 and its counter-mass about the actuator pivot,
  in the link-3 frame (x toward the coupler joint: the counter-mass sits at negative x);
- ``theta.J, coupler.J, link3.J``: inertia (kg m^2) of those bodies about O, the link-1 joint
  and the pivot (rotor included in link 3); point masses at a joint count as m l^2;

plus the two products ``cim.theta12.alpha, cim.theta12.beta`` (kg m^2) of the bodies that move
with both theta_1 and theta_2 (beams 3, 4, 3*, 4*, payload): sum m v1 . v2 and m v1 x v2.

The coupler's and link 3's cross terms with their joints are not extra parameters: the joint of
every coupler body is the same point (link 1's tip) and that of every link-3 body is the pivot,
so those terms follow from the first moments. A 20-column regressor (``PARAMETERS``) therefore
reproduces ``dynamics.base_reactions`` exactly for any masses, CoMs (along and across the links)
and inertias, and for a link 1 welded at another angle to its beam (theta_m, eq. 24: the beam's
bodies are seen rotated in the nominal theta frame). Kinematic errors (lengths, ground angles)
are not in it. The regressor uses the nominal kinematics only: it never needs the as-built.
"""

from __future__ import annotations

import numpy as np
from superb_kinematics.bodies import CP1, CP2, CR1, CR2, TH1, TH2, body_list
from superb_kinematics.dynamics import load_cell_reference
from superb_kinematics.kinematics import four_bar_state, geometry
from superb_kinematics.params import ModelParams

GROUPS = ("theta", "coupler", "link3")
_LOCAL = ("mx_kgm", "my_kgm")
#: Column names, 9 per DoF then the two theta_1-theta_2 products.
PARAMETERS: tuple[str, ...] = tuple(
    [f"dof{k}.{g}.{c}" for k in (1, 2) for g in GROUPS for c in _LOCAL]
    + [f"dof{k}.{g}.J_kgm2" for k in (1, 2) for g in GROUPS]
    + ["cim.theta12.alpha_kgm2", "cim.theta12.beta_kgm2"])
N_PARAMS = len(PARAMETERS)
_SOURCES = ((TH1, CP1, CR1), (TH2, CP2, CR2))


def index(name: str) -> int:
    """Column of a parameter name (``dof1.coupler.mx_kgm``...)."""
    return PARAMETERS.index(name)


def moment_index(dof: int, group: str, axis: int) -> int:
    """Column of ``dof{dof}.{group}.m{x|y}_kgm`` (axis 0: x, 1: y)."""
    return index(f"dof{dof}.{group}.{_LOCAL[axis]}")


def inertia_index(dof: int, group: str) -> int:
    return index(f"dof{dof}.{group}.J_kgm2")


def _source_column(source: int) -> tuple[int, int, int] | None:
    """(mx column, my column, J column) of an angle source; None for the constant one."""
    for k, srcs in enumerate(_SOURCES):
        if source in srcs:
            g = GROUPS[srcs.index(source)]
            return moment_index(k + 1, g, 0), moment_index(k + 1, g, 1), inertia_index(k + 1, g)
    return None


def parameter_vector(params: ModelParams, build: str = "balanced",
                     frame: ModelParams | None = None) -> np.ndarray:
    """The 20 parameters (``PARAMETERS`` order) of a model parameter set and build.

    ``frame``: express them in the theta frames of another set (the nominal one), which differ
    when link 1 sits at another angle theta_m: theta_k(frame) = theta_k(params) + delta_k.
    """
    theta = np.zeros(N_PARAMS)
    a12, b12 = index("cim.theta12.alpha_kgm2"), index("cim.theta12.beta_kgm2")
    delta = (np.zeros(2) if frame is None
             else geometry(params).link_offset - geometry(frame).link_offset)
    turn = {TH1: -delta[0], TH2: -delta[1]}
    for body in body_list(params, build):
        m = body.mass
        terms = []
        for s, v0 in body.terms:
            v = v0
            if s in turn:
                c, sn = np.cos(turn[s]), np.sin(turn[s])
                v = (c * v0[0] - sn * v0[1], sn * v0[0] + c * v0[1])
            terms.append((s, v))
        for s, v in terms:
            cols = _source_column(s)
            if cols is None:
                continue
            theta[cols[0]] += m * v[0]
            theta[cols[1]] += m * v[1]
            theta[cols[2]] += m * (v[0] ** 2 + v[1] ** 2)
        own = _source_column(body.turns_with)
        assert own is not None
        theta[own[2]] += body.inertia
        by_source = dict(terms)
        if TH1 in by_source and TH2 in by_source:
            v1, v2 = by_source[TH1], by_source[TH2]
            theta[a12] += m * (v1[0] * v2[0] + v1[1] * v2[1])
            theta[b12] += m * (v1[0] * v2[1] - v1[1] * v2[0])
    return theta


def _kinematics(params: ModelParams, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
                ) -> dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(angle, rate, acceleration) of each moving source, each (n,)."""
    fs = four_bar_state(params, q)
    out = {}
    for k, (th, cp, cr) in enumerate(_SOURCES):
        w, a = qd[:, k], qdd[:, k]
        out[th] = (fs.theta[:, k], fs.dtheta[:, k] * w, fs.dtheta[:, k] * a
                   + fs.ddtheta[:, k] * w * w)
        out[cp] = (fs.coupler[:, k], fs.dcoupler[:, k] * w, fs.dcoupler[:, k] * a
                   + fs.ddcoupler[:, k] * w * w)
        out[cr] = (q[:, k], w, a)
    return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]


def regressor(params: ModelParams, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
              point: str | tuple[float, float] | np.ndarray = "load_cells") -> np.ndarray:
    """Y (n, 3, 20): (Fx, Fy, Mz) on the base = Y @ parameters, for the motion q, qd, qdd (n, 2).

    Frames and signs as ``dynamics.base_reactions`` (base frame, moment about ``point``: the
    load-cell reference point of ``params`` or (x, y) in the base frame). ``params`` supplies
    the kinematics only (the nominal set).
    """
    q = np.asarray(q, dtype=float).reshape(-1, 2)
    qd = np.asarray(qd, dtype=float).reshape(-1, 2)
    qdd = np.asarray(qdd, dtype=float).reshape(-1, 2)
    n = q.shape[0]
    kin = _kinematics(params, q, qd, qdd)
    Y = np.zeros((n, 3, N_PARAMS))
    geo = geometry(params)
    for k, (th, cp, cr) in enumerate(_SOURCES):
        for s in (th, cp, cr):
            phi, w, a = kin[s]
            e = np.stack((np.cos(phi), np.sin(phi)), -1)
            ep = np.stack((-np.sin(phi), np.cos(phi)), -1)
            cx, cy, cj = _source_column(s)  # type: ignore[misc]
            # acceleration of R(phi) e_x and R(phi) e_y (unit first moments)
            acc_x = a[:, None] * ep - (w * w)[:, None] * e
            acc_y = -a[:, None] * e - (w * w)[:, None] * ep
            Y[:, 0:2, cx] = acc_x
            Y[:, 0:2, cy] = acc_y
            Y[:, 2, cj] = -a
            if s == cp:  # cross terms with the coupler joint A = R(theta) j (moves with theta)
                j = geo.crank[k] * np.array([np.cos(geo.link_offset[k]),
                                             np.sin(geo.link_offset[k])])
                pt, wt, at = kin[th]
                ct, st = np.cos(pt), np.sin(pt)
                A = np.stack((ct * j[0] - st * j[1], st * j[0] + ct * j[1]), -1)
                Ap = np.stack((-A[:, 1], A[:, 0]), -1)
                A2 = at[:, None] * Ap - (wt * wt)[:, None] * A
                Y[:, 2, cx] -= _cross(A, acc_x) + _cross(e, A2)
                Y[:, 2, cy] -= _cross(A, acc_y) + _cross(ep, A2)
            elif s == cr:  # cross terms with the fixed pivot
                P = np.broadcast_to(geo.pivots[k], (n, 2))
                Y[:, 2, cx] -= _cross(P, acc_x)
                Y[:, 2, cy] -= _cross(P, acc_y)
    # bodies moving with both theta_1 and theta_2
    p1, w1, a1 = kin[TH1]
    p2, w2, a2 = kin[TH2]
    x = p2 - p1
    asum, wdiff = a1 + a2, w1 * w1 - w2 * w2
    Y[:, 2, index("cim.theta12.alpha_kgm2")] = -(asum * np.cos(x) + wdiff * np.sin(x))
    Y[:, 2, index("cim.theta12.beta_kgm2")] = -(-asum * np.sin(x) + wdiff * np.cos(x))
    # frame M -> base frame: the force on the base is +sum m a in the base frame (dynamics.py);
    # moment about the point
    if isinstance(point, str):
        if point not in ("load_cells", "origin"):
            raise ValueError(f"point: expected (x, y), 'origin' or 'load_cells', got {point!r}")
        c = load_cell_reference(params) if point == "load_cells" else np.zeros(2)
    else:
        c = np.asarray(point, dtype=float)
    Y[:, 2, :] -= c[0] * Y[:, 1, :] - c[1] * Y[:, 0, :]
    return Y


def unit_vector_of(dof: int, group: str) -> np.ndarray:
    """Direction, in the group's own frame, from its joint toward a counter-mass on it."""
    if group == "coupler":
        return np.array([1.0, 0.0])
    if group == "link3":
        return np.array([-1.0, 0.0])
    raise ValueError(f"group {group!r} carries no counter-mass")


def counter_mass_change(params: ModelParams, dof: int, name: str, mass: float,
                        angle: float, inertia: float) -> np.ndarray:
    """Parameter change (20,) of a point mass ``mass`` added to counter-mass ``name`` of
    ``dof`` at its design distance, ``angle`` rad off the link (counter-clockwise, the side of
    ``offset_m``), with ``inertia`` of extra CoM inertia."""
    fb = params.four_bars[dof - 1]
    cm = fb.coupler_cm if name == "coupler" else fb.link3_cm
    dist = float(np.hypot(cm.position, cm.offset))
    along = unit_vector_of(dof, name)
    c, s = np.cos(angle), np.sin(angle)
    t = dist * np.array([c * along[0] - s * along[1], s * along[0] + c * along[1]])
    d = np.zeros(N_PARAMS)
    d[moment_index(dof, name, 0)] = mass * t[0]
    d[moment_index(dof, name, 1)] = mass * t[1]
    d[inertia_index(dof, name)] = mass * dist**2 + inertia
    if name == "coupler":  # the mass also sits at the link-1 tip's distance from O
        geo = geometry(params)
        off = geo.link_offset[dof - 1]
        l1 = geo.crank[dof - 1]
        d[moment_index(dof, "theta", 0)] = mass * l1 * np.cos(off)
        d[moment_index(dof, "theta", 1)] = mass * l1 * np.sin(off)
        d[inertia_index(dof, "theta")] = mass * l1**2
    return d
