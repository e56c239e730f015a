"""The report's tables: the campaign, the run log, the reductions, the comparison with a
baseline, the settling times and the problems (each returns a ``<section>``)."""

from __future__ import annotations

import re
from pathlib import Path

from superb_experiments.analysis.result import STATUS_OK
from superb_experiments.report.build import Report
from superb_experiments.report.html import attrs, cell, esc, facts, fmt, num, pct, section, table
from superb_experiments.report.provenance import PROFILE_SETTINGS

RETRY = re.compile(r"-retry(\d+)$")


def _list(values: list[object]) -> str:
    if not values:
        return '<span class="muted">unknown</span>'
    return esc(", ".join(fmt(v) for v in values))


def campaign_section(rep: Report, sid: str = "campaign") -> str:
    info = rep.info
    plants = info.unique("as_built")
    plant = ("; ".join(f"<code>{esc(n)}</code> (sha256 <code>{esc(h[:16])}</code>…)"
                       for n, h in plants) if plants
             else '<span class="muted">none recorded (a real rig, or recorded without '
                  "sim_rig)</span>")
    o = rep.options
    items = [("campaign", f"<code>{esc(info.name)}</code> ({esc(info.path)})"),
             ("plan", _list([info.plan] if info.plan else [])),
             ("description", _list([info.description] if info.description else [])),
             ("started", _list([info.started] if info.started else [])),
             ("finished", _list([info.finished] if info.finished else [])),
             ("git commit", _list(info.unique("git_commit"))),
             ("software version", _list(info.unique("software_version"))),
             ("host", _list(info.unique("host"))),
             ("simulated plant (as-built)", plant),
             ("analysis", esc(f"model {o.model_params}; low-pass "
                              + (f"{o.lowpass_hz:g} Hz" if o.lowpass_hz > 0 else "none (raw)")
                              + f"; tare {o.tare_s:g} s; window -{o.pre_s:g} s / +{o.post_s:g} s;"
                              f" sweep coherence gate {o.sweep_min_coherence:g}"))]
    settings = info.settings()
    limits = [label for key, label in PROFILE_SETTINGS[1:] if label in settings]
    body = [facts(items), "<h3>Settings of the runs (run.yaml)</h3>",
            facts(((k, esc(", ".join(fmt(v) for v in vals))) for k, vals in settings.items()),
                  "wide") if settings else '<p class="muted">none recorded</p>']
    if not limits:
        body.append('<p class="note">No velocity, acceleration or jerk limit in the runs\' '
                    "profiles: each profile is set by its planned peak tip acceleration (the "
                    "planner's peak torque per run is in the run log). The drives' own limits "
                    "are drive_node's parameters, which the bags do not hold.</p>")
    if info.notes:
        body.append('<p class="note">' + "<br>".join(esc(n) for n in info.notes) + "</p>")
    return section(sid, f"Campaign {info.name}", body)


def _attempt(rep: Report, run_id: str) -> tuple[int, str]:
    a = rep.info.attempts_of(run_id)
    if a is not None:
        return a.attempt, a.message
    m = RETRY.search(run_id)
    return (int(m.group(1)) + 1 if m else 1), ""


