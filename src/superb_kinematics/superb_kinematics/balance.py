"""Balance conditions of the Super-B: eq. 1 (CIM), the imaginary beams, Case II four-bars.

Everything here is a closed-form function of the parameters (no time integration). Conventions
(docs/model.md): beam i lies along e(theta_i); counter beams along e(theta_i + offset_i); the
inverted four-bar of DoF k has link 1 pointing opposite to the imaginary beam's CoM.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from superb_kinematics.params import Beam, CounterMass, ModelParams, with_counter_masses

BUILDS = ("balanced", "unbalanced")


def check_build(build: str) -> str:
    if build not in BUILDS:
        raise ValueError(f"build: expected one of {BUILDS}, got {build!r}")
    return build


def _rot(angle: float, v: tuple[float, float]) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def dof_first_moment(params: ModelParams, dof: int, build: str = "balanced") -> np.ndarray:
    """First moment (kg m) of the CIM bodies moving with theta_dof, in the theta_dof frame.

    This is m_j p_j of the imaginary beam (eq. 3-6), payload included. The unbalanced build
    has no beams 3*/4*.
    """
    check_build(build)
    b = params.beams
    pay = params.payload
    o1, o2 = params.counter_angle_offsets
    with_star = build == "balanced"
    if dof == 1:
        s = np.array([b["beam_1"].mass * b["beam_1"].p
                      + (b["beam_3"].mass + pay.mass) * b["beam_1"].length
                      + b["beam_4"].mass * b["beam_4"].p,
                      b["beam_1"].mass * b["beam_1"].q + b["beam_4"].mass * b["beam_4"].q])
        s += _rot(o1, (b["beam_1s"].mass * b["beam_1s"].p, b["beam_1s"].mass * b["beam_1s"].q))
        if with_star:
            s += _rot(o1, (b["beam_3s"].mass * b["beam_1s"].length
                           + b["beam_4s"].mass * b["beam_4s"].p,
                           b["beam_4s"].mass * b["beam_4s"].q))
        return s
    if dof == 2:
        s = np.array([b["beam_2"].mass * b["beam_2"].p
                      + b["beam_4"].mass * b["beam_2"].length
                      + b["beam_3"].mass * b["beam_3"].p + pay.mass * pay.p,
                      b["beam_2"].mass * b["beam_2"].q + b["beam_3"].mass * b["beam_3"].q])
        s += _rot(o2, (b["beam_2s"].mass * b["beam_2s"].p, b["beam_2s"].mass * b["beam_2s"].q))
        if with_star:
            s += _rot(o2, (b["beam_4s"].mass * b["beam_2s"].length
                           + b["beam_3s"].mass * b["beam_3s"].p,
                           b["beam_3s"].mass * b["beam_3s"].q))
        return s
    raise ValueError(f"dof: expected 1 or 2, got {dof!r}")


def theta_m(params: ModelParams) -> tuple[float, float]:
    """Eq. 24: angle between each imaginary beam's CoM and its parallelogram link (rad).

    Signed as printed: theta_m1 = atan(S*/S) > 0 with the CoM at theta1 - theta_m1, and
    theta_m2 = -atan(S*/S) < 0 with the CoM at theta2 - theta_m2.
    """
    s1 = dof_first_moment(params, 1)
    s2 = dof_first_moment(params, 2)
    return -math.atan2(s1[1], s1[0]), -math.atan2(s2[1], s2[0])


@dataclass(frozen=True)
class Eq1:
    """Both sides of eq. 1 (kg m^2), payload included on the parallelogram side."""

    parallelogram: float
    counter_parallelogram: float

    @property
    def residual(self) -> float:
        return self.parallelogram - self.counter_parallelogram

    @property
    def relative_residual(self) -> float:
        return self.residual / self.parallelogram


def eq1_sides(params: ModelParams, include_payload: bool = True) -> Eq1:
    """L1 m3 p3 + L2 m4 p4 (parallelogram) and L1* m3* p3* + L2* m4* p4* (counter)."""
    b = params.beams
    m3p3 = b["beam_3"].mass * b["beam_3"].p
    if include_payload:
        m3p3 += params.payload.mass * params.payload.p
    left = b["beam_1"].length * m3p3 + b["beam_2"].length * b["beam_4"].mass * b["beam_4"].p
    right = (b["beam_1s"].length * b["beam_3s"].mass * b["beam_3s"].p
             + b["beam_2s"].length * b["beam_4s"].mass * b["beam_4s"].p)
    return Eq1(parallelogram=left, counter_parallelogram=right)


def eq1_q_residual(params: ModelParams) -> float:
    """Chapter 3 eq. 12 (the sin term, CoM offsets q): zero when all q are zero."""
    b = params.beams
    return (-b["beam_1"].length * b["beam_3"].mass * b["beam_3"].q
            - b["beam_2"].length * b["beam_4"].mass * b["beam_4"].q
            + b["beam_1s"].length * b["beam_3s"].mass * b["beam_3s"].q
            + b["beam_2s"].length * b["beam_4s"].mass * b["beam_4s"].q)


def cim_inertia_about_origin(params: ModelParams, theta: np.ndarray,
                             build: str = "balanced") -> np.ndarray:
    """Inertia about O of all CIM bodies (payload included) at parallelogram angles theta.

    This is the inertia for a rigid rotation of the whole CIM (theta1, theta2 turning together);
    eq. 1 makes it constant. ``theta`` (..., 2) rad -> (...) kg m^2.
    """
    check_build(build)
    theta = np.asarray(theta, dtype=float)
    d = theta[..., 0] - theta[..., 1]
    b = params.beams
    o1, o2 = params.counter_angle_offsets
    pay = params.payload

    def rod(beam: Beam) -> float:
        return beam.inertia + beam.mass * (beam.p**2 + beam.q**2)

    const = (rod(b["beam_1"]) + rod(b["beam_2"]) + rod(b["beam_1s"]) + rod(b["beam_2s"])
             + b["beam_3"].inertia + b["beam_4"].inertia + pay.inertia)
    # beam 3 at L1 e1 + (p3, q3) in e2 frame; beam 4 at L2 e2 + (p4, q4) in e1 frame; payload.
    L1, L2 = b["beam_1"].length, b["beam_2"].length
    total = const + _offset_sq(b["beam_3"].mass, L1, b["beam_3"].p, b["beam_3"].q, -d)
    total = total + _offset_sq(b["beam_4"].mass, L2, b["beam_4"].p, b["beam_4"].q, d)
    total = total + _offset_sq(pay.mass, L1, pay.p, 0.0, -d)
    if build == "balanced":
        L1s, L2s = b["beam_1s"].length, b["beam_2s"].length
        ds = d + o1 - o2
        total = total + b["beam_3s"].inertia + b["beam_4s"].inertia
        total = total + _offset_sq(b["beam_3s"].mass, L1s, b["beam_3s"].p, b["beam_3s"].q, -ds)
        total = total + _offset_sq(b["beam_4s"].mass, L2s, b["beam_4s"].p, b["beam_4s"].q, ds)
    return total


def _offset_sq(m: float, L: float, p: float, q: float, rel: np.ndarray) -> np.ndarray:
    """m |L e(a) + R(b)(p, q)|^2 with rel = b - a."""
    return m * (L**2 + p**2 + q**2 + 2.0 * L * (p * np.cos(rel) - q * np.sin(rel)))


def cim_dof_inertia(params: ModelParams, dof: int, build: str = "balanced") -> float:
    """Inertia about O seen by theta_dof alone (eq. 7 before the parallel-axis shift), kg m^2.

    With eq. 1 satisfied the CIM's kinetic energy is 1/2 (J1 th1d^2 + J2 th2d^2) exactly.
    """
    check_build(build)
    b = params.beams
    pay = params.payload
    star = build == "balanced"

    def rod(beam: Beam) -> float:
        return beam.inertia + beam.mass * (beam.p**2 + beam.q**2)

    if dof == 1:
        j = (rod(b["beam_1"]) + (b["beam_3"].mass + pay.mass) * b["beam_1"].length**2
             + rod(b["beam_4"]) + rod(b["beam_1s"]))
        if star:
            j += b["beam_3s"].mass * b["beam_1s"].length**2 + rod(b["beam_4s"])
        return j
    if dof == 2:
        j = (rod(b["beam_2"]) + b["beam_4"].mass * b["beam_2"].length**2 + rod(b["beam_3"])
             + pay.inertia + pay.mass * pay.p**2 + rod(b["beam_2s"]))
        if star:
            j += b["beam_4s"].mass * b["beam_2s"].length**2 + rod(b["beam_3s"])
        return j
    raise ValueError(f"dof: expected 1 or 2, got {dof!r}")


@dataclass(frozen=True)
class CaseII:
    """Case II (inverted four-bar) quantities and residuals of eq. 9-13 for one DoF.

    m_g p_g is taken positive on the imaginary-beam side (opposite to the coupler joint).
    Residuals are "actual - required" in the units named.
    """

    mg_pg: float            # kg m, first moment of imaginary beam + link 1 about O
    inertia_o: float        # kg m^2, inertia about O of imaginary beam + link 1 (I_g + m_g p_g^2)
    i_c: float              # eq. 13, kg m^2
    coupler_mass: float     # link + counter-mass, kg
    coupler_moment: float   # m2 p2 about the link-1 joint, kg m
    link3_mass: float
    link3_moment: float     # m3 p3 about the actuator (beyond the pivot), kg m
    coupler_inertia_joint: float  # about the link-1 joint, kg m^2
    link3_inertia_pivot: float    # about the actuator pivot, rotor included, kg m^2
    residual_eq9: float     # kg m
    residual_eq10: float    # kg m
    residual_eq11: float    # kg m^2
    residual_eq12: float    # kg m^2


def case_ii(params: ModelParams, dof: int) -> CaseII:
    """Evaluate the Case II conditions (eq. 9-13, eq. 9 corrected) of four-bar ``dof``."""
    fb = params.four_bars[dof - 1]
    s = dof_first_moment(params, dof)
    mg_pg = float(np.hypot(s[0], s[1])) - fb.link1.mass * fb.link1.com
    inertia_o = (cim_dof_inertia(params, dof) + fb.link1.inertia
                 + fb.link1.mass * fb.link1.com**2)
    i_c = inertia_o + mg_pg * fb.l1
    c, cm = fb.coupler, fb.coupler_cm
    m2 = c.mass + cm.mass
    m2p2 = c.mass * c.com + cm.mass * cm.position
    j2 = c.inertia + c.mass * c.com**2 + cm.inertia + cm.mass * cm.position**2
    l3, lcm = fb.link3, fb.link3_cm
    m3 = l3.mass + lcm.mass
    m3p3 = l3.mass * l3.com + lcm.mass * lcm.position
    j3 = (l3.inertia + l3.mass * l3.com**2 + lcm.inertia + lcm.mass * lcm.position**2
          + params.actuators.rotor_inertia)
    return CaseII(
        mg_pg=mg_pg, inertia_o=inertia_o, i_c=i_c,
        coupler_mass=m2, coupler_moment=m2p2, link3_mass=m3, link3_moment=m3p3,
        coupler_inertia_joint=j2, link3_inertia_pivot=j3,
        residual_eq9=m2p2 - fb.l2 * (m2 - mg_pg / fb.l1),
        residual_eq10=m3p3 - m2p2 * fb.l3 / fb.l2,
        # eq. 11: I2 + m2 p2^2 = m2 L2 p2 - Ic ; eq. 12: I3 + m3 p3^2 = Ic - m3 L3 p3
        residual_eq11=j2 - (m2p2 * fb.l2 - i_c),
        residual_eq12=j3 - (i_c - m3p3 * fb.l3),
    )


def solve_counter_masses(params: ModelParams) -> ModelParams:
    """Re-solve all four counter-masses and inertias from eq. 9-13 at their given positions.

    Returns a copy of ``params`` whose Case II residuals are zero to rounding.
    """
    solved = []
    for dof in (1, 2):
        fb = params.four_bars[dof - 1]
        base = case_ii(params, dof)  # i_c and mg_pg do not depend on the counter-masses
        c, l3 = fb.coupler, fb.link3
        p2s, p3s = fb.coupler_cm.position, fb.link3_cm.position
        if math.isclose(p2s, fb.l2) or math.isclose(p3s, 0.0, abs_tol=1e-12):
            raise ValueError(f"dof {dof}: counter-mass positions make eq. 9-10 singular")
        # eq. 9: m2 p2 + m* p* = L2 (m2 + m* - mg_pg / L1)
        m2s = (fb.l2 * (c.mass - base.mg_pg / fb.l1) - c.mass * c.com) / (p2s - fb.l2)
        m2p2 = c.mass * c.com + m2s * p2s
        # eq. 10: m3 p3 + m* p* = m2 p2 L3 / L2
        m3s = (m2p2 * fb.l3 / fb.l2 - l3.mass * l3.com) / p3s
        m3p3 = l3.mass * l3.com + m3s * p3s
        # eq. 11/12 give the inertias about the joints; remove the known parts.
        j2 = m2p2 * fb.l2 - base.i_c
        i2s = j2 - (c.inertia + c.mass * c.com**2) - m2s * p2s**2
        j3 = base.i_c - m3p3 * fb.l3
        i3s = (j3 - (l3.inertia + l3.mass * l3.com**2) - m3s * p3s**2
               - params.actuators.rotor_inertia)
        for label, value in (("coupler mass", m2s), ("link-3 mass", m3s),
                             ("coupler inertia", i2s), ("link-3 inertia", i3s)):
            if value < 0.0:
                raise ValueError(f"dof {dof}: no physical solution, {label} = {value:.6g}")
        solved.append((CounterMass(p2s, m2s, i2s), CounterMass(p3s, m3s, i3s)))
    return with_counter_masses(params, (solved[0], solved[1]))


def moving_mass(params: ModelParams, build: str = "balanced") -> float:
    """Total moving mass (kg), payload included."""
    check_build(build)
    names = list(params.beams)
    if build == "unbalanced":
        names = [n for n in names if n not in ("beam_3s", "beam_4s")]
    m = sum(params.beams[n].mass for n in names) + params.payload.mass
    for fb in params.four_bars:
        m += fb.link1.mass + fb.coupler.mass + fb.link3.mass
        if build == "balanced":
            m += fb.coupler_cm.mass + fb.link3_cm.mass
    return m


def moving_mass_ratio(params: ModelParams) -> float:
    """Whole balanced Super-B over parallelogram (beams 1-4) plus payload (thesis: 9.9)."""
    para = sum(params.beams[n].mass for n in ("beam_1", "beam_2", "beam_3", "beam_4"))
    return moving_mass(params) / (para + params.payload.mass)
