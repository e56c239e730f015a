"""Everything the report shows, computed once: the campaign's files, its analysis, its
identification and, with a baseline, the comparison (numpy only, no ROS).

The analysis is ``analyze_campaign`` with the report's options: the same document as
``analyze --json`` with those options. The identification is ``identify`` on the runs of that
same analysis (``select_runs``): the same document as ``identify --json`` (its bag reading is
the analysis', and it does not depend on the analysis' low-pass). Each bag is read once.

With a baseline (``--baseline``) the baseline is analysed and identified on its own (the
"before"), and the campaign's reductions borrow the baseline's unbalanced runs only for the
groups it has none of (a campaign after a counter-mass change records the balanced build
only): that is the "after". Groups (DoF, planned acceleration) and sweeps (DoF) found in one
campaign only are listed, not compared.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from superb_experiments.analysis.campaign import (
    CampaignResult,
    Reduction,
    analyze_campaign,
    profile_key,
    reductions,
)
from superb_experiments.analysis.options import AnalysisOptions
from superb_experiments.analysis.result import STATUS_OK
from superb_experiments.report.provenance import CampaignInfo, campaign_info

if TYPE_CHECKING:
    from superb_experiments.identification.core import Identification

#: The thesis' measured force reductions per DoF (chapter 4, section V: DoF 1's below DoF 2's;
#: as_built/thesis.yaml, docs/identification.md), shown beside a campaign of the thesis plan.
#: The thesis gives no measured moment reduction per DoF here: none is shown.
THESIS_FORCE_REDUCTION = {1: 0.936, 2: 0.972}
THESIS_PLAN = "thesis"


class ReportError(ValueError):
    """The campaign cannot be reported (the message says why)."""


GroupKey = tuple[int, float | None]


def group_key(x: Reduction) -> GroupKey:
    g = round(x.peak_tip_accel_g, 2) if x.peak_tip_accel_g is not None else None
    return (x.dof, g)


@dataclass
class Comparison:
    """Baseline ("before") against the campaign ("after"), per comparable group."""

    rows: list[tuple[GroupKey, Reduction, Reduction]]
    only_campaign: list[str] = field(default_factory=list)
    only_baseline: list[str] = field(default_factory=list)
    borrowed: list[str] = field(default_factory=list)  # baseline unbalanced runs used


@dataclass
class Report:
    info: CampaignInfo
    analysis: CampaignResult
    reductions: list[Reduction]           # the campaign's (with a baseline: as compared)
    identification: Identification | None  # None: not available (identification_error)
    identification_error: str | None
    options: AnalysisOptions
    baseline: Report | None = None
    comparison: Comparison | None = None
    thesis_force_reduction: dict[int, float] = field(default_factory=dict)

    @property
    def by_id(self) -> dict[str, Any]:
        return {r.id: r for r in [*self.analysis.runs, *self.analysis.baseline_runs]}


def _identify(res: CampaignResult, name: str, model: str, cutoff_hz: float,
              rcond: float) -> tuple[Identification | None, str | None]:
    try:
        from superb_kinematics.params import load_params

        from superb_experiments.identification.core import identify
        from superb_experiments.identification.data import select_runs
    except ImportError as err:  # the model package missing: the rest is still reported
        return None, f"identification unavailable: {err}"
    params = load_params(model)
    data = select_runs(params, res, cutoff_hz)
    data.campaign = name
    return identify(params, data, rcond=rcond), None


def _compare(own: CampaignResult, base: Report) -> tuple[list[Reduction], Comparison]:
    have_unbalanced = {profile_key(r) for r in own.runs
                       if r.build == "unbalanced" and r.status == STATUS_OK}
    borrow = [b for b in base.analysis.runs
              if b.build == "unbalanced" and profile_key(b) not in have_unbalanced]
    after = reductions(own.runs, borrow)
    used = {u for x in after for u in x.unbalanced}
    before = {group_key(x): x for x in base.reductions}
    after_by = {group_key(x): x for x in after}
    keys = sorted(set(before) | set(after_by), key=lambda k: (k[0], k[1] or 0.0))
    cmp = Comparison(rows=[(k, before[k], after_by[k]) for k in keys
                           if k in before and k in after_by],
                     borrowed=[b.id for b in borrow if b.id in used])
    for k in keys:
        label = f"reduction DoF {k[0]} at {k[1]} g"
        if k not in before:
            cmp.only_campaign.append(label)
        elif k not in after_by:
            cmp.only_baseline.append(label)
    mine = {s["dof"] for s in own.sweeps}
    theirs = {s["dof"] for s in base.analysis.sweeps}
    cmp.only_campaign += [f"sweep of DoF {d}" for d in sorted(mine - theirs)]
    cmp.only_baseline += [f"sweep of DoF {d}" for d in sorted(theirs - mine)]
    return after, cmp


def build_report(path: str | Path, baseline: str | Path | None = None,
                 opts: AnalysisOptions | None = None, cutoff_hz: float = 30.0,
                 rcond: float = 1e-3) -> Report:
    """Read, analyse and identify the campaign at ``path`` (and ``baseline``).

    Raises :class:`ReportError` when the campaign has no completed run (their statuses are
    named) and ``superb_experiments.analysis.BagError`` when ``path`` holds no run at all. A bag
    that does not read is named in ``analysis.errors``; the rest is still reported.
    """
    opts = opts or AnalysisOptions()
    path = Path(path)
    info = campaign_info(path)
    res = analyze_campaign(path, opts=opts)
    if not any(r.status == STATUS_OK for r in res.runs):
        states = [f"{r.id}: {r.status} ({r.stop_reason or 'no stop reason'})" for r in res.runs]
        states += [f"{k.id}: {k.status} ({k.stop_reason or 'no stop reason'})"
                   for k in res.skipped]
        states += [f"not readable: {e}" for e in res.errors]
        raise ReportError(f"{path}: no completed run to report" + (
            ": " + "; ".join(states) if states else ""))
    ident, ident_err = _identify(res, path.resolve().name, opts.model_params, cutoff_hz, rcond)
    out = Report(info=info, analysis=res, reductions=res.reductions, identification=ident,
                 identification_error=ident_err, options=opts)
    if info.plan_name == THESIS_PLAN:
        out.thesis_force_reduction = dict(THESIS_FORCE_REDUCTION)
    if baseline is not None:
        try:
            out.baseline = build_report(baseline, None, opts, cutoff_hz, rcond)
        except ReportError as err:
            raise ReportError(f"baseline: {err}") from err
        out.reductions, out.comparison = _compare(res, out.baseline)
        borrowed = set(out.comparison.borrowed)
        res.baseline_runs = [b for b in out.baseline.analysis.runs if b.id in borrowed]
    return out