def runlog_section(rep: Report, sid: str = "runlog") -> str:
    res = rep.analysis
    rows = []
    for r in res.runs:
        attempt, message = _attempt(rep, r.id)
        rec = rep.info.record_at(r.path)
        torque = rec.planned_torque_nm if rec is not None else None
        ratio = (r.peak_tip_accel_g / r.planned_peak_tip_accel_g
                 if r.peak_tip_accel_g is not None and r.planned_peak_tip_accel_g else None)
        rows.append((attrs(run=r.id, status=r.status) + ("" if r.status == STATUS_OK
                                                         else ' class="bad"'), [
            cell(r.id), num(r.dof, "dof"), cell(f"{r.build} {r.kind}"),
            cell(r.status, "status"), num(attempt, "attempt"), cell(r.stop_reason, "stop_reason"),
            cell(message), num(r.lost_samples, "lost_samples"), num(r.gaps, "gaps"),
            num(r.saturated, "saturated", "yes " + str(r.saturated_cells) if r.saturated
                else "no"),
            num(r.planned_peak_tip_accel_g, "planned_peak_tip_accel_g"),
            num(r.peak_tip_accel_g, "peak_tip_accel_g", fmt(r.peak_tip_accel_g)
                + (f" ({pct(ratio)})" if ratio is not None else "")),
            num(torque, "planned_torque_nm")]))
    for k in res.skipped:
        attempt, message = _attempt(rep, k.id)
        rows.append((attrs(run=k.id, status=k.status) + ' class="bad"', [
            cell(k.id), cell(None), cell(None), cell(k.status, "status"),
            num(attempt, "attempt"), cell(k.stop_reason, "stop_reason"),
            cell(message or f"bag not analysable: {k.error}"), *[cell(None)] * 6]))
    seen = {Path(r.path) for r in res.runs} | {Path(k.path) for k in res.skipped}
    for rec in rep.info.records:
        if Path(rec.path) in seen:
            continue
        why = next((e for e in res.errors if rec.path in e), "not analysed")
        rows.append((attrs(run=rec.run_id, status="unreadable") + ' class="bad"', [
            cell(rec.run_id), cell(None), cell(None), cell("unreadable", "status"),
            cell(None), cell(rec.stop_reason, "stop_reason"), cell(why), *[cell(None)] * 6]))
    head = ("run", "DoF", "build, kind", "status", "attempt", "stop reason",
            "campaign message", "lost samples", "gaps", "saturated", "planned peak [g]",
            "measured peak [g] (of planned)", "planned peak torque [N m]")
    note = ('<p class="note">Every bag of the campaign, in order. Only runs with status '
            "<code>ok</code> enter the reductions; a retry is the attempt after a failed one "
            "(its failed bag is listed too). Peak tip acceleration measured from the recorded "
            "joint states through the model.</p>")
    return section(sid, "Run log", [note, table(head, rows, "runlog")])


def reductions_table(rep: Report) -> str:
    thesis = rep.thesis_force_reduction
    head = ["DoF", "planned peak [g]", "measured peak [g]", "force", "moment", "model force",
            "model moment", "force range (pairs)", "runs bal / unbal"]
    if thesis:
        head.append("thesis measured force")
    head.append("note")
    rows = []
    for x in rep.reductions:
        notes = ["unbalanced saturated: lower bound"] if x.saturated else []
        if x.excluded:
            notes.append("not completed, left out: " + ", ".join(x.excluded))
        rng = x.force_reduction_range
        cells = [num(x.dof, "dof"), num(x.peak_tip_accel_g, "peak_tip_accel_g"),
                 num(x.measured_peak_tip_accel_g, "measured_peak_tip_accel_g"),
                 num(x.force_reduction, "force_reduction", pct(x.force_reduction)),
                 num(x.moment_reduction, "moment_reduction", pct(x.moment_reduction)),
                 num(x.model_force_reduction, "model_force_reduction",
                     pct(x.model_force_reduction)),
                 num(x.model_moment_reduction, "model_moment_reduction",
                     pct(x.model_moment_reduction)),
                 cell("–" if rng is None else f"{pct(rng[0])} .. {pct(rng[1])}"),
                 cell(f"{', '.join(x.balanced)} / {', '.join(x.unbalanced)}")]
        if thesis:
            t = thesis.get(x.dof)
            cells.append(num(t, "thesis_force_reduction", pct(t)))
        cells.append(cell("; ".join(notes)))
        rows.append((attrs(dof=x.dof, g=repr(x.peak_tip_accel_g)), cells))
    return table(head, rows, "reductions")


def reductions_section(rep: Report, sid: str = "reductions") -> str:
    note = ('<p class="note">Reduction = 1 − mean(balanced maxima) / mean(unbalanced maxima) of '
            "|F| and |M<sub>z</sub>| over each run's analysis window, measured and for the "
            "recorded motion through the nominal model (docs/analysis.md).")
    if rep.thesis_force_reduction:
        note += (" The thesis' measured force reductions (chapter 4, section V: DoF 1 93.6 %, "
                 "DoF 2 97.2 %) stand beside a campaign of its plan.")
    if rep.comparison is not None and rep.comparison.borrowed:
        note += (" Unbalanced runs from the baseline: "
                 + esc(", ".join(rep.comparison.borrowed)) + ".")
    return section(sid, "Shaking force and moment reductions", [note + "</p>",
                                                                 reductions_table(rep)])


