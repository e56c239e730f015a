"""Offline analysis of recorded Super-B runs (rosbags only, no ROS running).

Modules, in the order the data passes them: ``bagsource`` (open a run, typed message stream),
``streams`` (the load-cell and joint-state streams, bounded-memory accumulators), ``run`` (the
reading pass of one run), ``window`` (motion and analysis windows, joint-state time axis),
``figures`` (the per-run figures), ``sweep`` (frequency response), ``campaign`` (matching and
reductions), ``report`` (tables, JSON, CSV), ``plots`` (figures, matplotlib); ``options`` and
``result`` hold the settings and the per-run result, ``model`` the adapter to
superb_kinematics, ``truth`` the comparison with another parameter set's reactions (the
as-built truth of the simulated rig). Definitions of every reported figure: docs/analysis.md.

The public API is named in ``__all__``; ``plot_campaign`` is imported on first use (matplotlib
is slow to import and only ``--plots`` needs it).
"""

from __future__ import annotations

from typing import Any

from superb_experiments.analysis.bagsource import BagError, RunSource, open_run
from superb_experiments.analysis.campaign import (
    CampaignResult,
    Reduction,
    SkippedRun,
    analyze_campaign,
)
from superb_experiments.analysis.options import AnalysisOptions
from superb_experiments.analysis.report import markdown, to_json, write_csv
from superb_experiments.analysis.result import STATUS_OK, RunResult, run_status
from superb_experiments.analysis.run import analyze_run

__all__ = [
    "STATUS_OK",
    "AnalysisOptions",
    "BagError",
    "CampaignResult",
    "Reduction",
    "RunResult",
    "RunSource",
    "SkippedRun",
    "analyze_campaign",
    "analyze_run",
    "markdown",
    "open_run",
    "plot_campaign",
    "run_status",
    "to_json",
    "write_csv",
]


def __getattr__(name: str) -> Any:
    if name == "plot_campaign":
        from superb_experiments.analysis.plots import plot_campaign

        return plot_campaign
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
