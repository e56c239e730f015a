"""Campaign analysis: find the runs, analyse each, match balanced with unbalanced, reductions.

Runs match when they have the same DoF and profile: the planned peak tip acceleration (rounded
to 0.01 g; the measured one rounded to 0.1 g when none is planned) and the start pose (rounded to
1 mrad). With a baseline (``--baseline``), the unbalanced runs of the baseline folder join those
of the campaign; its balanced runs are ignored. Repetitions of one build are averaged (mean of
their maxima) before the reduction 1 - balanced / unbalanced is taken; measured and
model-predicted reductions use the same runs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from superb_experiments.analysis.bagsource import BagError, is_run_dir
from superb_experiments.analysis.run import AnalysisOptions, RunResult, analyze_run


@dataclass
class Reduction:
    dof: int
    peak_tip_accel_g: float
    balanced: list[str]
    unbalanced: list[str]
    force_reduction: float
    moment_reduction: float
    model_force_reduction: float | None
    model_moment_reduction: float | None
    measured_peak_tip_accel_g: float | None
    saturated: bool               # an unbalanced run saturated: its maxima are lower bounds

    def summary(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class CampaignResult:
    runs: list[RunResult]
    reductions: list[Reduction]
    sweeps: list[dict[str, Any]]
    errors: list[str] = field(default_factory=list)
    baseline_runs: list[RunResult] = field(default_factory=list)


def discover_runs(path: str | Path) -> list[Path]:
    """Run folders under ``path``: the folder itself, its children, or grandchildren."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such run or campaign folder")
    if is_run_dir(path):
        return [path]
    runs = sorted(p for p in path.iterdir() if is_run_dir(p))
    if not runs:
        runs = sorted(q for p in path.iterdir() if p.is_dir() for q in p.iterdir()
                      if is_run_dir(q))
    if not runs:
        raise BagError(f"{path}: no runs found (a run folder holds a bag's metadata.yaml "
                       "and run.yaml)")
    return runs


def profile_key(r: RunResult) -> tuple[Any, ...]:
    g = r.planned_peak_tip_accel_g
    g_key = round(g, 2) if g is not None else (round(r.peak_tip_accel_g, 1)
                                               if r.peak_tip_accel_g is not None else None)
    st = r.profile.get("start_theta") if isinstance(r.profile, dict) else None
    st_key = tuple(round(float(x), 3) for x in st) if st is not None else None
    return (r.dof, g_key, st_key)


def _ratio(b: float | None, u: float | None) -> float | None:
    if b is None or u is None or not u > 0:
        return None
    return float(1.0 - b / u)


def reductions(runs: Sequence[RunResult],
               baseline: Sequence[RunResult] = ()) -> list[Reduction]:
    """Reductions of the matched groups; ``baseline`` runs contribute unbalanced runs only."""
    groups: dict[tuple[Any, ...], dict[str, list[RunResult]]] = {}
    for r in [*runs, *(b for b in baseline if b.build == "unbalanced")]:
        if r.kind != "profile" or r.build not in ("balanced", "unbalanced"):
            continue
        groups.setdefault(profile_key(r), {"balanced": [], "unbalanced": []})[r.build].append(r)
    out = []
    for key, g in sorted(groups.items(), key=lambda kv: (kv[0][0] or 0, kv[0][1] or 0)):
        bal, unb = g["balanced"], g["unbalanced"]
        if not bal or not unb:
            continue

        def mean(rs: list[RunResult], attr: str) -> float | None:
            vals = [getattr(r, attr) for r in rs]
            return None if any(v is None for v in vals) else float(np.mean(vals))

        meas_g = mean(bal + unb, "peak_tip_accel_g")
        out.append(Reduction(
            dof=int(key[0]), peak_tip_accel_g=float(key[1]) if key[1] is not None else meas_g,
            balanced=[r.id for r in bal], unbalanced=[r.id for r in unb],
            force_reduction=_ratio(mean(bal, "max_force_n"), mean(unb, "max_force_n")),
            moment_reduction=_ratio(mean(bal, "max_moment_nm"), mean(unb, "max_moment_nm")),
            model_force_reduction=_ratio(mean(bal, "model_max_force_n"),
                                         mean(unb, "model_max_force_n")),
            model_moment_reduction=_ratio(mean(bal, "model_max_moment_nm"),
                                          mean(unb, "model_max_moment_nm")),
            measured_peak_tip_accel_g=meas_g, saturated=any(r.saturated for r in unb)))
    return out


def analyze_campaign(path: str | Path, baseline: str | Path | None = None,
                     opts: AnalysisOptions | None = None,
                     progress: Callable[[str], None] | None = None) -> CampaignResult:
    """Analyse every run under ``path`` (and ``baseline``); bad runs are listed in ``errors``."""
    opts = opts or AnalysisOptions()
    errors: list[str] = []

    def _all(p: str | Path) -> list[RunResult]:
        out = []
        for run_dir in discover_runs(p):
            if progress:
                progress(str(run_dir))
            try:
                out.append(analyze_run(run_dir, opts))
            except BagError as err:
                errors.append(str(err))
        return out

    runs = _all(path)
    base = _all(baseline) if baseline is not None else []
    sweeps = [{"dof": r.dof, "id": r.id, "build": r.build,
               "eigenfrequencies_hz": r.sweep["eigenfrequencies_hz"],
               "source": r.sweep.get("source")} for r in runs if r.sweep is not None]
    return CampaignResult(runs=runs, reductions=reductions(runs, base), sweeps=sweeps,
                          errors=errors, baseline_runs=base)
