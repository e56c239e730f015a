"""Commissioning checks of the load-cell DAQ (no ROS): the production CAN FD backend and
pipeline (``superb_drivers.loadcell``) read the DAQ for ``seconds``, then:

- link: valid frames arrive; sample rate: samples per second of receive time against the
  nominal rate; counter continuity: no gap, stale frame or counter restart; frames valid (no
  malformed frame); DAQ status: no over-range, buffer overrun or unlocked sample clock;
- calibration file present and loadable, and plausible: every gain finite, non-zero and such
  that the cell's range spans between 1000 counts (resolution finer than the cells' +-0.1 %)
  and the 24-bit ADC's half range (the range fits on the ADC), offsets on the ADC;
- per cell, with the rig at rest: the noise floor (RMS about the mean, in N) within
  ``noise_limit`` (loadcell_node's tare refuses above 0.3 N), and the saturation headroom: the
  force from the rest level to the nearer ADC rail, at least the cell's rated range (or
  ``min_headroom``), with no saturated sample;
- with a :class:`KnownLoad` (``commission --known-load``): per cell, its rest level against the
  rest level recorded at calibration (``rest_offset``: a zero offset of the cell, N), and its
  change under a known static load on the base against the change the calibration predicts
  (``known_load_gain``: the cell's gain error, relative), each naming the cell and by how much.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np

from superb_drivers.commissioning.report import Check
from superb_drivers.commissioning.settings import DaqSettings, config_dir
from superb_drivers.loadcell.backend import CanFdDaq, DaqBackend
from superb_drivers.loadcell.calibration import (
    Calibration,
    CalibrationError,
    default_calibration,
    load_calibration,
)
from superb_drivers.loadcell.frames import INT24_MAX, INT24_MIN
from superb_drivers.loadcell.pipeline import LoadCellPipeline

MIN_RANGE_COUNTS = 1000.0  # counts over a cell's range at least (0.1 % resolution)
MIN_RATE_SPAN = 0.5  # s of receive time needed to measure the sample rate
SILENCE = 2.0  # s without a valid frame: the DAQ is not answering (loadcell_node: 0.25 s)


def make_backend(settings: DaqSettings) -> CanFdDaq:
    """The CAN FD backend loadcell_node would open with these settings."""
    kwargs: dict[str, int] = {}
    if settings.bitrate > 0:
        kwargs["bitrate"] = settings.bitrate
    if settings.data_bitrate > 0:
        kwargs["data_bitrate"] = settings.data_bitrate
    return CanFdDaq(interface=settings.interface, channel=settings.channel, fd=settings.fd,
                    arbitration_id=settings.arbitration_id, bus_kwargs=kwargs)


@dataclass
class Recording:
    """What was read from the DAQ."""

    raw: list[np.ndarray] = field(default_factory=list)  # per block (n, 3) counts
    forces: list[np.ndarray] = field(default_factory=list)  # per block (n, 3) N, untared
    saturation: list[np.ndarray] = field(default_factory=list)
    gaps: list[int] = field(default_factory=list)  # gap_before of the blocks that have one
    elapsed: float = 0.0  # s of wall time read
    stopped: str = ""  # why reading stopped early: "silent" or "deadline" ("": enough samples)
    first: tuple[int, float] | None = None  # (sample index, receive time) after the 1st batch
    last: tuple[int, float] | None = None

    @property
    def rate_span(self) -> float:
        if self.first is None or self.last is None:
            return 0.0
        return self.last[1] - self.first[1]


def read_daq(backend: DaqBackend, pipeline: LoadCellPipeline, seconds: float,
             sample_rate: float) -> Recording:
    """Read ``seconds`` of DAQ time; give up after ``SILENCE`` s without a valid frame, or
    after ``10 seconds + 5`` s (a DAQ far slower than its nominal rate)."""
    rec = Recording()
    backend.start()
    start = last_frame = time.monotonic()
    deadline = start + 10.0 * seconds + 5.0
    wanted = seconds * sample_rate
    try:
        while (now := time.monotonic()) < deadline and now - last_frame < SILENCE:
            batch = backend.read(0.05)
            blocks = pipeline.process(batch)
            if len(batch.frames):
                last_frame = time.monotonic()
                mark = (int(pipeline.counter.next_index or 0), float(batch.frames.rx_time[-1]))
                rec.first = rec.first or mark
                rec.last = mark
            for b in blocks:
                rec.raw.append(b.raw)
                rec.forces.append(b.cell_forces)
                rec.saturation.append(b.saturation)
                if b.gap_before:
                    rec.gaps.append(b.gap_before)
            if rec.first is not None and rec.last is not None \
                    and rec.last[0] - rec.first[0] >= wanted:
                break
        else:
            rec.stopped = "deadline" if time.monotonic() >= deadline else "silent"
        for b in pipeline.flush():
            rec.raw.append(b.raw)
            rec.forces.append(b.cell_forces)
            rec.saturation.append(b.saturation)
    finally:
        rec.elapsed = time.monotonic() - start
        backend.stop()
    return rec


@dataclass(frozen=True)
class KnownLoad:
    """A known static load on the base, for the known-load check of the cells.

    ``wrench``: Fx, Fy (N) and Mz (N m) about the load-cell reference point, in loadcell_link
    (e.g. a weight of m kg on a cord over a pulley pulling along +x at the reference point:
    (m g, 0, 0)); the calibration's geometry says what each cell should read for it.
    ``apply`` puts it on and returns once it hangs still (the operator's prompt; on the
    simulated rig, the simulated DAQ); ``remove`` takes it off. ``rest_n``: the untared rest
    level of each cell (N, order y, x low, x high) recorded when the cells were calibrated; None:
    the offsets are not checked. A cell whose predicted change is below ``min_change_n`` is not
    judged by this load (its gain is then "not measured").
    """

    wrench: tuple[float, float, float]
    apply: Callable[[], None]
    remove: Callable[[], None]
    rest_n: tuple[float, float, float] | None = None
    gain_tolerance: float = 0.005  # relative; the cells' precision is +-0.1 %
    offset_tolerance_n: float = 0.1  # N; the mean of 1 s at rest is good to ~0.01 N
    min_change_n: float = 1.0
    settle_s: float = 0.25  # s of the loaded reading left out (the load swinging in)


def known_load_checks(cal: Calibration, rest: np.ndarray, loaded: np.ndarray,
                      load: KnownLoad) -> list[Check]:
    """The known-load checks from the mean untared cell forces at rest and under the load
    (``rest``, ``loaded``: 3 values each, N, the calibration's order).

    Gain error of cell k = (loaded_k - rest_k) / predicted_k - 1, with predicted = the cell
    forces the calibration's geometry puts the load's wrench on (``cells_from_wrench``): it
    names a wrong gain (and a wrong lever arm or sign, which show the same way). Offset of cell
    k = rest_k - rest_n[k] (when ``rest_n`` is given).
    """
    predicted = cal.cells_from_wrench(np.asarray(load.wrench, dtype=float)[None, :])[0]
    change = np.asarray(loaded, dtype=float) - np.asarray(rest, dtype=float)
    fx, fy, mz = load.wrench
    where = f"load Fx {fx:g} N, Fy {fy:g} N, Mz {mz:g} N m"
    out = []
    for k, cell in enumerate(cal.cells):
        dev = f"cell {cell.name}"
        tol = load.gain_tolerance
        if abs(predicted[k]) < load.min_change_n:
            out.append(Check("known_load_gain", dev, True, "not measured",
                             f"within +-{tol * 100:g} %",
                             f"the {where} puts {predicted[k]:+.2f} N on it (below "
                             f"{load.min_change_n:g} N): use a load that loads every cell"))
        else:
            err = float(change[k] / predicted[k] - 1.0)
            ok = abs(err) <= tol
            out.append(Check(
                "known_load_gain", dev, ok,
                f"{err * 100:+.2f} % ({change[k]:+.3f} N for {predicted[k]:+.3f} N)",
                f"within +-{tol * 100:g} %",
                f"{where}" if ok else
                f"cell {cell.name} reads {err * 100:+.2f} % of the known load off its "
                f"calibration ({where}): its gain (sensitivity), lever arm or sign is off; "
                "re-calibrate this cell"))
        if load.rest_n is not None:
            off = float(rest[k] - load.rest_n[k])
            ok = abs(off) <= load.offset_tolerance_n
            out.append(Check(
                "rest_offset", dev, ok, f"{off:+.3f} N from the rest level at calibration",
                f"within +-{load.offset_tolerance_n:g} N",
                f"rest {rest[k]:+.3f} N, at calibration {load.rest_n[k]:+.3f} N" if ok else
                f"cell {cell.name} rests {off:+.3f} N off its rest level at calibration "
                f"({load.rest_n[k]:+.3f} N): a zero offset of the cell (or the rods' "
                "pre-tension changed); re-zero the cell"))
    return out


class DaqCommissioner:
    """Runs the DAQ checks (``check()``) on a backend (started and stopped here); with
    ``known_load`` also the known-load checks (the backend is read a second time, under it)."""

    def __init__(self, backend: DaqBackend, settings: DaqSettings,
                 known_load: KnownLoad | None = None) -> None:
        self.backend = backend
        self.settings = settings
        self.known_load = known_load
        self.calibration_path = settings.calibration_file or str(config_dir()
                                                                 / "loadcells.yaml")

    def check(self) -> list[Check]:
        s = self.settings
        out: list[Check] = []
        calibration, cal_checks = self._calibration()
        out += cal_checks
        # without a usable file the frames are still read (the link checks need no gains)
        pipeline = LoadCellPipeline(calibration or default_calibration(),
                                    sample_rate=s.sample_rate)
        try:
            rec = read_daq(self.backend, pipeline, s.seconds, s.sample_rate)
        except (can.CanError, OSError, ValueError) as exc:
            out.append(Check("daq_link", "daq", False, "bus not opened",
                             f"{s.seconds:g} s of samples",
                             f"{self.backend.description}: {exc}: is the interface up in CAN "
                             "FD mode? The other DAQ checks were not run"))
            return out
        link = self._link(pipeline, rec)
        out.append(link)
        if not link.passed:
            return out
        out.append(self._sample_rate(rec))
        out.append(self._continuity(pipeline, rec))
        out.append(self._frames_valid(pipeline))
        out.append(self._status(pipeline))
        if calibration is not None and rec.raw:
            out += self._cells(calibration, rec)
            if self.known_load is not None:
                out += self._known_load(calibration, rec, self.known_load)
        return out

    def _known_load(self, cal: Calibration, rec: Recording, load: KnownLoad) -> list[Check]:
        s = self.settings
        rest = np.mean(np.concatenate(rec.forces), axis=0)
        load.apply()
        try:
            pipeline = LoadCellPipeline(cal, sample_rate=s.sample_rate)
            loaded_rec = read_daq(self.backend, pipeline, s.seconds + load.settle_s,
                                  s.sample_rate)
        finally:
            load.remove()
        forces = np.concatenate(loaded_rec.forces) if loaded_rec.forces else np.zeros((0, 3))
        forces = forces[int(load.settle_s * s.sample_rate):]
        if len(forces) < 0.5 * s.seconds * s.sample_rate:
            return [Check("known_load_gain", "daq", False, f"{len(forces)} samples",
                          f"{s.seconds:g} s of samples under the load",
                          "the DAQ stopped sending under the known load")]
        return known_load_checks(cal, rest, np.mean(forces, axis=0), load)

    # --- calibration -----------------------------------------------------------------------------
    def _calibration(self) -> tuple[Calibration | None, list[Check]]:
        path = Path(self.calibration_path)
        expected = "present, loadable"
        if not path.is_file():
            return None, [Check("calibration_file", "daq", False, "missing", expected,
                                f"no calibration file at {path}: set calibration_file (the "
                                "noise floor and headroom checks were not run)")]
        try:
            cal = load_calibration(path)
        except CalibrationError as exc:
            return None, [Check("calibration_file", "daq", False, "not usable", expected,
                                f"{path}: {exc} (the noise floor and headroom checks were not "
                                "run)")]
        checks = [Check("calibration_file", "daq", True, str(path), expected,
                        f"{len(cal.cells)} cells: " + ", ".join(c.name for c in cal.cells))]
        problems = []
        for cell in cal.cells:
            s = cell.sensitivity
            if not (math.isfinite(s) and s != 0.0):
                problems.append(f"{cell.name}: sensitivity {s!r} is not a finite non-zero gain")
                continue
            counts = cell.range_n / abs(s)
            if not MIN_RANGE_COUNTS <= counts <= INT24_MAX:
                problems.append(
                    f"{cell.name}: sensitivity {s:.3g} N/count puts its {cell.range_n:g} N "
                    f"range on {counts:.0f} counts (plausible: {MIN_RANGE_COUNTS:.0f} to "
                    f"{INT24_MAX})")
            if not INT24_MIN <= cell.offset_counts <= INT24_MAX:
                problems.append(f"{cell.name}: offset {cell.offset_counts:g} counts is off the "
                                "24-bit ADC")
        gains = ", ".join(f"{c.name} {c.sensitivity:.3g}" for c in cal.cells)
        checks.append(Check("calibration_plausible", "daq", not problems, f"N/count: {gains}",
                            f"range over {MIN_RANGE_COUNTS:.0f}..{INT24_MAX} counts, offsets "
                            "on the ADC", "; ".join(problems)))
        return cal, checks

    # --- link ------------------------------------------------------------------------------------
    def _link(self, pipeline: LoadCellPipeline, rec: Recording) -> Check:
        st = pipeline.stats
        desc = self.backend.description
        expected = f"{self.settings.seconds:g} s of samples"
        if st.frames == 0:
            rejected = sum(st.rejected.values())
            causes = [f"no valid frame from the DAQ on {desc} in {rec.elapsed:.1f} s"]
            if rejected:
                causes.append(f"{rejected} malformed frames ({dict(st.rejected)})")
            if st.foreign_frames:
                causes.append(f"{st.foreign_frames} frames with other ids: is arbitration_id "
                              "right?")
            if self.backend.error:
                causes.append(self.backend.error)
            causes.append("the other DAQ checks were not run")
            return Check("daq_link", "daq", False, "no frames", expected, "; ".join(causes))
        span = (rec.last[0] - rec.first[0]) / self.settings.sample_rate \
            if rec.first and rec.last else 0.0
        ok = not rec.stopped
        why = (f"no frame for {SILENCE:g} s: the DAQ stopped sending" if rec.stopped == "silent"
               else "the DAQ sends far slower than its nominal rate")
        return Check("daq_link", "daq", ok, f"{st.frames} frames, {st.samples} samples "
                     f"({span:.2f} s) in {rec.elapsed:.2f} s", expected,
                     desc if ok else "; ".join(filter(None, (f"{desc}: {why}",
                                                             self.backend.error))))

    def _sample_rate(self, rec: Recording) -> Check:
        nominal, tol = self.settings.sample_rate, self.settings.rate_tolerance
        expected = f"{nominal:.0f} Hz +- {tol * 100:.1f} %"
        span = rec.rate_span
        if rec.first is None or rec.last is None or span < MIN_RATE_SPAN:
            return Check("sample_rate", "daq", False, "not measured", expected,
                         f"only {span:.2f} s of frames (at least {MIN_RATE_SPAN} s needed)")
        rate = (rec.last[0] - rec.first[0]) / span
        dev = rate / nominal - 1.0
        ok = abs(dev) <= tol
        return Check("sample_rate", "daq", ok, f"{rate:.1f} Hz ({dev * 1e6:+.0f} ppm)",
                     expected, f"samples per second of receive time over {span:.2f} s"
                     + ("" if ok else ": check the DAQ's sample clock and sample_rate"))

    def _continuity(self, pipeline: LoadCellPipeline, rec: Recording) -> Check:
        cs = pipeline.counter.stats
        value = (f"{cs.gaps} gaps ({cs.missing_samples} samples missing), {cs.stale_frames} "
                 f"stale frames, {cs.resyncs} counter restarts")
        ok = cs.gaps == 0 and cs.stale_frames == 0 and cs.resyncs == 0
        detail = ""
        if not ok:
            detail = "the sample counter is not continuous"
            if rec.gaps:
                detail += f": gaps of {rec.gaps[:5]} samples"
            overflow = getattr(self.backend, "overflowed_frames", 0)
            detail += ("; the DAQ lost samples (bus load, bit rates, DAQ buffer) or frames "
                       f"were lost on the way (host receive queue overflows: {overflow})")
        return Check("counter_continuity", "daq", ok, value,
                     "no gap, no stale frame, no counter restart", detail)

    def _frames_valid(self, pipeline: LoadCellPipeline) -> Check:
        rejected = pipeline.stats.rejected
        n = sum(rejected.values())
        foreign = pipeline.stats.foreign_frames
        return Check("frames_valid", "daq", n == 0,
                     "no malformed frame" if n == 0 else f"{n} malformed: "
                     + ", ".join(f"{k} {v}" for k, v in sorted(rejected.items())),
                     "no malformed frame (docs/loadcells.md layout)",
                     f"{foreign} frames with other ids on the bus" if foreign else "")

    def _status(self, pipeline: LoadCellPipeline) -> Check:
        flags = pipeline.stats.status_flags
        return Check("daq_status", "daq", not flags,
                     "no status flag" if not flags else ", ".join(
                         f"{k} in {v} frames" for k, v in sorted(flags.items())),
                     "no over-range, buffer overrun or unlocked clock",
                     "" if not flags else "the DAQ reports a problem in its status byte")

    # --- cells -----------------------------------------------------------------------------------
    def _cells(self, cal: Calibration, rec: Recording) -> list[Check]:
        raw = np.concatenate(rec.raw).astype(np.float64)
        forces = np.concatenate(rec.forces).astype(np.float64)
        sat = np.concatenate(rec.saturation)
        out = []
        for k, cell in enumerate(cal.cells):
            dev = f"cell {cell.name}"
            rms = float(np.std(forces[:, k]))
            out.append(Check("noise_floor", dev, rms <= self.settings.noise_limit,
                             f"{rms:.4f} N RMS over {len(forces)} samples",
                             f"<= {self.settings.noise_limit:g} N RMS at rest",
                             "" if rms <= self.settings.noise_limit else
                             "is the rig at rest and the drives off? Else check the cabling, "
                             "shielding and amplifier of this cell (tare would be refused)"))
            rest = float(np.mean(raw[:, k]))
            to_rail = min(INT24_MAX - rest, rest - INT24_MIN) * abs(cell.sensitivity)
            needed = self.settings.min_headroom or cell.range_n
            n_sat = int(np.count_nonzero(sat & (1 << k)))
            ok = to_rail >= needed and n_sat == 0
            rest_n = (rest - cell.offset_counts) * cell.sensitivity
            detail = f"rest level {rest:.0f} counts = {rest_n:+.2f} N"
            if not ok:
                detail += (f"; {n_sat} saturated samples at rest" if n_sat else "") + \
                    ": the rest level is too close to an ADC rail (amplifier offset or gain, "\
                    "pre-load of the rods)"
            out.append(Check("saturation_headroom", dev, ok,
                             f"{to_rail:.1f} N to the nearer ADC rail",
                             f">= {needed:g} N" + ("" if self.settings.min_headroom else
                                                  " (the cell's range)"), detail))
        return out


def check_daq(backend: DaqBackend, settings: DaqSettings,
              known_load: KnownLoad | None = None) -> list[Check]:
    """All DAQ checks, reading through ``backend`` (started and stopped here); the known-load
    checks with ``known_load``."""
    return DaqCommissioner(backend, settings, known_load).check()
