"""loadcell_node's diagnostics: one ``loadcell_node: daq`` status from the pipeline's counters,
the DAQ link and the tare (docs/loadcells.md, "Topics, diagnostics, CPU"): OK, WARN (a gap, a
malformed frame or saturation since the previous status, DAQ status flags) or ERROR (link down,
bus error)."""

from __future__ import annotations

import time
from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from superb_drivers.loadcell.backend import DaqBackend
from superb_drivers.loadcell.pipeline import LoadCellPipeline

#: (monotonic time, samples, gaps, saturated samples, rejected frames) at the previous status
Counts = tuple[float, int, int, int, int]


@dataclass
class LinkView:
    """What the node knows of the link beyond the pipeline."""

    up: bool
    last_frame: float | None  # monotonic time of the last valid frame
    losses: int
    last_motion: tuple[float, float] | None  # (monotonic, max |velocity|) of drive/state
    last_tare: str


def daq_status(pipeline: LoadCellPipeline, daq: DaqBackend, link: LinkView,
               previous: Counts) -> tuple[DiagnosticStatus, Counts]:
    """The status now, and the counts the next status compares with."""
    st = pipeline.stats
    cs = pipeline.counter.stats
    now = time.monotonic()
    rejected = sum(st.rejected.values())
    t0, s0, g0, sat0, rej0 = previous
    dt = max(now - t0, 1e-9)
    rate = (st.samples - s0) / dt
    now_counts = (now, st.samples, cs.gaps, st.saturated_samples, rejected)
    err = daq.error
    level, summary = DiagnosticStatus.OK, "streaming"
    problems = []
    if cs.gaps > g0:
        problems.append(f"{cs.gaps - g0} counter gap(s)")
    if rejected > rej0:
        problems.append(f"{rejected - rej0} malformed frame(s) dropped")
    if st.saturated_samples > sat0:
        problems.append(f"{st.saturated_samples - sat0} saturated sample(s)")
    if st.status_flags:
        problems.append("DAQ status flags " + ", ".join(sorted(st.status_flags)))
    if problems:
        level, summary = DiagnosticStatus.WARN, "; ".join(problems)
    if err is not None:
        level, summary = DiagnosticStatus.ERROR, err
    elif not link.up:
        level = DiagnosticStatus.ERROR
        summary = ("DAQ not answering" if link.last_frame is not None
                   else "no frames from the DAQ yet")
    age = "never" if link.last_frame is None else f"{now - link.last_frame:.3f}"
    motion = link.last_motion
    drive_age = "never" if motion is None else f"{now - motion[0]:.3f}"
    values = {
        "link": "up" if link.up else "down",
        "daq": daq.description,
        "last_frame_age_s": age,
        "link_losses": str(link.losses),
        "sample_rate_hz": f"{rate:.1f}",
        "frames": str(st.frames),
        "samples": str(st.samples),
        "blocks": str(st.blocks),
        "gaps": str(cs.gaps),
        "missing_samples": str(cs.missing_samples),
        "stale_frames": str(cs.stale_frames),
        "counter_resyncs": str(cs.resyncs),
        "malformed_frames": str(rejected),
        "malformed_by_reason": ", ".join(f"{k}={v}" for k, v in sorted(st.rejected.items())),
        "foreign_frames": str(st.foreign_frames),
        "saturated_samples": str(st.saturated_samples),
        "daq_status_flags": ", ".join(f"{k}={v}" for k, v in sorted(st.status_flags.items())),
        "tared": str(pipeline.tare.tared).lower(),
        "tare_offsets_n": ", ".join(f"{v:+.4f}" for v in pipeline.tare.offsets),
        "tare_last": link.last_tare,
        "drive_state_age_s": drive_age,
        "clock_drift_ppm": f"{pipeline.clock.drift_ppm():.2f}",
        "clock_steps": str(pipeline.clock.steps),
    }
    overflow = getattr(daq, "overflowed_frames", 0)
    values["rx_queue_overflows"] = str(overflow)
    status = DiagnosticStatus(level=level, name="loadcell_node: daq", message=summary,
                              hardware_id=daq.description,
                              values=[KeyValue(key=k, value=v) for k, v in values.items()])
    return status, now_counts
