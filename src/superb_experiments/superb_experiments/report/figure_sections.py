"""The report's figure sections: the reactions of each matched pair (thesis figures 10-12) and
the Bode plots of the sweeps (appendix F); with a baseline, before and after side by side."""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

from superb_experiments.analysis.result import STATUS_OK, RunResult
from superb_experiments.report.build import GroupKey, Report, group_key
from superb_experiments.report.figures import bode_svg, reactions_svg
from superb_experiments.report.html import attrs, cell, esc, num, pct, section, table

#: a trusted frequency range must span at least this many Welch bins (isolated bins are noise)
MIN_TRUSTED_BINS = 3


def _prefix(*parts: object) -> str:
    return re.sub(r"[^A-Za-z0-9-]+", "-", "-".join(str(p) for p in parts)).strip("-")


def _figure(svg: str, caption: str, **data: object) -> str:
    return (f"<figure {attrs(**data)}>{svg}<figcaption>{caption}</figcaption></figure>")


def _pair_figures(rep: Report, sid: str, lowpass_hz: float) -> dict[GroupKey, str]:
    by_id = rep.by_id
    out = {}
    for x in rep.reductions:
        runs = [by_id[x.unbalanced[0]], by_id[x.balanced[0]]]
        key = group_key(x)
        svg = reactions_svg(runs, _prefix(sid, "dof", x.dof, key[1]), lowpass_hz)
        settle = "; ".join(
            f"{r.build} |F| settles in " + (f"{r.settling_force_s:.3f} s"
                                           if r.settling_force_s is not None else "–")
            for r in runs)
        cap = (f"<b>{esc(rep.info.name)}</b>: DoF {x.dof}, planned {esc(key[1])} g "
               f"(measured {x.measured_peak_tip_accel_g or float('nan'):.2f} g): force reduction "
               f"{pct(x.force_reduction)} (model {pct(x.model_force_reduction)}), moment "
               f"{pct(x.moment_reduction)} (model {pct(x.model_moment_reduction)}). Runs "
               f"{esc(runs[0].id)} (unbalanced, solid / dotted model) and {esc(runs[1].id)} "
               f"(balanced, dashed / dash-dot model); {esc(settle)}.")
        out[key] = _figure(svg, cap, pair=f"dof{x.dof}-{key[1]}")
    return out


def _single_figures(rep: Report, sid: str, lowpass_hz: float) -> list[str]:
    paired = {i for x in rep.reductions for i in [*x.balanced, *x.unbalanced]}
    out = []
    for r in rep.analysis.runs:
        if r.kind == "sweep" or r.id in paired or r.status != STATUS_OK:
            continue
        svg = reactions_svg([r], _prefix(sid, r.id), lowpass_hz)
        g = f"{r.peak_tip_accel_g:.2f} g measured" if r.peak_tip_accel_g is not None else ""
        out.append(_figure(svg, f"<b>{esc(rep.info.name)}</b>: {esc(r.id)}, DoF {r.dof}, "
                           f"{esc(r.build)}, {esc(g)} (no matching run of the other build).",
                           run=r.id))
    return out


def reactions_section(rep: Report, sid: str = "reactions") -> str:
    lp = rep.options.lowpass_hz
    mine = _pair_figures(rep, sid, lp)
    note = ('<p class="note">|F| = hypot(F<sub>x</sub>, F<sub>y</sub>) and M<sub>z</sub> on the '
            "base about the load-cell reference point, 1 ms means of the tared load cells"
            + (f" low-passed at {lp:g} Hz" if lp > 0 else "")
            + ", against the time from the motion's start; the model is the nominal rigid "
            "body for the recorded motion.</p>")
    body = [note]
    if rep.baseline is not None:
        theirs = _pair_figures(rep.baseline, sid + "-baseline", lp)
        for key in sorted(set(mine) | set(theirs), key=lambda k: (k[0], k[1] or 0.0)):
            if key in mine and key in theirs:
                body.append(f'<div class="pair">{theirs[key]}{mine[key]}</div>')
            else:
                body.append(mine.get(key) or theirs[key])
    else:
        body += list(mine.values())
    body += _single_figures(rep, sid, lp)
    return section(sid, "Reactions against time (balanced and unbalanced)", body)


