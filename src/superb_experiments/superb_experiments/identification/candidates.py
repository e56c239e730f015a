"""The candidate runs of a designed identification campaign (:mod:`.design` chooses among them).

Single-actuator moves of each DoF and build, at several poses of the locked axis, two ranges and
both directions, at several peak tip accelerations (:func:`all_candidates`), and slow sweeps
about several poses at the largest amplitude the limits allow (:func:`sweep_candidates`). Each
is planned by the sequencer's own ``Planner`` (workspace, singularity, velocity, torque: the
campaign's preflight) and kept only if the nominal model's peak load-cell force stays below
``CELL_FRACTION`` of the cells' range (the vibration, the rods' pre-tension and the as-built
errors need the rest).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from superb_kinematics.dynamics import base_reactions, load_cell_forces
from superb_kinematics.params import ModelParams

from superb_experiments.identification.estimation import BUILDS
from superb_experiments.sequencing.planner import PlanError, Planner
from superb_experiments.sequencing.spec import Experiment

__all__ = ["ACCELS_G", "CELL_FRACTION", "LOCKED_DEG", "RANGES_DEG", "SWEEP_BANDS",
           "SWEEP_CENTRES_DEG", "SWEEP_DURATION_S", "Candidate", "all_candidates",
           "peak_cell_force", "sweep_candidates"]

CELL_FRACTION = 0.85  # of the load cells' range the nominal model's peak force may reach
ACCELS_G = (1.6, 3.1, 4.5, 6.0, 8.0, 12.0)
#: (locked-axis angle, moving range) per DoF, deg
LOCKED_DEG = {1: (115.0, 135.0, 155.0), 2: (25.0, 45.0, 65.0)}
RANGES_DEG = {1: ((30.0, 60.0), (22.0, 68.0)), 2: ((120.0, 150.0), (112.0, 158.0))}


@dataclass(frozen=True)
class Candidate:
    dof: int
    build: str
    start_deg: tuple[float, float]
    goal_deg: tuple[float, float]
    accel_g: float
    #: a sweep instead of a move: (f0 Hz, f1 Hz, duration s, amplitude rad) about start_deg
    chirp: tuple[float, float, float, float] | None = None

    @property
    def label(self) -> str:
        k = self.dof - 1
        if self.chirp is not None:
            return (f"sweep-dof{self.dof}-{self.build}-{self.chirp[0]:g}to{self.chirp[1]:g}hz-"
                    f"{math.degrees(self.chirp[3]):.2f}deg-at{self.start_deg[0]:g}-"
                    f"{self.start_deg[1]:g}")
        return (f"dof{self.dof}-{self.build}-{self.accel_g:g}g-"
                f"{self.start_deg[k]:g}to{self.goal_deg[k]:g}-at{self.start_deg[1 - k]:g}")

    def experiment(self, campaign: str = "design", repetitions: int = 1) -> Experiment:
        start = (math.radians(self.start_deg[0]), math.radians(self.start_deg[1]))
        if self.chirp is not None:
            f0, f1, dur, amp = self.chirp
            return Experiment(campaign=campaign, run_id=self.label, dof=self.dof,
                              build=self.build, kind="sweep", start_theta=start, chirp_f0=f0,
                              chirp_f1=f1, chirp_duration=dur, chirp_amplitude=amp,
                              repetitions=repetitions)
        return Experiment(campaign=campaign, run_id=self.label, dof=self.dof, build=self.build,
                          start_theta=(math.radians(self.start_deg[0]),
                                       math.radians(self.start_deg[1])),
                          goal_theta=(math.radians(self.goal_deg[0]),
                                      math.radians(self.goal_deg[1])),
                          peak_tip_accel_g=self.accel_g, repetitions=repetitions)

    def entry(self, repetitions: int) -> dict[str, Any]:
        if self.chirp is not None:
            f0, f1, dur, amp = self.chirp
            return {"id": self.label, "kind": "sweep", "dof": self.dof, "build": self.build,
                    "start_theta_deg": list(self.start_deg),
                    "chirp": {"f0_hz": f0, "f1_hz": f1, "duration_s": dur,
                              "amplitude_rad": round(amp, 6)},
                    "repetitions": repetitions}
        return {"id": self.label, "dof": self.dof, "build": self.build,
                "start_theta_deg": list(self.start_deg), "goal_theta_deg": list(self.goal_deg),
                "peak_tip_accel_g": self.accel_g, "repetitions": repetitions}


def all_candidates(dofs: Sequence[int] = (1, 2), builds: Sequence[str] = BUILDS,
                   accels: Sequence[float] = ACCELS_G) -> list[Candidate]:
    """Every candidate run (module docstring), before the limit checks."""
    out: list[Candidate] = []
    for dof in dofs:
        for build in builds:
            for locked in LOCKED_DEG[dof]:
                for lo, hi in RANGES_DEG[dof]:
                    for a, b in ((lo, hi), (hi, lo)):
                        start, goal = ((a, locked), (b, locked)) if dof == 1 else \
                            ((locked, a), (locked, b))
                        out.extend(Candidate(dof, build, start, goal, g) for g in accels)
    return out


#: sweeps: (f0, f1) Hz, well inside the rigid-body band (the estimation's low-pass), and length
SWEEP_BANDS = ((1.0, 4.0), (2.0, 8.0))
SWEEP_DURATION_S = 5.0
SWEEP_CENTRES_DEG = {1: (32.0, 45.0, 58.0), 2: (122.0, 135.0, 148.0)}


def peak_cell_force(params: ModelParams, planner: Planner, exp: Experiment) -> float:
    m = planner.plan(exp)
    q = np.repeat(planner.q_of(exp.start_theta)[None, :], m.t.size, axis=0)
    qd, qdd = np.zeros_like(q), np.zeros_like(q)
    k = exp.dof - 1
    q[:, k], qd[:, k], qdd[:, k] = m.q[:, 0], m.qd[:, 0], m.qdd[:, 0]
    w = base_reactions(params, q, qd, qdd, exp.build, point="load_cells")
    return max(float(np.max(np.abs(c))) for c in load_cell_forces(params, *w))


def sweep_candidates(params: ModelParams, planner: Planner, dofs: Sequence[int] = (1, 2),
                     builds: Sequence[str] = BUILDS) -> tuple[list[Candidate], dict[str, str]]:
    """Sweeps about several poses, each at the largest amplitude the load cells (``CELL_FRACTION``
    of their range), the workspace, the velocity and the torque limits allow."""
    out: list[Candidate] = []
    refused: dict[str, str] = {}
    limit = CELL_FRACTION * params.load_cells.range_n
    for dof in dofs:
        for build in builds:
            for locked in LOCKED_DEG[dof]:
                for centre in SWEEP_CENTRES_DEG[dof]:
                    pose = (centre, locked) if dof == 1 else (locked, centre)
                    for f0, f1 in SWEEP_BANDS:
                        amp = math.radians(30.0)
                        cand = None
                        for _ in range(8):
                            c = Candidate(dof, build, pose, pose, 0.0,
                                          chirp=(f0, f1, SWEEP_DURATION_S, amp))
                            try:
                                peak = peak_cell_force(params, planner, c.experiment())
                            except PlanError:
                                amp *= 0.7
                                continue
                            if peak <= limit:
                                cand = c
                                break
                            amp *= 0.97 * limit / peak
                        if cand is None:
                            refused[c.label] = "no amplitude within the limits"
                        else:
                            out.append(cand)
    return out, refused
