"""Campaign analysis: find the runs, analyse each, match balanced with unbalanced, reductions.

Only runs that ended as planned (status ``ok``: see ``result.run_status``) are matched; aborted,
crashed, interrupted and incomplete runs are reported with their status and reason but left out
(``excluded`` of the group). Runs match when they have the same DoF and profile: the planned peak
tip acceleration (rounded to 0.01 g; the measured one rounded to 0.1 g when none is planned) and
the start pose (rounded to 1 mrad). With a baseline (``--baseline``), the unbalanced runs of the
baseline folder join those of the campaign; its balanced runs are ignored. Every usable bag of a
group counts once, whether it is a repetition (``-rNN``), a retry (``-retryK``) or a run of
another campaign: the maxima of one build are averaged before the reduction
1 - mean(balanced) / mean(unbalanced) is taken, and the range over every balanced/unbalanced
pair is reported beside it. Measured and model-predicted reductions use the same runs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from superb_experiments.analysis.bagsource import BagError, is_run_dir
from superb_experiments.analysis.options import AnalysisOptions
from superb_experiments.analysis.result import STATUS_OK, RunResult, run_status
from superb_experiments.analysis.run import analyze_run


@dataclass
class Reduction:
    dof: int
    peak_tip_accel_g: float | None
    balanced: list[str]
    unbalanced: list[str]
    force_reduction: float | None   # None: a maximum is missing in a run of the group
    moment_reduction: float | None
    model_force_reduction: float | None
    model_moment_reduction: float | None
    measured_peak_tip_accel_g: float | None
    saturated: bool               # an unbalanced run saturated: its maxima are lower bounds
    # min, max of 1 - b / u over every (balanced, unbalanced) pair of the group (repetitions)
    force_reduction_range: tuple[float, float] | None = None
    moment_reduction_range: tuple[float, float] | None = None
    excluded: list[str] = field(default_factory=list)  # runs of the group not used (status)

    def summary(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class SkippedRun:
    """A run that is not usable and whose bag could not be analysed either (e.g. aborted early)."""

    id: str
    path: str
    status: str
    stop_reason: str | None
    error: str

    def summary(self) -> dict[str, Any]:
        return {"id": self.id, "path": self.path, "status": self.status,
                "aborted": True, "stop_reason": self.stop_reason, "error": self.error}


@dataclass
class CampaignResult:
    runs: list[RunResult]
    reductions: list[Reduction]
    sweeps: list[dict[str, Any]]
    errors: list[str] = field(default_factory=list)
    baseline_runs: list[RunResult] = field(default_factory=list)
    skipped: list[SkippedRun] = field(default_factory=list)

    @property
    def excluded(self) -> list[RunResult]:
        """Analysed runs left out of the reductions (aborted, crashed, ...)."""
        return [r for r in [*self.runs, *self.baseline_runs] if r.status != STATUS_OK]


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


def _pair_range(bal: list[RunResult], unb: list[RunResult],
                attr: str) -> tuple[float, float] | None:
    vals = [_ratio(getattr(b, attr), getattr(u, attr)) for b in bal for u in unb]
    known = [v for v in vals if v is not None]
    if len(vals) < 2 or len(known) < len(vals):
        return None
    return float(min(known)), float(max(known))


def reductions(runs: Sequence[RunResult], baseline: Sequence[RunResult] = (),
               include_excluded: bool = False) -> list[Reduction]:
    """Reductions of the matched groups; ``baseline`` runs contribute unbalanced runs only.

    Runs whose status is not ``ok`` are left out (named in ``excluded``) unless
    ``include_excluded``.
    """
    groups: dict[tuple[Any, ...], dict[str, list[RunResult]]] = {}
    seen: set[str] = set()
    for r in [*runs, *(b for b in baseline if b.build == "unbalanced")]:
        if r.kind != "profile" or r.build not in ("balanced", "unbalanced"):
            continue
        if r.path in seen:  # the same bag through the campaign and the baseline
            continue
        seen.add(r.path)
        g = groups.setdefault(profile_key(r), {"balanced": [], "unbalanced": [], "excluded": []})
        g[r.build if include_excluded or r.status == STATUS_OK else "excluded"].append(r)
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
            measured_peak_tip_accel_g=meas_g, saturated=any(r.saturated for r in unb),
            force_reduction_range=_pair_range(bal, unb, "max_force_n"),
            moment_reduction_range=_pair_range(bal, unb, "max_moment_nm"),
            excluded=[r.id for r in g["excluded"]]))
    return out


def _skipped(run_dir: Path, err: BagError) -> SkippedRun | None:
    """A run whose bag failed to analyse but whose run.yaml says it was not completed."""
    try:
        doc = yaml.safe_load((run_dir / "run.yaml").read_text()) or {}
    except (OSError, yaml.YAMLError):
        return None
    if not isinstance(doc, dict):
        return None
    stop = doc.get("stop_reason") or None
    status = run_status(stop)
    if status in (STATUS_OK, "incomplete"):
        return None  # a completed (or never closed) run that does not read is an error
    return SkippedRun(id=str(doc.get("run_id") or run_dir.name), path=str(run_dir),
                      status=status, stop_reason=stop, error=str(err))


def analyze_campaign(path: str | Path, baseline: str | Path | None = None,
                     opts: AnalysisOptions | None = None,
                     progress: Callable[[str], None] | None = None,
                     include_excluded: bool = False) -> CampaignResult:
    """Analyse every run under ``path`` (and ``baseline``); bad runs are listed in ``errors``.

    An aborted or crashed run whose bag does not analyse is listed in ``skipped``, not in
    ``errors``: its run.yaml already says why it is unusable.
    """
    opts = opts or AnalysisOptions()
    errors: list[str] = []
    skipped: list[SkippedRun] = []

    def _all(p: str | Path) -> list[RunResult]:
        out = []
        for run_dir in discover_runs(p):
            if progress:
                progress(str(run_dir))
            try:
                out.append(analyze_run(run_dir, opts))
            except BagError as err:
                skip = _skipped(run_dir, err)
                if skip is None:
                    errors.append(str(err))
                else:
                    skipped.append(skip)
        return out

    runs = _all(path)
    base = _all(baseline) if baseline is not None else []
    sweeps = [{"dof": r.dof, "id": r.id, "build": r.build,
               "eigenfrequencies_hz": r.sweep["eigenfrequencies_hz"],
               "source": r.sweep.get("source"), "status": r.status}
              for r in runs if r.sweep is not None
              and (include_excluded or r.status == STATUS_OK)]
    return CampaignResult(runs=runs, reductions=reductions(runs, base, include_excluded),
                          sweeps=sweeps, errors=errors, baseline_runs=base, skipped=skipped)
