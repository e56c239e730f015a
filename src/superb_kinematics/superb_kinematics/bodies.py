"""Rigid-body inventory of the Super-B, in a form the dynamics can evaluate in bulk.

Every body's CoM is a sum of "terms" R(phi_s) v: a constant local vector v turned by one angle
source s. The sources are theta_k, the coupler angle psi2_k and the crank angle q_k of each DoF,
plus a constant (the actuator pivots). Each source depends on one actuator only, so every body
position is a sum of single-actuator functions, which keeps the Jacobians exact and cheap.
A body turns with exactly one source (its angular velocity is that source's rate).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from superb_kinematics.balance import check_build
from superb_kinematics.kinematics import geometry
from superb_kinematics.params import ModelParams

# angle sources
TH1, CP1, CR1, TH2, CP2, CR2, CONST = range(7)
N_SOURCES = 7
SOURCE_DOF = np.array([0, 0, 0, 1, 1, 1, -1])


@dataclass(frozen=True)
class Body:
    name: str
    mass: float
    inertia: float
    turns_with: int
    terms: tuple[tuple[int, tuple[float, float]], ...]


@dataclass(frozen=True, eq=False)
class BodyTable:
    """Flattened arrays for vectorized evaluation (see dynamics.py)."""

    bodies: tuple[Body, ...]
    term_source: np.ndarray     # (T,)
    term_vec: np.ndarray        # (T, 2)
    term_mass: np.ndarray       # (T,) mass of the owning body
    source_moment: np.ndarray   # (S, 2) sum of m v per source (first moments)
    source_inertia: np.ndarray  # (S,) sum of CoM inertias turning with each source
    pair_t: np.ndarray          # ordered term pairs (t, u) within one body
    pair_u: np.ndarray
    pair_w: np.ndarray          # body mass of the pair
    total_mass: float


def _rot(angle: float, v: tuple[float, float]) -> tuple[float, float]:
    c, s = np.cos(angle), np.sin(angle)
    return (float(c * v[0] - s * v[1]), float(s * v[0] + c * v[1]))


def body_list(params: ModelParams, build: str = "balanced") -> tuple[Body, ...]:
    """All moving bodies of ``build`` ("unbalanced": no beams 3*/4*, no four-bar counter-masses)."""
    check_build(build)
    geo = geometry(params)
    b = params.beams
    o1, o2 = params.counter_angle_offsets
    L1, L2 = b["beam_1"].length, b["beam_2"].length
    L1s, L2s = b["beam_1s"].length, b["beam_2s"].length
    pay = params.payload
    full = build == "balanced"
    out: list[Body] = [
        Body("beam_1", b["beam_1"].mass, b["beam_1"].inertia, TH1,
             ((TH1, (b["beam_1"].p, b["beam_1"].q)),)),
        Body("beam_2", b["beam_2"].mass, b["beam_2"].inertia, TH2,
             ((TH2, (b["beam_2"].p, b["beam_2"].q)),)),
        Body("beam_3", b["beam_3"].mass, b["beam_3"].inertia, TH2,
             ((TH1, (L1, 0.0)), (TH2, (b["beam_3"].p, b["beam_3"].q)))),
        Body("beam_4", b["beam_4"].mass, b["beam_4"].inertia, TH1,
             ((TH2, (L2, 0.0)), (TH1, (b["beam_4"].p, b["beam_4"].q)))),
        Body("payload", pay.mass, pay.inertia, TH2, ((TH1, (L1, 0.0)), (TH2, (pay.p, 0.0)))),
        Body("beam_1s", b["beam_1s"].mass, b["beam_1s"].inertia, TH1,
             ((TH1, _rot(o1, (b["beam_1s"].p, b["beam_1s"].q))),)),
        Body("beam_2s", b["beam_2s"].mass, b["beam_2s"].inertia, TH2,
             ((TH2, _rot(o2, (b["beam_2s"].p, b["beam_2s"].q))),)),
    ]
    if full:
        out += [
            Body("beam_3s", b["beam_3s"].mass, b["beam_3s"].inertia, TH2,
                 ((TH1, _rot(o1, (L1s, 0.0))),
                  (TH2, _rot(o2, (b["beam_3s"].p, b["beam_3s"].q))))),
            Body("beam_4s", b["beam_4s"].mass, b["beam_4s"].inertia, TH1,
                 ((TH2, _rot(o2, (L2s, 0.0))),
                  (TH1, _rot(o1, (b["beam_4s"].p, b["beam_4s"].q))))),
        ]
    for k, fb in enumerate(params.four_bars):
        th, cp, cr = (TH1, CP1, CR1) if k == 0 else (TH2, CP2, CR2)
        off = float(geo.link_offset[k])
        pivot = (float(geo.pivots[k, 0]), float(geo.pivots[k, 1]))
        joint = (th, _rot(off, (fb.l1, 0.0)))
        tag = f"dof{k + 1}"
        out += [
            Body(f"{tag}_link1", fb.link1.mass, fb.link1.inertia, th,
                 ((th, _rot(off, (fb.link1.com, 0.0))),)),
            Body(f"{tag}_coupler", fb.coupler.mass, fb.coupler.inertia, cp,
                 (joint, (cp, (fb.coupler.com, 0.0)))),
            Body(f"{tag}_link3", fb.link3.mass, fb.link3.inertia, cr,
                 ((CONST, pivot), (cr, (-fb.link3.com, 0.0)))),
            Body(f"{tag}_rotor", 0.0, params.actuators.rotor_inertia, cr, ((CONST, pivot),)),
        ]
        if full:
            out += [
                Body(f"{tag}_coupler_cm", fb.coupler_cm.mass, fb.coupler_cm.inertia, cp,
                     (joint, (cp, (fb.coupler_cm.position, fb.coupler_cm.offset)))),
                Body(f"{tag}_link3_cm", fb.link3_cm.mass, fb.link3_cm.inertia, cr,
                     ((CONST, pivot), (cr, (-fb.link3_cm.position, -fb.link3_cm.offset)))),
            ]
    return tuple(out)


@lru_cache(maxsize=64)
def body_table(params: ModelParams, build: str = "balanced") -> BodyTable:
    """Cached flattened body table for ``params`` and ``build``."""
    bodies = body_list(params, build)
    src, vec, mass, owner = [], [], [], []
    for i, body in enumerate(bodies):
        for s, v in body.terms:
            src.append(s)
            vec.append(v)
            mass.append(body.mass)
            owner.append(i)
    src_a = np.array(src, dtype=int)
    vec_a = np.array(vec, dtype=float)
    mass_a = np.array(mass, dtype=float)
    moment = np.zeros((N_SOURCES, 2))
    np.add.at(moment, src_a, mass_a[:, None] * vec_a)
    inertia = np.zeros(N_SOURCES)
    for body in bodies:
        inertia[body.turns_with] += body.inertia
    pt, pu, pw = [], [], []
    owner_a = np.array(owner)
    for i, body in enumerate(bodies):
        if body.mass == 0.0:
            continue
        idx = np.flatnonzero(owner_a == i)
        for t in idx:
            for u in idx:
                if src_a[t] == CONST and src_a[u] == CONST:
                    continue
                pt.append(t)
                pu.append(u)
                pw.append(body.mass)
    return BodyTable(bodies=bodies, term_source=src_a, term_vec=vec_a, term_mass=mass_a,
                     source_moment=moment, source_inertia=inertia,
                     pair_t=np.array(pt, dtype=int), pair_u=np.array(pu, dtype=int),
                     pair_w=np.array(pw, dtype=float),
                     total_mass=float(sum(b.mass for b in bodies)))
