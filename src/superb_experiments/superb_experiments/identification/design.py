"""A designed identification campaign: the fewest runs that pin every counter-mass' mass error.

Targets: the mass error of each counter-mass (``counter_masses.dofk.{coupler,link3}
.mass_error_kg`` of ``core``), linear functionals g of the balanced and unbalanced parameters
(balanced minus unbalanced force residuals, against their design). Information of a candidate
run: sum over its 4 ms grid of Y^T W Y / c (Y: the regressor of its planned motion, low-passed
like the estimation's; W: 1 / sigma^2 per channel of the low-passed noise at rest; c: that
noise's correlation inflation, the same figure the estimator applies). The predicted covariance
of the targets is g^T I^+ g on the directions the estimator keeps (column-scaled singular values
above ``rcond``); a target with a component along the others is not identifiable by the plan.

Selection: greedy A-optimal on the targets (each step adds the candidate, possibly again as a
repetition, that most lowers the sum of the targets' variances over the target variance, a weak
prior keeping unexcited directions finite while the plan is still incomplete), until every
target reaches ``target_sigma_kg`` or ``max_runs`` is reached. The candidate runs, and the
limits they are kept within, are :mod:`.candidates`'.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from superb_kinematics.dynamics import base_reactions, load_cell_forces
from superb_kinematics.params import ModelParams

from superb_experiments.identification.candidates import (
    CELL_FRACTION,
    Candidate,
    all_candidates,
    sweep_candidates,
)
from superb_experiments.identification.data import (
    DEFAULT_CUTOFF_HZ,
    _lowpass,
    cell_gain_columns,
)
from superb_experiments.identification.estimation import BUILDS, correlation_inflation
from superb_experiments.identification.recommendation import force_residual_matrix
from superb_experiments.identification.regressor import N_PARAMS, parameter_vector, regressor
from superb_experiments.sequencing.planner import PlanError, Planner
from superb_experiments.sequencing.spec import Experiment

#: the design aims below the target: the estimator states its sigma from the residuals, a few
#: per cent off the prediction either way
DESIGN_MARGIN = 0.95
COUNTER_MASSES = ("coupler", "link3")
N_GAINS = 2                      # the estimation's cell-gain nuisance parameters
N_ALL = 2 * N_PARAMS + N_GAINS
GRID_S = 4e-3
#: weak prior (1 sigma) for the greedy scores only: kg m for first moments, kg m^2 otherwise
PRIOR_SIGMA = (0.1, 0.01, 0.01)  # ... and for the cells' relative gain errors


@dataclass(frozen=True)
class NoiseModel:
    """Noise of the low-passed wrench at rest on the joint grid (per channel Fx, Fy, Mz)."""

    sigma: tuple[float, float, float]   # N, N, N m
    inflation: float                    # correlation inflation (>= 1) of those samples
    source: str                         # where it comes from


def default_noise(params: ModelParams, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                  seed: int = 7, duration_s: float = 20.0) -> NoiseModel:
    """The simulated DAQ's noise (simulate.cell_noise: its levels), measured as at rest."""
    from superb_experiments.identification.simulate import BIN_S, cell_noise, cells_to_wrench

    n = int(duration_s / BIN_S)
    w = cells_to_wrench(params, cell_noise(np.random.default_rng(seed), n))
    return noise_of(w, 1.0 / BIN_S, cutoff_hz, "the simulated DAQ's vibration and cell noise "
                    "(superb_drivers.sim.daq.SimDaqConfig levels)")


def noise_of(wrench: np.ndarray, fs: float, cutoff_hz: float, source: str) -> NoiseModel:
    """NoiseModel of a wrench record at rest (n, 3) sampled at ``fs``."""
    # as data.run_rows treats a run: sampled on the joint grid, then low-passed
    step = max(round(GRID_S * fs), 1)
    g = _lowpass((wrench - wrench.mean(axis=0))[::step], fs / step, cutoff_hz)
    sig = g.std(axis=0)
    infl = float(np.mean([correlation_inflation(g[:, c]) for c in range(3)]))
    return NoiseModel(sigma=(float(sig[0]), float(sig[1]), float(sig[2])), inflation=infl,
                      source=source)


