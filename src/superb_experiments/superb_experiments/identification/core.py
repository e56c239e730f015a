"""Identification of a campaign: estimate, name what cannot be estimated, recommend.

The result's ``summary()`` is the ``--json`` document of docs/identification.md; each
counter-mass' error gets a verdict: "leave as is" within ``LEAVE_SIGMAS`` standard deviations of
zero, else "change", and only those judged "change" are moved by the recommendation.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Any

import numpy as np
from superb_kinematics.kinematics import geometry
from superb_kinematics.params import ModelParams

from superb_experiments.identification.data import CampaignData, coverage
from superb_experiments.identification.estimation import (
    BUILDS,
    Estimate,
    describe_direction,
    estimate,
)
from superb_experiments.identification.recommendation import (
    DofRecommendation,
    force_residual_matrix,
    force_residuals,
    recommend_dof,
)
from superb_experiments.identification.regressor import (
    PARAMETERS,
    counter_mass_change,
    parameter_vector,
)

DOFS = (1, 2)
RESIDUAL_NAMES = ("coupler_along_kgm", "coupler_across_kgm", "link3_along_kgm",
                  "link3_across_kgm")
#: (Re, Im) of the complex residuals -> along/across the counter-mass direction (the link-3
#: counter-mass sits at -x of its frame, its left normal is -y)
RESIDUAL_SIGNS = np.array([1.0, 1.0, -1.0, -1.0])
LEAVE_SIGMAS = 2.0
#: prior standard deviation of the x cells' gains relative to the y cell: a +-0.1 % precision
#: (uniform; the simulated DAQ's, the rig's cells' datasheet class) is 0.058 % per cell
CELL_GAIN_SIGMA = 0.001 / np.sqrt(3.0) * np.sqrt(2.0)
LEAVE = "leave as is"
CHANGE = "change"
WHY_SINGLE_AXIS = ("single-actuator moves with the other axis locked excite only some "
                   "combinations of the parameters; the reactions of these runs do not change "
                   "along")


@dataclass
class Identification:
    campaign: str
    estimate: Estimate | None
    identified: list[dict[str, Any]] = field(default_factory=list)
    not_identifiable: list[dict[str, str]] = field(default_factory=list)
    recommendations: list[DofRecommendation] = field(default_factory=list)
    predicted_after: dict[str, dict[str, float | None]] = field(default_factory=dict)
    runs: list[str] = field(default_factory=list)
    #: {dof, name, error_kg, sigma_kg, verdict}: each counter-mass' error against its design
    counter_mass_errors: list[dict[str, Any]] = field(default_factory=list)
    correlations: dict[str, Any] = field(default_factory=dict)  # {names, matrix}

    def verdict(self, dof: int, name: str) -> str | None:
        for e in self.counter_mass_errors:
            if e["dof"] == dof and e["name"] == name:
                return str(e["verdict"])
        return None

    def summary(self) -> dict[str, Any]:
        """The ``--json`` document."""
        cms = []
        for rec in self.recommendations:
            for c in rec.changes:
                v = self.verdict(c.dof, c.name)
                if v is None:  # no error estimate (no unbalanced runs): judge the trim itself
                    v = LEAVE if abs(c.delta_mass_kg) <= LEAVE_SIGMAS * c.sigma_kg else CHANGE
                cms.append({"dof": c.dof, "name": c.name, "delta_mass_kg": c.delta_mass_kg,
                            "sigma_kg": c.sigma_kg, "position_m": c.position_m,
                            "delta_inertia_kgm2": c.delta_inertia_kgm2,
                            "angle_deg": c.angle_deg, "verdict": v})
        return {"counter_masses": cms, "identified": self.identified,
                "not_identifiable": self.not_identifiable,
                "predicted_after": self.predicted_after,
                "counter_mass_errors": self.counter_mass_errors,
                "correlations": self.correlations}


def theta_m_change(params: ModelParams, dof: int, h: float = 1e-4) -> np.ndarray:
    """(2 builds, 20): d parameters / d theta_m of four-bar ``dof`` (link 1 welded to its beam
    at another angle, eq. 24), in the nominal frames: the beam's bodies turn, the four-bar's do
    not (numerical, central)."""
    geo = geometry(params)
    frozen = tuple(replace(fb, theta_m=float(np.pi - geo.link_offset[k]))
                   for k, fb in enumerate(params.four_bars))
    out = np.zeros((2, len(PARAMETERS)))
    tm = float(np.pi - geo.link_offset[dof - 1])
    for sign in (1.0, -1.0):
        fbs = list(frozen)
        fbs[dof - 1] = replace(frozen[dof - 1], theta_m=tm + sign * h)
        p = replace(params, four_bars=(fbs[0], fbs[1]))
        for j, build in enumerate(BUILDS):
            out[j] += sign * parameter_vector(p, build, frame=params) / (2 * h)
    return out


@lru_cache(maxsize=16)
def _mass_error_map(params: ModelParams, dof: int) -> np.ndarray:
    cols = [force_residuals(params, counter_mass_change(params, dof, name, 1.0, 0.0, 0.0), dof)
            for name in ("coupler", "link3")]
    dtm = theta_m_change(params, dof)
    cols.append(force_residuals(params, dtm[0] - dtm[1], dof))
    out = np.linalg.pinv(np.stack(cols, axis=1))[:2]
    out.setflags(write=False)
    return out


def mass_error_map(params: ModelParams, dof: int) -> np.ndarray:
    """(2, 4): complex force-residual errors (Re, Im of coupler, link 3; balanced minus
    unbalanced, against the design) -> the mass errors of the coupler and link-3 counter-masses
    at their design positions.

    Least squares over the four numbers with three unknowns: the two masses (a counter-mass'
    mass error changes the along-link parts) and the angle at which link 1 is welded to its
    beam (theta_m; thesis: "off by 0.2 deg"), which turns the beam's bodies in both builds, but
    not alike: the balanced build's beams 1*, 3*, 4* turn with them, so (balanced - unbalanced)
    changes -- partly along the links. Without that unknown 0.2 deg read as 6 g on each
    counter-mass of its DoF (benchmarks/identify_accuracy.py)."""
    return _mass_error_map(params, dof)


def _null_projection(est: Estimate, functional: np.ndarray) -> float:
    """Relative size of a linear functional's component along the unexcited directions."""
    n = np.linalg.norm(functional)
    if n == 0 or est.null_space.shape[1] == 0:
        return 0.0
    return float(np.max(np.abs(functional @ est.null_space)) / n)