def trusted_ranges(f: np.ndarray, coh: np.ndarray, gate: float) -> list[tuple[float, float]]:
    """Frequency ranges (Hz) where the coherence is at least ``gate`` for at least
    MIN_TRUSTED_BINS consecutive bins."""
    good = np.flatnonzero(coh >= gate)
    if good.size == 0:
        return []
    out = []
    for seg in np.split(good, np.flatnonzero(np.diff(good) > 1) + 1):
        if seg.size >= MIN_TRUSTED_BINS:
            out.append((float(f[seg[0]]), float(f[seg[-1]])))
    return out


def _trust_text(r: RunResult, gate: float) -> str:
    sw = r.sweep or {}
    lo, hi = sw.get("band_hz", [0.0, np.inf])
    parts = []
    for c, ch in sw.get("channels", {}).items():
        sel = (ch["f"] >= lo) & (ch["f"] <= hi)
        rng = trusted_ranges(ch["f"][sel], ch["coherence"][sel], gate)
        parts.append(f"{c}: " + (", ".join(f"{a:.0f}–{b:.0f} Hz" for a, b in rng) or "nowhere"))
    return "; ".join(parts)


def _bode_figures(rep: Report, sid: str) -> dict[int, list[str]]:
    gate = rep.options.sweep_min_coherence
    out: dict[int, list[str]] = {}
    for r in rep.analysis.runs:
        if r.kind != "sweep" or not r.sweep or r.status != STATUS_OK or r.dof is None:
            continue
        sw = r.sweep
        modes = ", ".join(f"{f:.1f} Hz" for f in sw.get("eigenfrequencies_hz", [])) or "none"
        cap = (f"<b>{esc(rep.info.name)}</b>: sweep {esc(r.id)}, DoF {r.dof} ({esc(r.build)}): "
               f"H1 from the actuator acceleration ({esc(sw.get('source'))}) to F<sub>x</sub>, "
               f"F<sub>y</sub>, M<sub>z</sub>; eigenfrequencies {esc(modes)}. Coherence at "
               f"least {gate:g} (trusted) only in {esc(_trust_text(r, gate))}; elsewhere the "
               "curves are faint and the band shaded where no channel is trusted, the phase "
               "there wrapped to ±180°."
               + "".join(f" {esc(n)}." for n in sw.get("notes", [])))
        out.setdefault(r.dof, []).append(
            _figure(bode_svg(r, _prefix(sid, r.id), gate), cap, sweep=r.id))
    return out


def _sweep_rows(rep: Report) -> list[tuple[str, Sequence[str]]]:
    rows: list[tuple[str, Sequence[str]]] = []
    for s in rep.analysis.sweeps:
        fr = s["eigenfrequencies_hz"]
        rows.append((attrs(run=s["id"]), [
            cell(s["id"]), num(s["dof"], "dof"),
            f'<td class="num" data-key="eigenfrequencies_hz" data-value="{esc(repr(fr))}">'
            + esc(", ".join(f"{f:.1f}" for f in fr) or "none found") + "</td>",
            cell(s["source"])]))
    return rows


def sweeps_section(rep: Report, sid: str = "sweeps") -> str:
    mine = _bode_figures(rep, sid)
    body = [table(("run", "DoF", "eigenfrequencies [Hz]", "input"), _sweep_rows(rep), "sweeps")]
    if rep.baseline is not None:
        theirs = _bode_figures(rep.baseline, sid + "-baseline")
        for dof in sorted(set(mine) | set(theirs)):
            if dof in mine and dof in theirs:
                body.append(f'<div class="pair">{theirs[dof][0]}{mine[dof][0]}</div>')
                body += mine[dof][1:]
            else:
                body += mine.get(dof) or theirs[dof]
    else:
        body += [f for figs in mine.values() for f in figs]
    if not mine and rep.baseline is None:
        body.append('<p class="muted">No completed frequency sweep in this campaign.</p>')
    return section(sid, "Frequency sweeps (Bode plots)", body)