def run_information(params: ModelParams, planner: Planner, cand: Candidate,
                    noise: NoiseModel, cutoff_hz: float = DEFAULT_CUTOFF_HZ
                    ) -> tuple[np.ndarray | None, str]:
    """(42, 42) information (the 40 parameters, the 2 cell gains) of one run, or None and why
    it is refused (the planner's limit check, or the load cells)."""
    exp = cand.experiment()
    try:
        m = planner.plan(exp)
    except PlanError as exc:
        return None, f"{exc.limit}: {exc}"
    k = cand.dof - 1
    q0 = planner.q_of(exp.start_theta)
    if cand.chirp is not None:
        q0 = np.array(q0, dtype=float)
        q0[k] = float(m.q[0, 0])
    t = np.arange(-0.05, m.t[-1] + 0.3, GRID_S)
    q = np.repeat(q0[None, :], t.size, axis=0)
    qd, qdd = np.zeros_like(q), np.zeros_like(q)
    q[:, k] = np.interp(t, m.t, m.q[:, 0])
    qd[:, k] = np.interp(t, m.t, m.qd[:, 0], left=0.0, right=0.0)
    qdd[:, k] = np.interp(t, m.t, m.qdd[:, 0], left=0.0, right=0.0)
    w = np.stack(base_reactions(params, q, qd, qdd, cand.build, point="load_cells"), -1)
    peak = max(float(np.max(np.abs(c))) for c in load_cell_forces(params, *w.T))
    limit = CELL_FRACTION * params.load_cells.range_n
    if peak > limit:
        return None, (f"load cells: {peak:.1f} N peak > {limit:.1f} N ({CELL_FRACTION:.0%} "
                      "of their range)")
    Y = regressor(params, q, qd, qdd)
    Y = _lowpass(Y.reshape(Y.shape[0], -1), 1.0 / GRID_S, cutoff_hz).reshape(Y.shape)
    b = BUILDS.index(cand.build)
    A = np.zeros((t.size, 3, N_ALL))
    A[:, :, b * N_PARAMS:(b + 1) * N_PARAMS] = Y
    A[:, :, 2 * N_PARAMS:] = cell_gain_columns(params, Y @ parameter_vector(params, cand.build))
    Aw = A / np.asarray(noise.sigma)[None, :, None]
    return np.einsum("nci,ncj->ij", Aw, Aw) / noise.inflation, ""


def gain_prior(sigma: float | None = None) -> np.ndarray:
    """(42, 42): the information the estimation's prior on the cell gains adds (``sigma``:
    relative gain standard deviation, default ``core.CELL_GAIN_SIGMA``)."""
    from superb_experiments.identification.core import CELL_GAIN_SIGMA

    s = CELL_GAIN_SIGMA if sigma is None else sigma
    out = np.zeros((N_ALL, N_ALL))
    out[2 * N_PARAMS:, 2 * N_PARAMS:] = np.eye(N_GAINS) / s**2
    return out


def target_functionals(params: ModelParams) -> tuple[list[str], np.ndarray]:
    """Names and rows (4, 42: the 40 parameters, the 2 cell gains) of the counter-mass mass
    errors (as ``core`` computes them)."""
    from superb_experiments.identification.core import RESIDUAL_SIGNS, mass_error_map

    names, rows = [], []
    for dof in (1, 2):
        L = force_residual_matrix(params, dof) * RESIDUAL_SIGNS[:, None]
        M = mass_error_map(params, dof) @ np.diag(RESIDUAL_SIGNS)
        for j, cm in enumerate(COUNTER_MASSES):
            g = np.zeros(N_ALL)
            g[:N_PARAMS] = M[j] @ L
            g[N_PARAMS:2 * N_PARAMS] = -M[j] @ L
            names.append(f"counter_masses.dof{dof}.{cm}.mass_error_kg")
            rows.append(g)
    return names, np.stack(rows)


def predict(info: np.ndarray, G: np.ndarray, rcond: float = 1e-3
            ) -> tuple[np.ndarray, np.ndarray]:
    """Predicted covariance (t, t) of the targets G (t, 42) and each target's share along the
    directions the estimator would not keep (0: fully identified)."""
    d = np.sqrt(np.clip(np.diag(info), 0.0, None))
    live = d > 0
    di = np.where(live, d, 1.0)
    S = info / np.outer(di, di)
    ev, V = np.linalg.eigh(S)
    top = ev.max() if ev.size else 0.0
    keep = (ev > rcond**2 * top) & (top > 0)
    Gs = G / di[None, :]  # a column nothing excites has ev 0: dropped below
    Vk = V[:, keep]
    cov = (Gs @ Vk) @ np.diag(1.0 / ev[keep]) @ (Gs @ Vk).T
    dead = np.linalg.norm(Gs @ V[:, ~keep], axis=1)
    share = dead / np.maximum(np.linalg.norm(Gs, axis=1), 1e-300)
    return cov, share