def _explained_null_space(est: Estimate, have: set[tuple[int, str]]
                          ) -> list[tuple[np.ndarray, str]]:
    """An orthonormal basis of the unexcited directions, the known ones first with their
    reason: per build and four-bar, psi2 = theta + q + const ties the three inertias (their
    change by (+1, -1, +1) does nothing). The rest: what these single-axis runs leave open."""
    N = est.null_space
    if N.shape[1] == 0:
        return []
    Q, _ = np.linalg.qr(N)
    known: list[np.ndarray] = []
    for build in est.builds:
        for dof in DOFS:
            if (dof, build) not in have:
                continue
            v = np.zeros(len(est.names))
            for group, sign in (("theta", 1.0), ("coupler", -1.0), ("link3", 1.0)):
                v[est.names.index(f"{build}.dof{dof}.{group}.J_kgm2")] = sign
            v /= np.linalg.norm(v)
            if np.linalg.norm(v - Q @ (Q.T @ v)) < 1e-6:
                known.append(v)
    out = [(v, "an antiparallelogram's angles satisfy psi2 = theta + q + const, so the three "
               "inertias of a four-bar act only through two combinations") for v in known]
    if known:
        K = np.stack(known, axis=1)
        rest = Q - K @ np.linalg.lstsq(K, Q, rcond=None)[0]
        U, sv, _ = np.linalg.svd(rest, full_matrices=False)
        Q = U[:, sv > 1e-8]
    out += [(Q[:, j], f"{WHY_SINGLE_AXIS} it") for j in range(Q.shape[1])]
    return out


