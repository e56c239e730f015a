"""The figures of one run (docs/analysis.md, "Per run") from its read streams.

- :func:`reaction_figures`: maxima (and their times) and RMS of |F| and |Mz| over the analysis
  window, from the 1 ms bins of the load cells;
- :func:`measured_series`: the bin means of Fx, Fy, Mz (plots, residual, sweeps);
- :func:`trajectory_figures`: the recorded joint states through the model: the measured peak tip
  acceleration, the model's reactions for the recorded trajectory and the residual;
- :func:`settling_figures`: how long the base reactions and the tip take to settle after the
  motion (``settling``);
- :func:`run_figures`: the run's description (DoF, build, kind, planned profile), its windows,
  all of the above and the sweep's figures, as a :class:`RunResult`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import signal

from superb_experiments.analysis import model
from superb_experiments.analysis.bagsource import BagError, RunSource
from superb_experiments.analysis.options import AnalysisOptions
from superb_experiments.analysis.result import STATUS_OK, RunResult, run_status
from superb_experiments.analysis.settling import (
    NOT_SETTLED,
    Settling,
    reaction_settling,
    tip_settling,
)
from superb_experiments.analysis.streams import BinnedSeries, JointStream, LoadCellStream
from superb_experiments.analysis.window import (
    analysis_window,
    motion_time,
    motion_window,
    velocities_held,
)

CHUNK = 16384  # joint states per model evaluation (bounds the temporaries of long runs)


@dataclass
class ReactionFigures:
    """Measured shaking force and moment over the analysis window (N, N m, s)."""

    max_force_raw_n: float
    t_max_force_s: float
    max_moment_raw_nm: float
    t_max_moment_s: float
    rms_force_n: float
    rms_moment_nm: float
    max_force_filtered_n: float | None = None   # of the low-passed samples (if asked for)
    max_moment_filtered_nm: float | None = None


def reaction_figures(bins: BinnedSeries, window: tuple[float, float],
                     filtered: bool) -> ReactionFigures:
    """Maxima and RMS of the bins touching ``window``; ``filtered``: also the low-passed maxima.

    Raises :class:`ValueError` when no load-cell sample lies in the window.
    """
    tb = bins.times()
    cnt = bins.get("count")
    sel = (tb + bins.dt > window[0]) & (tb <= window[1]) & (cnt > 0)
    if not sel.any():
        raise ValueError(f"no load-cell samples inside the motion window {window}")

    def _wmax(name: str) -> tuple[float, float]:
        v = np.where(sel, bins.get(name), -np.inf)
        i = int(np.argmax(v))
        return float(v[i]), float(tb[i])

    fmax, t_f = _wmax("fmax")
    mmax, t_m = _wmax("mmax")
    n_win = float(cnt[sel].sum())
    out = ReactionFigures(
        max_force_raw_n=fmax, t_max_force_s=t_f, max_moment_raw_nm=mmax, t_max_moment_s=t_m,
        rms_force_n=math.sqrt(float(bins.get("f2")[sel].sum()) / n_win),
        rms_moment_nm=math.sqrt(float(bins.get("m2")[sel].sum()) / n_win))
    if filtered:
        out.max_force_filtered_n, _ = _wmax("ffmax")
        out.max_moment_filtered_nm, _ = _wmax("fmmax")
    return out


def measured_series(bins: BinnedSeries) -> dict[str, np.ndarray]:
    """Bin centres ``t`` and bin means ``fx``, ``fy``, ``mz`` of the bins holding samples."""
    cnt = bins.get("count")
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = {c: bins.get("s" + c) / cnt for c in ("fx", "fy", "mz")}
    tc = bins.times() + 0.5 * bins.dt
    ok = cnt > 0
    return {"t": tc[ok], **{c: v[ok] for c, v in mean.items()}}


@dataclass
class TrajectoryFigures:
    """The recorded trajectory through the model. ``None``: not available (see ``notes``)."""

    peak_tip_accel_g: float | None = None
    model_max_force_n: float | None = None
    model_max_moment_nm: float | None = None
    residual_rms_force_n: float | None = None
    residual_rms_moment_nm: float | None = None
    #: model_t (host time of each grid point), q, qd, qdd and model_fx, model_fy, model_mz
    series: dict[str, np.ndarray] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def trajectory_figures(tj: np.ndarray, qj: np.ndarray, qdj: np.ndarray, k: int, kind: str,
                       build: str | None, window: tuple[float, float],
                       measured: dict[str, np.ndarray],
                       opts: AnalysisOptions) -> TrajectoryFigures:
    """Peak tip acceleration, model reactions and residual over ``window`` (docs/analysis.md).

    ``tj``, ``qj``, ``qdj``: the joint states (host time, q, qd); ``k``: the moving actuator;
    ``measured``: :func:`measured_series`, for the residual.
    """
    out = TrajectoryFigures()
    notes = out.notes
    series = out.series
    try:
        p = model.params(opts.model_params)
        lo, hi = window
        jsel = (tj >= lo - 0.1) & (tj <= hi + 0.1)
        if jsel.sum() >= 8:
            tjs, qjs, qdjs = tj[jsel], qj[jsel], qdj[jsel]
            # a sweep moves a few encoder counts per joint state, above their Nyquist rate at
            # the end of the chirp: dq / qd says nothing about its timing, keep the stamps
            mode = "stamps" if kind == "sweep" and opts.joint_time == "auto" else opts.joint_time
            jt = motion_time(tjs, qjs, qdjs, k, mode)
            if jt.retimed:
                notes.append(
                    f"joint_states stamps disagree with the motion ({jt.disagreement:.0%} RMS "
                    f"on the sample spacing; moving intervals span {jt.stamp_span_s * 1e3:.0f} "
                    f"ms by the stamps, {jt.motion_span_s * 1e3:.0f} ms by dq/qd): "
                    "differentiated on the motion's time axis")
            # grid on the differentiation axis; each grid point's host time for the window,
            # the residual and the plots (the load cells are on host time)
            dt, grid, (q, qd, th) = _uniform(jt.t, qjs[jt.keep], qdjs[jt.keep],
                                             tjs[jt.keep, None])
            grid = th[:, 0]
            qdd = _acceleration(qd, dt, opts.accel_window_s)
            active = _active(qd, qdd, 1 + round(opts.accel_window_s / dt))
            ax, ay = _chunked(lambda s_: tuple(model.tip_acceleration(
                p, q[s_], qd[s_], qdd[s_]).T), active, 2)
            inwin = (grid >= lo) & (grid <= hi)
            out.peak_tip_accel_g = float(np.max(np.hypot(ax[inwin], ay[inwin]))) / model.G
            series.update(model_t=grid, q=q, qd=qd, qdd=qdd)
            if build in ("balanced", "unbalanced"):
                fx, fy, mz = _chunked(lambda s_: model.base_reactions(
                    p, q[s_], qd[s_], qdd[s_], build), active, 3)
                out.model_max_force_n = float(np.max(np.hypot(fx, fy)[inwin]))
                out.model_max_moment_nm = float(np.max(np.abs(mz)[inwin]))
                series.update(model_fx=fx, model_fy=fy, model_mz=mz)
                mfx = np.interp(grid, measured["t"], measured["fx"])
                mfy = np.interp(grid, measured["t"], measured["fy"])
                mmz = np.interp(grid, measured["t"], measured["mz"])
                out.residual_rms_force_n = float(np.sqrt(np.mean(
                    ((mfx - fx) ** 2 + (mfy - fy) ** 2)[inwin])))
                out.residual_rms_moment_nm = float(np.sqrt(np.mean(((mmz - mz) ** 2)[inwin])))
            else:
                notes.append(f"build {build!r} is not balanced/unbalanced: no model reactions")
        else:
            notes.append("too few joint states in the window for the model")
    except model.ModelUnavailable as err:
        notes.append(f"model unavailable: {err}")
    return out


def settling_figures(measured: dict[str, np.ndarray], tj: np.ndarray, qj: np.ndarray,
                     motion: tuple[float, float] | None, window: tuple[float, float],
                     opts: AnalysisOptions) -> tuple[dict[str, Settling], list[str]]:
    """Settling of |F|, |Mz| (``measured``: :func:`measured_series`) and of the tip (joint
    states ``tj``, ``qj`` through the forward kinematics) after the motion, and notes."""
    force, moment = reaction_settling(measured["t"], measured["fx"], measured["fy"],
                                      measured["mz"], motion, window, opts)
    try:
        p = model.params(opts.model_params)
        rows = np.flatnonzero(tj >= motion[0]) if motion is not None else np.zeros(0, int)
        xy = np.empty((rows.size, 2))
        for a in range(0, rows.size, CHUNK):  # bounded temporaries, as for the model's reactions
            xy[a: a + CHUNK] = model.tip_position(p, qj[rows[a: a + CHUNK]])
        tip = tip_settling(tj[rows], xy, motion, opts)
    except model.ModelUnavailable as err:
        tip = Settling(None, f"model unavailable: {err}")
    out = {"force": force, "moment": moment, "tip": tip}
    notes = [f"{what} {NOT_SETTLED} (band {s.band:.3g} {unit}; {_recorded_after(s)})"
             for (what, unit), s in zip((("|F|", "N"), ("|Mz|", "N m"), ("the tip", "m")),
                                        out.values(), strict=True)
             if s.status == NOT_SETTLED and s.band is not None]
    return out, notes


def _recorded_after(s: Settling) -> str:
    after = s.recorded_after_s or 0.0
    if after < 0:
        return f"its recording ends {-after:.3f} s before the motion does"
    return f"{after:.3f} s recorded after the motion"


def run_figures(src: RunSource, meta: dict[str, Any], lc: LoadCellStream, js: JointStream,
                sp: JointStream, opts: AnalysisOptions) -> RunResult:
    """Every figure of a run whose streams have been read (``meta``: run.yaml and the bag's
    metadata, flattened, with the stop reason)."""
    bag = src.bag_dir
    notes: list[str] = []
    tj, qj, qdj, _ = js.arrays(lc.origin_ns)
    if tj.size < 4:
        raise BagError(f"{bag}: joint_states holds {tj.size} messages, too few to analyse")
    dof = _meta_value(meta, "dof")
    dof = int(dof) if dof is not None else None
    if np.isnan(qdj).all():  # no velocities recorded: differentiate positions
        qdj = np.gradient(qj, tj, axis=0)
        notes.append("joint_states carry no velocity: differentiated positions")
    k = dof - 1 if dof in (1, 2) else int(np.argmax(np.ptp(qj, axis=0)))
    if dof not in (1, 2):
        notes.append(f"dof not in the metadata: moving actuator taken as {k + 1}")
        dof = k + 1
    build = meta.get("build")
    kind = str(meta.get("kind") or ("sweep" if _meta_value(meta, "mode") == "chirp"
                                      else "profile"))
    order = np.argsort(tj, kind="stable")
    # (a sweep's chirp of a few encoder counts up to 150 Hz: positions at 250 Hz alias, the
    # recorded velocities give its motion window; its figures come from the setpoints)
    if kind != "sweep" and velocities_held(qj[order], qdj[order], k):
        qdj = np.gradient(qj, tj, axis=0)
        notes.append("joint_states velocities are held between the drives' updates (TPDO2 "
                     "every 10th SYNC): differentiated positions")
    prof = meta.get("profile") if isinstance(meta.get("profile"), dict) else {}
    planned_g = _meta_value(meta, "peak_tip_accel_g")
    planned_g = float(planned_g) if planned_g not in (None, "") else None

    mw = motion_window(tj, qdj, k, opts)
    t_first, t_last = lc.first_t, lc.last_t
    try:
        win, wnotes = analysis_window(mw, (t_first, t_last), opts)
    except ValueError as err:
        raise BagError(f"{bag}: {err}") from err
    notes.extend(wnotes)
    if mw is not None and opts.tare_s > 0 and mw[0] < t_first + opts.tare_s:
        notes.append("motion starts inside the tare window: the tare is not at rest")
    use_f = opts.lowpass_hz > 0
    try:
        react = reaction_figures(lc.bins, win, use_f)
    except ValueError as err:
        raise BagError(f"{bag}: {err}") from err
    series = measured_series(lc.bins)
    traj = trajectory_figures(tj, qj, qdj, k, kind, build, win, series, opts)
    notes.extend(traj.notes)
    settling, snotes = settling_figures(series, tj, qj, mw, win, opts)
    notes.extend(snotes)
    series.update(traj.series)

    stop_reason = meta.get("stop_reason")
    status = run_status(stop_reason)
    if status != STATUS_OK:
        notes.append(f"run {status} (stop reason: {stop_reason or 'none'}): not used for the "
                     "reductions")
    rates = np.asarray(lc.rates)
    fs_nominal = float(np.median(rates))
    rate_range = (float(rates.min()), float(rates.max()))
    if lc.unflagged:
        notes.append(f"{lc.unflagged} gap(s) not flagged by the DAQ (blocks lost on the way "
                     "to the bag)")
    result = RunResult(
        id=str(meta.get("run_id") or src.path.name),
        path=str(src.path),
        campaign=str(meta.get("campaign") or src.path.parent.name),
        dof=dof, build=build, kind=kind, profile=dict(prof or {}),
        planned_peak_tip_accel_g=planned_g, peak_tip_accel_g=traj.peak_tip_accel_g,
        samples=lc.samples, sample_rate=fs_nominal, duration_s=t_last - t_first,
        motion_window_s=mw, window_s=win, tare_n=_triple(lc.tare, f"{bag}: no tare"),
        max_force_n=_number(react.max_force_filtered_n if use_f else react.max_force_raw_n,
                            f"{bag}: no force maximum"),
        max_moment_nm=_number(react.max_moment_filtered_nm if use_f
                              else react.max_moment_raw_nm, f"{bag}: no moment maximum"),
        max_force_raw_n=react.max_force_raw_n, max_moment_raw_nm=react.max_moment_raw_nm,
        max_force_filtered_n=react.max_force_filtered_n,
        max_moment_filtered_nm=react.max_moment_filtered_nm,
        rms_force_n=react.rms_force_n, rms_moment_nm=react.rms_moment_nm,
        t_max_force_s=react.t_max_force_s, t_max_moment_s=react.t_max_moment_s,
        saturated=lc.sat_samples > 0, saturated_samples=lc.sat_samples,
        saturated_cells=[c for c in range(3) if lc.sat_bits & (1 << c)],
        lost_samples=lc.lost, gaps=lc.gaps, unflagged_gaps=lc.unflagged,
        model_max_force_n=traj.model_max_force_n, model_max_moment_nm=traj.model_max_moment_nm,
        residual_rms_force_n=traj.residual_rms_force_n,
        residual_rms_moment_nm=traj.residual_rms_moment_nm, notes=notes,
        stop_reason=stop_reason, status=status, sample_rate_range=rate_range,
        settling_force_s=settling["force"].time_s, settling_moment_s=settling["moment"].time_s,
        settling_tip_s=settling["tip"].time_s, settling=settling, series=series)
    if kind == "sweep":
        from superb_experiments.analysis.sweep import analyze_sweep

        ts, qs, _, _ = sp.arrays(lc.origin_ns)
        result.sweep = analyze_sweep(result, k, (tj, qj, qdj), (ts, qs), opts)
    return result


def _number(value: float | None, missing: str) -> float:
    if value is None:
        raise BagError(missing)
    return float(value)


def _triple(values: np.ndarray | None, missing: str) -> tuple[float, float, float]:
    if values is None:
        raise BagError(missing)
    return float(values[0]), float(values[1]), float(values[2])


def _meta_value(meta: dict[str, Any], key: str) -> Any:
    if key in meta:
        return meta[key]
    prof = meta.get("profile") or {}
    return prof.get(key) if isinstance(prof, dict) else None


def _uniform(t: np.ndarray, *cols: np.ndarray) -> tuple[float, np.ndarray, list[np.ndarray]]:
    """Resample columns onto a uniform grid at the median sample spacing (linear)."""
    steps = np.diff(t)
    steps = steps[steps > 0]  # repeated stamps (a re-sent state) carry no time
    if steps.size == 0:
        raise ValueError("joint samples have no increasing time stamps")
    dt = float(np.median(steps))
    t, keep = np.unique(t, return_index=True)
    cols = tuple(c[keep] for c in cols)
    grid = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    out = [np.stack([np.interp(grid, t, c[:, j]) for j in range(c.shape[1])], axis=1)
           for c in cols]
    return dt, grid, out


def _acceleration(qd: np.ndarray, dt: float, window_s: float) -> np.ndarray:
    win = max(5, round(window_s / dt) | 1)
    if qd.shape[0] < win:
        return np.gradient(qd, dt, axis=0)
    return signal.savgol_filter(qd, win, 2, deriv=1, delta=dt, axis=0)


def _active(qd: np.ndarray, qdd: np.ndarray, margin: int) -> np.ndarray:
    """Rows where the mechanism moves (any qd or qdd not ~0), widened by ``margin`` rows.

    The model has no gravity (horizontal plane): at rest its reactions and tip acceleration are
    exactly zero, so only the moving rows need evaluating.
    """
    moving = (np.abs(qd) > 1e-6).any(axis=1) | (np.abs(qdd) > 1e-4).any(axis=1)
    if margin > 0 and moving.any():
        moving = np.convolve(moving, np.ones(2 * margin + 1), mode="same") > 0
    return moving


def _chunked(fn: Any, active: np.ndarray, n_out: int,
             chunk: int = CHUNK) -> tuple[np.ndarray, ...]:
    """Evaluate ``fn(index array) -> n_out arrays`` on the active rows in bounded chunks; 0 else."""
    out = tuple(np.zeros(active.size) for _ in range(n_out))
    idx = np.flatnonzero(active)
    for a in range(0, idx.size, chunk):
        sel = idx[a: a + chunk]
        for o, v in zip(out, fn(sel), strict=True):
            o[sel] = v
    return out