@dataclass
class Design:
    picks: list[tuple[Candidate, int]]           # (run, repetitions) in order of choice
    names: list[str]
    sigma_kg: np.ndarray
    correlation: np.ndarray
    unidentified: list[dict[str, str]]           # {name, why}: not reached / not separable
    target_sigma_kg: float
    noise: NoiseModel
    refused: dict[str, str] = field(default_factory=dict)  # candidate label -> why

    @property
    def runs(self) -> int:
        return sum(r for _, r in self.picks)

    @property
    def reached(self) -> bool:
        return bool(np.all(np.isfinite(self.sigma_kg))
                    and np.all(self.sigma_kg <= self.target_sigma_kg * (1 + 1e-9)))

    def experiments(self, campaign: str) -> list[Experiment]:
        return [c.experiment(campaign, r) for c, r in self.picks]

    def plan_document(self, campaign: str) -> dict[str, Any]:
        """A campaign plan (sequencing/plans.py format) of the design."""
        return {"campaign": campaign,
                "description": (f"designed identification campaign: {self.runs} runs, predicted "
                                "counter-mass sigmas " + ", ".join(
                                    f"{s * 1e3:.1f}" for s in self.sigma_kg) + " g"),
                "defaults": {"settle_time": 0.5, "sample_rate": 1000.0},
                "runs": [c.entry(r) for c, r in self.picks]}

    def summary(self) -> dict[str, Any]:
        return {"runs": self.runs, "target_sigma_kg": self.target_sigma_kg,
                "reached": self.reached,
                "noise": {"sigma": list(self.noise.sigma), "inflation": self.noise.inflation,
                          "source": self.noise.source},
                "plan": [c.entry(r) for c, r in self.picks],
                "predicted": [{"parameter": n, "sigma_kg": float(s)}
                              for n, s in zip(self.names, self.sigma_kg, strict=True)],
                "correlations": {"names": self.names,
                                 "matrix": np.round(self.correlation, 4).tolist()},
                "not_identifiable": self.unidentified}


def _positions_statement() -> list[dict[str, str]]:
    return [{"name": f"counter_masses.dof{d}.{cm}.position_m",
             "why": "not separable from the mass: the forces see only the first moment m p; "
                    "m p^2 enters the inertias together with the counter-mass' own CoM "
                    "inertia, and an antiparallelogram's three inertias act through two "
                    "combinations (psi2 = theta + q + const)"}
            for d in (1, 2) for cm in COUNTER_MASSES]


def evaluate(G: np.ndarray, names: Sequence[str], info: np.ndarray, rcond: float = 1e-3,
             null_tolerance: float = 0.05, separable: float = 0.999
             ) -> tuple[np.ndarray, np.ndarray, list[dict[str, str]]]:
    """sigmas, correlations and the statements of what ``info`` leaves unidentified or
    unseparated (|correlation| above ``separable``)."""
    cov, share = predict(info, G, rcond)
    sig = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    bad = share >= null_tolerance
    sig = np.where(bad, np.inf, sig)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(np.where(sig > 0, sig, 1.0), np.where(sig > 0, sig, 1.0))
    corr = np.where(np.outer(bad, bad) | np.outer(bad, ~bad) | np.outer(~bad, bad), np.nan,
                    corr)
    out = []
    for i, n in enumerate(names):
        if bad[i]:
            out.append({"name": n, "why": f"not identifiable by these runs: {share[i]:.0%} of "
                        "it lies along combinations they do not excite (it needs balanced and "
                        "unbalanced runs of its DoF, over a range of poses)"})
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            if not (bad[i] or bad[j]) and abs(corr[i, j]) > separable:
                out.append({"name": f"{names[i]} / {names[j]}",
                            "why": f"not separable by these runs: correlation "
                                   f"{corr[i, j]:+.3f}"})
    return sig, corr, out


