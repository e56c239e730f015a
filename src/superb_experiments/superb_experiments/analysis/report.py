"""Reports of a campaign: the JSON document, Markdown tables and CSV files."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from superb_experiments.analysis.campaign import CampaignResult
from superb_experiments.analysis.result import STATUS_OK, RunResult
from superb_experiments.analysis.settling import NOT_SETTLED, Settling

RUN_COLUMNS = ("id", "dof", "build", "kind", "peak_tip_accel_g", "planned_peak_tip_accel_g",
               "max_force_n", "max_moment_nm", "max_force_raw_n", "max_moment_raw_nm",
               "max_force_filtered_n", "max_moment_filtered_nm", "rms_force_n", "rms_moment_nm",
               "model_max_force_n", "model_max_moment_nm", "residual_rms_force_n",
               "residual_rms_moment_nm", "saturated", "saturated_samples", "lost_samples",
               "gaps", "samples", "settling_force_s", "settling_moment_s", "settling_tip_s",
               "status", "aborted", "stop_reason")
RED_COLUMNS = ("dof", "peak_tip_accel_g", "force_reduction", "moment_reduction",
               "model_force_reduction", "model_moment_reduction", "saturated", "balanced",
               "unbalanced", "force_reduction_range", "moment_reduction_range", "excluded")


def _clean(v: Any) -> Any:
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


def to_json(res: CampaignResult) -> dict[str, Any]:
    """The document of issue 7: runs, reductions, sweeps (plus errors and per-run details)."""
    runs = []
    for r in res.runs:
        s = r.summary()
        if s.get("sweep") and r.sweep is not None:
            s["sweep"] = {k: v for k, v in s["sweep"].items() if k != "channels"} | {
                "peaks_hz": {c: v["peaks_hz"] for c, v in r.sweep["channels"].items()}}
        s["aborted"] = r.status != STATUS_OK
        runs.append(s)
    runs += [k.summary() for k in res.skipped]  # unusable runs whose bag does not analyse
    return _clean({"runs": runs, "reductions": [x.summary() for x in res.reductions],
                   "sweeps": res.sweeps, "errors": res.errors,
                   "baseline_runs": [r.id for r in res.baseline_runs]})


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.1f} %"


def _settle_time(s: Settling | None) -> str:
    if s is None or s.status not in (NOT_SETTLED, "settled"):
        return "-"
    return "not settled" if s.time_s is None else f"{s.time_s:.3f}"


def _settle_band(s: Settling | None, scale: float = 1.0) -> str:
    if s is None or s.band is None:
        return "-"
    return f"{s.band * scale:.3g}" + (" (noise)" if s.band_from == "noise" else "")


def settling_table(runs: list[RunResult]) -> list[str]:
    """Markdown lines of the settling table (docs/analysis.md, "Settling")."""
    out = ["## Settling after the motion", "",
           "From the end of the motion window to the last exit from the band; \"not settled\": "
           "the recording ended first. Band: the larger of 3x the noise RMS at rest "
           "(\"(noise)\") and 5 % of the peak; tip: of 1 % of the travel and 0.1 mm.", "",
           "| run | abs F [s] | band F [N] | abs Mz [s] | band Mz [N m] | tip [s] | "
           "band tip [mm] | recorded after the motion [s] |",
           "|---|---|---|---|---|---|---|---|"]
    for r in runs:
        f, m, tip = (r.settling.get(k) for k in ("force", "moment", "tip"))
        after = f.recorded_after_s if f is not None else None
        rid = r.id if r.status == STATUS_OK else f"{r.id} ({r.status.upper()})"
        out.append("| " + " | ".join((
            rid, _settle_time(f), _settle_band(f), _settle_time(m), _settle_band(m),
            _settle_time(tip), _settle_band(tip, 1e3), _fmt(after))) + " |")
    return out


def markdown(res: CampaignResult) -> str:
    out = ["## Runs", "",
           "| run | DoF | build | peak tip acc. [g] | max abs F [N] | max abs Mz [N m] | "
           "model F [N] | model Mz [N m] | RMS residual F [N] | saturated | lost samples |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in res.runs:
        rid = r.id if r.status == STATUS_OK else f"{r.id} ({r.status.upper()})"
        out.append("| " + " | ".join(_fmt(x) for x in (
            rid, r.dof, r.build, r.peak_tip_accel_g, r.max_force_n, r.max_moment_nm,
            r.model_max_force_n, r.model_max_moment_nm, r.residual_rms_force_n, r.saturated,
            r.lost_samples)) + " |")
    for k in res.skipped:
        out.append(f"| {k.id} ({k.status.upper()}) | " + " | ".join(["-"] * 10) + " |")
    if res.runs:
        out += ["", *settling_table(res.runs)]
    out += ["", "## Reductions (1 - balanced / unbalanced)", "",
            "Means of the maxima of every completed run of a build (repetitions and retries "
            "alike); the range is over every balanced/unbalanced pair.", "",
            "| DoF | peak tip acc. [g] | force | moment | model force | model moment | runs "
            "(bal/unbal) | force range | note |",
            "|---|---|---|---|---|---|---|---|---|"]
    for x in res.reductions:
        notes = ["unbalanced saturated: lower bound"] if x.saturated else []
        if x.excluded:
            notes.append("excluded (not completed): " + ", ".join(x.excluded))
        rng = ("-" if x.force_reduction_range is None else
               f"{_pct(x.force_reduction_range[0])} .. {_pct(x.force_reduction_range[1])}")
        out.append(f"| {x.dof} | {_fmt(x.peak_tip_accel_g)} | {_pct(x.force_reduction)} | "
                   f"{_pct(x.moment_reduction)} | {_pct(x.model_force_reduction)} | "
                   f"{_pct(x.model_moment_reduction)} | {len(x.balanced)}/{len(x.unbalanced)} | "
                   f"{rng} | {'; '.join(notes)} |")
    excluded = [(r.id, r.status, r.stop_reason) for r in res.excluded] + [
        (k.id, k.status, k.stop_reason) for k in res.skipped]
    if excluded:
        out += ["", "## Runs left out of the reductions", ""] + [
            f"- {i}: {st} (stop reason: {why or 'none'})" for i, st, why in excluded]
    if res.sweeps:
        out += ["", "## Frequency sweeps", "", "| run | DoF | eigenfrequencies [Hz] | input |",
                "|---|---|---|---|"]
        for s in res.sweeps:
            fr = ", ".join(f"{f:.1f}" for f in s["eigenfrequencies_hz"]) or "none found"
            out.append(f"| {s['id']} | {s['dof']} | {fr} | {s['source']} |")
    if res.errors:
        out += ["", "## Errors", ""] + [f"- {e}" for e in res.errors]
    run_notes = [(r.id, n) for r in res.runs for n in r.notes]
    if run_notes:
        out += ["", "## Notes", ""] + [f"- {i}: {n}" for i, n in run_notes]
    return "\n".join(out) + "\n"


def write_csv(res: CampaignResult, folder: str | Path) -> list[Path]:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    with (folder / "runs.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(RUN_COLUMNS)
        for r in res.runs:
            w.writerow([r.status != STATUS_OK if c == "aborted" else getattr(r, c)
                        for c in RUN_COLUMNS])
        for k in res.skipped:
            row = k.summary()
            w.writerow([row.get(c) for c in RUN_COLUMNS])
    written.append(folder / "runs.csv")
    with (folder / "reductions.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(RED_COLUMNS)
        for x in res.reductions:
            w.writerow([" ".join(v) if isinstance(v := getattr(x, c), list) else v
                        for c in RED_COLUMNS])
    written.append(folder / "reductions.csv")
    if res.sweeps:
        with (folder / "sweeps.csv").open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(("id", "dof", "eigenfrequencies_hz"))
            for s in res.sweeps:
                w.writerow((s["id"], s["dof"], " ".join(f"{f:.2f}" for f in
                                                        s["eigenfrequencies_hz"])))
        written.append(folder / "sweeps.csv")
    return written