def identify(params: ModelParams, data: CampaignData, rcond: float = 1e-3,
             null_tolerance: float = 0.05, cell_gain_sigma: float = CELL_GAIN_SIGMA
             ) -> Identification:
    """Identify what ``data`` supports; everything else is named in ``not_identifiable``.
    ``cell_gain_sigma``: prior standard deviation of the x cells' gains relative to the y
    cell's (the gains are estimated with the parameters)."""
    out = Identification(campaign=data.campaign, estimate=None,
                         runs=[d.rows.id for d in data.runs])
    out.not_identifiable.extend(data.statements)
    have = coverage(data.runs)
    for build in BUILDS:
        for dof in DOFS:
            if (dof, build) not in have:
                out.not_identifiable.append({
                    "name": f"{build}.dof{dof}.*",
                    "why": f"no usable {build} profile runs of DoF {dof}"})
    if not data.runs:
        for dof in DOFS:
            out.not_identifiable.append({"name": f"counter-masses of DoF {dof}",
                                         "why": "no usable profile runs in the campaign"})
        return out
    est = estimate([d.rows for d in data.runs], params.load_cells.x_cell_offset, rcond=rcond,
                   null_tolerance=null_tolerance, extra_prior_sigma=cell_gain_sigma)
    out.estimate = est
    sig = est.sigma()
    nominal = {b: parameter_vector(params, b) for b in BUILDS}
    theta = {b: nominal[b] + est.delta[est.block(b)] for b in BUILDS}
    # individual parameters
    hidden = []
    for i, name in enumerate(est.names):
        build = name.split(".", 1)[0]
        dof_tag = name.split(".")[1]
        if build not in est.builds:
            continue
        if dof_tag.startswith("dof") and (int(dof_tag[3]), build) not in have:
            continue
        if est.identified[i]:
            out.identified.append({"parameter": name,
                                   "value": float(theta[build][i % len(PARAMETERS)]),
                                   "sigma": float(sig[i])})
        else:
            hidden.append(name)
    # the force-balance residuals of each four-bar (what the recommendation needs)
    residuals: dict[tuple[int, str], np.ndarray] = {}
    err_rows: list[np.ndarray] = []   # (40,) each: the counter-mass errors as functionals
    err_values: list[float] = []
    err_keys: list[tuple[int, str]] = []
    for dof in DOFS:
        L = force_residual_matrix(params, dof) * RESIDUAL_SIGNS[:, None]
        for build in BUILDS:
            if (dof, build) not in have:
                continue
            full = np.zeros((4, len(est.names)))
            full[:, est.block(build)] = L
            cov = full @ est.cov @ full.T
            for j, rname in enumerate(RESIDUAL_NAMES):
                name = f"{build}.dof{dof}.force_residual.{rname}"
                if _null_projection(est, full[j]) < null_tolerance:
                    out.identified.append({"parameter": name,
                                           "value": float(L[j] @ theta[build]),
                                           "sigma": float(np.sqrt(max(cov[j, j], 0.0)))})
                    residuals[(dof, build)] = L @ theta[build]
                else:
                    hidden.append(name)
        if (dof, "balanced") in have and (dof, "unbalanced") in have:
            # what the counter-masses (and beams 3*, 4*) add, against their design
            full = np.zeros((4, len(est.names)))
            full[:, est.block("balanced")] = L
            full[:, est.block("unbalanced")] = -L
            cov = full @ est.cov @ full.T
            design = L @ (nominal["balanced"] - nominal["unbalanced"])
            error = L @ (theta["balanced"] - theta["unbalanced"]) - design
            ok = [_null_projection(est, full[j]) < null_tolerance for j in range(4)]
            for j, rname in enumerate(RESIDUAL_NAMES):
                if ok[j]:
                    out.identified.append({
                        "parameter": f"counter_masses.dof{dof}.force_residual_error.{rname}",
                        "value": float(error[j]), "sigma": float(np.sqrt(max(cov[j, j], 0.0)))})
            if all(ok):
                # the same error as grams missing at each counter-mass' design position
                M = mass_error_map(params, dof) @ np.diag(RESIDUAL_SIGNS)
                cm_cov = M @ cov @ M.T
                for j, name in enumerate(("coupler", "link3")):
                    out.identified.append({
                        "parameter": f"counter_masses.dof{dof}.{name}.mass_error_kg",
                        "value": float(M[j] @ error),
                        "sigma": float(np.sqrt(max(cm_cov[j, j], 0.0)))})
                    err_rows.append(M[j] @ full)
                    err_values.append(float(M[j] @ error))
                    err_keys.append((dof, name))
    if err_rows:
        R = np.stack(err_rows)
        C = R @ est.cov @ R.T
        sd = np.sqrt(np.clip(np.diag(C), 0.0, None))
        corr = C / np.outer(np.where(sd > 0, sd, 1.0), np.where(sd > 0, sd, 1.0))
        for (dof, name), value, s in zip(err_keys, err_values, sd, strict=True):
            out.counter_mass_errors.append({
                "dof": dof, "name": name, "error_kg": value, "sigma_kg": float(s),
                "verdict": LEAVE if abs(value) <= LEAVE_SIGMAS * s else CHANGE})
        out.correlations = {
            "names": [f"counter_masses.dof{d}.{n}.mass_error_kg" for d, n in err_keys],
            "matrix": np.round(corr, 4).tolist()}
    if hidden:
        out.not_identifiable.append({
            "name": ", ".join(hidden),
            "why": "not identified on its own: each lies partly along the combinations below"})
    for v, why in _explained_null_space(est, have):
        out.not_identifiable.append({"name": f"combination {describe_direction(est.names, v)}",
                                     "why": why})
    # recommendations per DoF
    for dof in DOFS:
        label = f"counter-masses of DoF {dof}"
        if (dof, "balanced") not in have:
            out.not_identifiable.append({"name": label,
                                         "why": f"no usable balanced profile runs of DoF {dof}"})
            continue
        if (dof, "balanced") not in residuals:
            out.not_identifiable.append({"name": label, "why": "the force-balance residuals "
                                         f"of DoF {dof} are not identified by these runs"})
            continue
        Ys = [d.Y_raw for d in data.runs if d.rows.dof == dof and d.rows.build == "balanced"]
        bb = est.block("balanced")
        unb = theta["unbalanced"] if (dof, "unbalanced") in have else None
        allowed = tuple(out.verdict(dof, n) != LEAVE for n in ("coupler", "link3"))
        rec = recommend_dof(params, dof, theta["balanced"], est.cov[bb, bb], Ys, unb, allowed)
        out.recommendations.append(rec)
        for note in rec.notes:
            out.not_identifiable.append({"name": f"inertia change, counter-masses of DoF {dof}",
                                         "why": note})
        if unb is None:
            out.not_identifiable.append({
                "name": f"predicted_after.dof{dof}",
                "why": f"no usable unbalanced profile runs of DoF {dof}: the reduction has no "
                       "measured unbalanced reference"})
        else:
            fs, ms = reduction_sigmas(est, rec, Ys, theta)
            out.predicted_after[f"dof{dof}"] = {
                "force_reduction": rec.reduction(rec.force_after_n, rec.unbalanced_force_n),
                "moment_reduction": rec.reduction(rec.moment_after_nm, rec.unbalanced_moment_nm),
                "force_reduction_sigma": fs, "moment_reduction_sigma": ms}
    return out