def design(params: ModelParams, target_sigma_kg: float = 0.003, max_runs: int = 30,
           noise: NoiseModel | None = None, dofs: Sequence[int] = (1, 2),
           candidates: Sequence[Candidate] | None = None, rcond: float = 1e-3,
           cutoff_hz: float = DEFAULT_CUTOFF_HZ, sweeps: bool = True,
           cell_gain_sigma: float | None = None) -> Design:
    """Choose runs greedily (module docstring)."""
    if not target_sigma_kg > 0:
        raise ValueError(f"target_sigma_kg must be > 0, got {target_sigma_kg!r}")
    if max_runs < 1:
        raise ValueError(f"max_runs must be >= 1, got {max_runs!r}")
    noise = noise or default_noise(params, cutoff_hz)
    planner = Planner(params)
    names, G = target_functionals(params)
    sel = [i for i, n in enumerate(names) if int(n.split(".")[1][3]) in dofs]
    names, G = [names[i] for i in sel], G[sel]
    refused: dict[str, str] = {}
    if candidates is not None:
        cands = list(candidates)
    else:
        cands = all_candidates(dofs)
        if sweeps:
            extra, no_sweep = sweep_candidates(params, planner, dofs)
            cands += extra
            refused.update(no_sweep)
    infos: list[np.ndarray] = []
    kept: list[Candidate] = []
    for c in cands:
        info, why = run_information(params, planner, c, noise, cutoff_hz)
        if info is None:
            refused[c.label] = why
        else:
            infos.append(info)
            kept.append(c)
    prior = np.array([1.0 / PRIOR_SIGMA[0] ** 2 if p.endswith(("mx_kgm", "my_kgm"))
                      else 1.0 / PRIOR_SIGMA[1] ** 2 for p in _parameter_names()]
                     + [1.0 / PRIOR_SIGMA[2] ** 2] * N_GAINS)
    total = gain_prior(cell_gain_sigma)
    counts = [0] * len(kept)
    order: list[int] = []
    t2 = (DESIGN_MARGIN * target_sigma_kg) ** 2
    for _ in range(max_runs if kept else 0):
        sig, _, _ = evaluate(G, names, total, rcond)
        if np.all(sig <= DESIGN_MARGIN * target_sigma_kg):
            break
        best, best_score = -1, math.inf
        for i, inf in enumerate(infos):
            Ci = np.linalg.inv(total + inf + np.diag(prior))
            var = np.einsum("ti,ij,tj->t", G, Ci, G)
            score = float(np.sum(np.maximum(var, t2) / t2))
            if score < best_score - 1e-12:
                best, best_score = i, score
        total = total + infos[best]
        counts[best] += 1
        if best not in order:
            order.append(best)
    sig, corr, statements = evaluate(G, names, total, rcond)
    picks = [(kept[i], counts[i]) for i in order]
    statements = statements + _positions_statement()
    if not np.all(sig <= target_sigma_kg):
        statements.append({"name": "target", "why": f"{max_runs} runs do not bring every "
                           f"counter-mass to {target_sigma_kg * 1e3:.1f} g"})
    return Design(picks=picks, names=names, sigma_kg=sig, correlation=corr,
                  unidentified=statements, target_sigma_kg=target_sigma_kg, noise=noise,
                  refused=refused)


def evaluate_plan(params: ModelParams, runs: Sequence[Experiment], noise: NoiseModel | None = None,
                  rcond: float = 1e-3, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                  cell_gain_sigma: float | None = None
                  ) -> tuple[list[str], np.ndarray, np.ndarray, list[dict[str, str]]]:
    """Predicted sigmas, correlations and statements of an existing plan's profile runs."""
    noise = noise or default_noise(params, cutoff_hz)
    planner = Planner(params)
    names, G = target_functionals(params)
    total = gain_prior(cell_gain_sigma)
    for exp in runs:
        if exp.kind != "profile" or exp.goal_theta is None:
            continue
        s0, s1 = (math.degrees(v) for v in exp.start_theta)
        g0, g1 = (math.degrees(v) for v in exp.goal_theta)
        c = Candidate(exp.dof, exp.build, (s0, s1), (g0, g1), float(exp.peak_tip_accel_g or 0.0))
        info, _ = run_information(params, planner, c, noise, cutoff_hz)
        if info is not None:
            total += exp.repetitions * info
    sig, corr, statements = evaluate(G, names, total, rcond)
    return names, sig, corr, statements


def _parameter_names() -> list[str]:
    from superb_experiments.identification.regressor import PARAMETERS

    return [p for _ in BUILDS for p in PARAMETERS]


def format_design(d: Design) -> str:
    """What ``identify --design`` prints before anything moves."""
    lines = [f"designed identification campaign: {d.runs} runs ({len(d.picks)} distinct), "
             f"target {d.target_sigma_kg * 1e3:.1f} g per counter-mass "
             f"({'reached' if d.reached else 'NOT reached'})",
             f"noise at rest (low-passed, per joint-state sample): Fx {d.noise.sigma[0]:.4f} N, "
             f"Fy {d.noise.sigma[1]:.4f} N, Mz {d.noise.sigma[2]:.5f} N m, correlation "
             f"inflation {d.noise.inflation:.1f}; from {d.noise.source}", "", "runs:"]
    for c, r in d.picks:
        lines.append(f"  {c.label:44s} x{r}")
    lines += ["", "predicted uncertainty:"]
    for n, s in zip(d.names, d.sigma_kg, strict=True):
        lines.append(f"  {n:44s} +- {s * 1e3:6.2f} g")
    lines += ["", "predicted correlations:", "  " + " ".join(
        f"{n.split('.')[1]}.{n.split('.')[2]:>7s}" for n in d.names)]
    for i, n in enumerate(d.names):
        lines.append("  " + " ".join(f"{v:+13.3f}" for v in d.correlation[i])
                     + f"  {n.split('.')[1]}.{n.split('.')[2]}")
    if d.unidentified:
        lines += ["", "not identifiable / not separable:"]
        lines += [f"  {s['name']}: {s['why']}" for s in d.unidentified]
    return "\n".join(lines)