def comparison_section(rep: Report, sid: str = "comparison") -> str:
    cmp = rep.comparison
    assert cmp is not None and rep.baseline is not None
    rows = []
    for key, before, after in cmp.rows:
        cells = [num(key[0], "dof"), num(key[1], "peak_tip_accel_g")]
        for name in ("force_reduction", "moment_reduction"):
            b, a = getattr(before, name), getattr(after, name)
            change = a - b if a is not None and b is not None else None
            cells += [num(b, f"before_{name}", pct(b)), num(a, f"after_{name}", pct(a)),
                      num(change, f"change_{name}",
                          "–" if change is None else f"{100 * change:+.1f} points")]
        rows.append((attrs(dof=key[0], g=repr(key[1])), cells))
    head = ("DoF", "planned peak [g]", f"force, {rep.baseline.info.name}",
            f"force, {rep.info.name}", "change", f"moment, {rep.baseline.info.name}",
            f"moment, {rep.info.name}", "change")
    body = [f'<p class="note">Before: the baseline <code>{esc(rep.baseline.info.name)}</code>; '
            f"after: this campaign <code>{esc(rep.info.name)}</code>. Compared per DoF and "
            "planned peak acceleration.</p>", table(head, rows, "comparison")]
    if cmp.only_campaign or cmp.only_baseline:
        body.append("<h3>Not comparable</h3><ul>"
                    + "".join(f"<li>only in {esc(rep.info.name)}: {esc(x)}</li>"
                              for x in cmp.only_campaign)
                    + "".join(f"<li>only in the baseline {esc(rep.baseline.info.name)}: "
                              f"{esc(x)}</li>" for x in cmp.only_baseline) + "</ul>")
    return section(sid, "Before and after: the baseline against this campaign", body)


def _settle(s: object, scale: float = 1.0) -> tuple[str, str]:
    time = getattr(s, "time_s", None)
    status = getattr(s, "status", None)
    band = getattr(s, "band", None)
    shown = ("not settled" if status == "not settled within the recording" else
             (f"{time:.3f}" if time is not None else (status or "–")))
    return shown, "–" if band is None else f"{band * scale:.3g}"


def settling_section(rep: Report, sid: str = "settling") -> str:
    rows = []
    for r in rep.analysis.runs:
        if r.kind == "sweep":
            continue
        f, m, t = (r.settling.get(k) for k in ("force", "moment", "tip"))
        (fs, fb), (ms, mb), (ts, tb) = _settle(f), _settle(m), _settle(t, 1e3)
        rows.append((attrs(run=r.id), [
            cell(r.id), num(r.settling_force_s, "settling_force_s", fs), cell(fb),
            num(r.settling_moment_s, "settling_moment_s", ms), cell(mb),
            num(r.settling_tip_s, "settling_tip_s", ts), cell(tb)]))
    head = ("run", "|F| [s]", "band |F| [N]", "|Mz| [s]", "band |Mz| [N m]", "tip [s]",
            "band tip [mm]")
    note = ('<p class="note">From the end of the motion to the last exit from the band '
            "(docs/analysis.md, \"Settling\"); \"not settled\": the recording ended first.</p>")
    return section(sid, "Settling after the motion", [note, table(head, rows, "settling")])


def problems_section(rep: Report, sid: str = "problems") -> str:
    res = rep.analysis
    items = [f"bag not readable: {e}" for e in res.errors]
    items += [f"{k.id}: {k.status} ({k.stop_reason or 'no stop reason'}), bag not analysable: "
              f"{k.error}" for k in res.skipped]
    items += [f"{r.id}: {r.status} (stop reason: {r.stop_reason or 'none'}), left out of the "
              "reductions" for r in res.excluded]
    if rep.identification_error:
        items.append(rep.identification_error)
    notes = [f"{r.id}: {n}" for r in res.runs for n in r.notes]
    body = ['<ul class="problems">' + "".join(f"<li>{esc(i)}</li>" for i in items) + "</ul>"
            if items else '<p class="muted">Every bag read, every run completed.</p>']
    if notes:
        body.append("<h3>Notes of the analysis</h3><ul>"
                    + "".join(f"<li>{esc(n)}</li>" for n in notes) + "</ul>")
    return section(sid, "Problems and notes", body)