def reduction_sigmas(est: Estimate, rec: DofRecommendation, Ys: list[np.ndarray],
                     theta: dict[str, np.ndarray], samples: int = 200, seed: int = 0
                     ) -> tuple[float, float]:
    """Standard deviations of the predicted reductions after the change: the estimate's
    covariance sampled (both builds), the recommended change held fixed (seeded)."""
    if rec.change is None:
        return float("nan"), float("nan")
    ev, V = np.linalg.eigh(est.cov)
    L = V * np.sqrt(np.clip(ev, 0.0, None))
    draws = est.delta[None, :] + np.random.default_rng(seed).standard_normal(
        (samples, len(ev))) @ L.T
    bb, ub = est.block("balanced"), est.block("unbalanced")
    Yc = np.concatenate(Ys)            # (n, 3, 20)
    # linear in the draws: the reactions of every draw in two products
    after = (Yc @ (theta["balanced"] + rec.change))[:, :, None] + Yc @ (
        draws[:, bb] - est.delta[bb]).T
    unb = (Yc @ theta["unbalanced"])[:, :, None] + Yc @ (draws[:, ub] - est.delta[ub]).T
    red_f = 1 - (np.max(np.hypot(after[:, 0], after[:, 1]), axis=0)
                 / np.max(np.hypot(unb[:, 0], unb[:, 1]), axis=0))
    red_m = 1 - np.max(np.abs(after[:, 2]), axis=0) / np.max(np.abs(unb[:, 2]), axis=0)
    return float(np.std(red_f)), float(np.std(red_m))


