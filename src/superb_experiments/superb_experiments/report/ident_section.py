"""The identification section: which counter-mass to change, by how much and how sure, what the
model predicts after the change, and what the runs could not identify (``identify``'s result,
docs/identification.md)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from superb_experiments.report.build import Report
from superb_experiments.report.html import attrs, cell, esc, facts, num, pct, section, table

if TYPE_CHECKING:
    from superb_experiments.identification.core import Identification


def _recommendations(ident: Identification) -> str:
    rows = []
    for rec in ident.recommendations:
        for c in rec.changes:
            verb = "add" if c.delta_mass_kg >= 0 else "remove"
            rows.append((attrs(dof=c.dof, name=c.name), [
                num(c.dof, "dof"), cell(c.name),
                num(c.delta_mass_kg, "delta_mass_kg",
                    f"{verb} {abs(c.delta_mass_kg) * 1e3:.1f} g"),
                num(c.sigma_kg, "sigma_kg", f"± {c.sigma_kg * 1e3:.1f} g"),
                num(c.position_m, "position_m", f"{c.position_m:.3f}"),
                num(c.angle_deg, "angle_deg", f"{c.angle_deg:+.1f} ± {c.sigma_angle_deg:.1f}"),
                num(c.delta_inertia_kgm2, "delta_inertia_kgm2",
                    f"{c.delta_inertia_kgm2:+.2e} ± {c.sigma_inertia_kgm2:.1e}")]))
    head = ("DoF", "counter-mass", "change", "uncertainty (1σ)", "at [m] from the joint",
            "angle off the link [deg]", "extra inertia [kg m²]")
    return table(head, rows, "counter-masses")


def _predicted(ident: Identification) -> str:
    rows = []
    for rec in ident.recommendations:
        red = ident.predicted_after.get(f"dof{rec.dof}") or {}
        fr, mr = red.get("force_reduction"), red.get("moment_reduction")
        rows.append((attrs(dof=rec.dof), [
            num(rec.dof, "dof"),
            num(rec.force_before_n, "force_before_n"), num(rec.force_after_n, "force_after_n"),
            num(rec.moment_before_nm, "moment_before_nm"),
            num(rec.moment_after_nm, "moment_after_nm"),
            num(fr, "force_reduction", pct(fr)), num(mr, "moment_reduction", pct(mr))]))
    head = ("DoF", "peak |F| now [N]", "peak |F| after [N]", "peak |Mz| now [N m]",
            "peak |Mz| after [N m]", "force reduction after", "moment reduction after")
    return table(head, rows, "predicted-after")


def _not_identifiable(items: list[dict[str, str]]) -> str:
    """One row per reason, naming everything it holds for (``identify``'s order within)."""
    by_why: dict[str, list[str]] = {}
    for i in items:
        by_why.setdefault(i["why"], []).append(i["name"])
    rows = [[cell(why), "<td><ul>" + "".join(f"<li {attrs(name=n)}>{esc(n)}</li>"
                                             for n in names) + "</ul></td>"]
            for why, names in by_why.items()]
    return table(("why", "what"), rows, "not-identifiable")


def identification_section(rep: Report, sid: str = "identification") -> str:
    ident = rep.identification
    if ident is None:
        return section(sid, "Identification", [
            f'<p class="muted">{esc(rep.identification_error or "not run")}</p>'])
    body = []
    est = ident.estimate
    if est is not None:
        rms = est.residual_rms
        body.append(facts([
            ("profile runs used", esc(", ".join(ident.runs))),
            ("fit", esc(f"{est.samples} samples, rank {est.rank} of {len(est.names)}, "
                        f"condition {est.condition:.3g}")),
            ("residual RMS", esc(f"Fx {rms['fx']:.3f} N, Fy {rms['fy']:.3f} N, Mz "
                                 f"{rms['mz']:.4f} N m (correlation inflation "
                                 f"{est.correlation_inflation:.1f})"))]))
    body += ["<h3>Recommended counter-mass changes</h3>",
             '<p class="note">A point mass at the counter-mass\' design distance, at an angle '
             "off the link (counter-clockwise), and the extra inertia about its centre of mass; "
             "uncertainties by linear propagation of the fit's covariance.</p>",
             _recommendations(ident),
             "<h3>What the model predicts after the change</h3>",
             '<p class="note">Peaks of the identified balanced build on the recorded balanced '
             "trajectories, now and after the change; reductions against the identified "
             "unbalanced build on the same trajectories.</p>", _predicted(ident),
             "<h3>What could not be identified, and why</h3>",
             _not_identifiable(ident.not_identifiable),
             "<h3>Identified parameters</h3>",
             table(("parameter", "value", "σ"), [
                 (attrs(parameter=i["parameter"]), [cell(i["parameter"]),
                                                     num(i["value"], "value"),
                                                     num(i["sigma"], "sigma")])
                 for i in ident.identified], "identified")]
    return section(sid, "Identification: which counter-mass to change", body)
