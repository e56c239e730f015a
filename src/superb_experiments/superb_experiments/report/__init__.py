"""The campaign report: one self-contained HTML page of a campaign (docs/report.md).

Modules: ``provenance`` (what the campaign's files say: plan, dates, commit, as-built, settings,
attempts), ``build`` (the analysis, identification and baseline comparison, computed once),
``figures`` (inline SVG, matplotlib), ``html`` (escaping, tables, the page), ``tables``,
``figure_sections`` and ``ident_section`` (the sections), ``render`` (the page), ``cli``
(``report``). No ROS: only the bags and the files beside them are read.
"""

from superb_experiments.report.build import Report, ReportError, build_report
from superb_experiments.report.render import render, section_ids

__all__ = ["Report", "ReportError", "build_report", "render", "section_ids"]