def format_text(res: Identification) -> str:
    """Human-readable report."""
    lines = [f"identification of campaign {res.campaign}: {len(res.runs)} profile runs used"]
    est = res.estimate
    if est is not None:
        lines.append(f"  samples {est.samples}, rank {est.rank} of {len(est.names)}, condition "
                     f"{est.condition:.3g}, residual RMS Fx {est.residual_rms['fx']:.3f} N, "
                     f"Fy {est.residual_rms['fy']:.3f} N, Mz {est.residual_rms['mz']:.4f} N m "
                     f"(correlation inflation {est.correlation_inflation:.1f})")
    if res.recommendations:
        lines.append("")
        lines.append("recommendation (point mass at the counter-mass' design distance; angle off "
                     "the link, counter-clockwise):")
        for rec in res.recommendations:
            for c in rec.changes:
                if res.verdict(c.dof, c.name) == LEAVE:
                    e = next(x for x in res.counter_mass_errors
                             if x["dof"] == c.dof and x["name"] == c.name)
                    lines.append(f"  DoF {c.dof} {c.name:7s}: leave as is (error "
                                 f"{e['error_kg'] * 1e3:+.1f} +- {e['sigma_kg'] * 1e3:.1f} g, "
                                 f"within {LEAVE_SIGMAS:g} sigma of zero)")
                    continue
                verb = "add" if c.delta_mass_kg >= 0 else "remove"
                lines.append(
                    f"  DoF {c.dof} {c.name:7s}: {verb} {abs(c.delta_mass_kg) * 1e3:7.1f} +- "
                    f"{c.sigma_kg * 1e3:.1f} g at {c.position_m:.3f} m, angle "
                    f"{c.angle_deg:+6.1f} +- {c.sigma_angle_deg:.1f} deg, inertia "
                    f"{c.delta_inertia_kgm2:+.2e} +- {c.sigma_inertia_kgm2:.1e} kg m^2")
            lines.extend(f"  note: {n}" for n in rec.notes)
            red = res.predicted_after.get(f"dof{rec.dof}")
            lines.append(
                f"  DoF {rec.dof} predicted peak |F| {rec.force_before_n:.3f} -> "
                f"{rec.force_after_n:.3f} N, |Mz| {rec.moment_before_nm:.4f} -> "
                f"{rec.moment_after_nm:.4f} N m"
                + (f"; reductions after: force {red['force_reduction']:.2%}, moment "
                   f"{red['moment_reduction']:.2%}" if red else ""))
    if res.counter_mass_errors:
        lines.append("")
        lines.append("counter-mass errors against the design (balanced minus unbalanced):")
        for e in res.counter_mass_errors:
            lines.append(f"  DoF {e['dof']} {e['name']:7s}: {e['error_kg'] * 1e3:+7.1f} +- "
                         f"{e['sigma_kg'] * 1e3:.1f} g  -> {e['verdict']}")
        names = res.correlations.get("names", [])
        if names:
            lines.append("  correlations: " + "; ".join(
                f"{names[i].split('.')[1]} {names[i].split('.')[2]} / "
                f"{names[j].split('.')[1]} {names[j].split('.')[2]} "
                f"{res.correlations['matrix'][i][j]:+.2f}"
                for i in range(len(names)) for j in range(i + 1, len(names))))
    if res.identified:
        lines.append("")
        lines.append("identified:")
        for item in res.identified:
            lines.append(f"  {item['parameter']:58s} {item['value']:+.6g} +- {item['sigma']:.2g}")
    if res.not_identifiable:
        lines.append("")
        lines.append("not identifiable:")
        for item in res.not_identifiable:
            lines.append(f"  {item['name']}: {item['why']}")
    return "\n".join(lines)
