"""The report page: every section in order, and with a baseline its own sections after them."""

from __future__ import annotations

from datetime import UTC, datetime

from superb_experiments.report.build import Report
from superb_experiments.report.figure_sections import reactions_section, sweeps_section
from superb_experiments.report.html import document, esc
from superb_experiments.report.ident_section import identification_section
from superb_experiments.report.tables import (
    campaign_section,
    comparison_section,
    problems_section,
    reductions_section,
    runlog_section,
    settling_section,
)

#: (section id, title in the contents) in page order; "comparison" only with a baseline
SECTIONS = (("campaign", "Campaign"), ("runlog", "Run log"), ("reductions", "Reductions"),
            ("comparison", "Before and after"), ("reactions", "Reactions against time"),
            ("settling", "Settling"), ("sweeps", "Frequency sweeps"),
            ("identification", "Identification"), ("problems", "Problems and notes"))
#: the baseline's own sections (ids prefixed with "baseline-")
BASELINE_SECTIONS = ("campaign", "runlog", "reductions", "settling", "identification",
                     "problems")


def section_ids(with_baseline: bool = False) -> list[str]:
    """The ids of the sections :func:`render` writes, in order (for a report with a
    baseline, or without)."""
    ids = [s for s, _ in SECTIONS if s != "comparison" or with_baseline]
    if with_baseline:
        ids += [f"baseline-{s}" for s in BASELINE_SECTIONS]
    return ids


def render(rep: Report, generated: datetime | None = None) -> str:
    """The self-contained HTML page of ``rep``."""
    when = (generated or datetime.now(UTC)).strftime("%Y-%m-%d %H:%M UTC")
    title = f"Super-B campaign {rep.info.name}"
    sub = (f" against the baseline <code>{esc(rep.baseline.info.name)}</code>"
           if rep.baseline is not None else "")
    toc = "".join(f'<li><a href="#{s}">{esc(t)}</a></li>' for s, t in SECTIONS
                  if s != "comparison" or rep.baseline is not None)
    if rep.baseline is not None:
        toc += f'<li><a href="#baseline-campaign">Baseline {esc(rep.baseline.info.name)}</a></li>'
    body = [f"<header><h1>{esc(title)}</h1><p class=\"muted\">Report of "
            f"<code>{esc(rep.info.path)}</code>{sub}, written {esc(when)} by "
            "<code>ros2 run superb_experiments report</code> from the bags alone "
            "(docs/report.md).</p><nav><ol>" + toc + "</ol></nav></header>",
            campaign_section(rep), runlog_section(rep), reductions_section(rep)]
    if rep.baseline is not None:
        body.append(comparison_section(rep))
    body += [reactions_section(rep), settling_section(rep), sweeps_section(rep),
             identification_section(rep), problems_section(rep)]
    if rep.baseline is not None:
        b = rep.baseline
        body += [campaign_section(b, "baseline-campaign"), runlog_section(b, "baseline-runlog"),
                 reductions_section(b, "baseline-reductions"),
                 settling_section(b, "baseline-settling"),
                 identification_section(b, "baseline-identification"),
                 problems_section(b, "baseline-problems")]
    return document(title, body)
