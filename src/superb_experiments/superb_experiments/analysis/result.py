"""The figures of one run (:class:`RunResult`) and its status from the stop reason."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from superb_experiments.analysis.settling import Settling

#: Run status from the recorder's stop reason (docs/analysis.md, "Run status").
STATUS_OK = "ok"
EXCLUDED_STATUSES = ("aborted", "crashed", "interrupted", "incomplete")


def run_status(stop_reason: str | None) -> str:
    """``ok`` for a run that ended as planned, else why it is not used for the reductions.

    ``aborted`` (``aborted: ...``, ``disk full: ...``), ``crashed`` (recovered by recover_bag),
    ``interrupted`` (recording cut by SIGINT/SIGTERM), ``incomplete`` (no stop reason: the
    recorder never closed the run). Anything else (``completed``, ``stopped``, ...) is ``ok``.
    """
    reason = (stop_reason or "").strip().lower()
    if not reason:
        return "incomplete"
    if reason.startswith("crashed"):
        return "crashed"
    if reason.startswith(("aborted", "disk full")):
        return "aborted"
    if reason.startswith("interrupted"):
        return "interrupted"
    return STATUS_OK


@dataclass
class RunResult:
    """Figures of one run (SI units). ``None``: not available (reason in ``notes``)."""

    id: str
    path: str
    campaign: str
    dof: int | None
    build: str | None
    kind: str
    profile: dict[str, Any]
    planned_peak_tip_accel_g: float | None
    peak_tip_accel_g: float | None
    samples: int
    sample_rate: float
    duration_s: float
    motion_window_s: tuple[float, float] | None
    window_s: tuple[float, float]
    tare_n: tuple[float, float, float]
    max_force_n: float
    max_moment_nm: float
    max_force_raw_n: float
    max_moment_raw_nm: float
    max_force_filtered_n: float | None
    max_moment_filtered_nm: float | None
    rms_force_n: float
    rms_moment_nm: float
    t_max_force_s: float
    t_max_moment_s: float
    saturated: bool
    saturated_samples: int
    saturated_cells: list[int]
    lost_samples: int
    gaps: int
    unflagged_gaps: int
    model_max_force_n: float | None
    model_max_moment_nm: float | None
    residual_rms_force_n: float | None
    residual_rms_moment_nm: float | None
    notes: list[str] = field(default_factory=list)
    stop_reason: str | None = None   # the recorder's (run.yaml, else the bag's last metadata)
    status: str = STATUS_OK          # run_status(stop_reason); not "ok": left out of reductions
    sample_rate_range: tuple[float, float] | None = None  # min, max of the blocks' rates
    sweep: dict[str, Any] | None = None
    # settling after the motion (settling.py); None: not settled within the recording, or not
    # available (``settling[...].status`` says which)
    settling_force_s: float | None = None
    settling_moment_s: float | None = None
    settling_tip_s: float | None = None
    settling: dict[str, Settling] = field(default_factory=dict)  # "force", "moment", "tip"
    series: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    def summary(self) -> dict[str, Any]:
        """JSON-ready dict (no time series)."""
        out = {k: v for k, v in self.__dict__.items() if k != "series"}
        for k in ("motion_window_s", "window_s", "tare_n", "sample_rate_range"):
            if out[k] is not None:
                out[k] = list(out[k])
        out["settling"] = {k: s.summary() for k, s in self.settling.items()}
        return out
