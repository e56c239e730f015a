"""Per-run analysis: one streaming pass over a bag, then the figures of docs/analysis.md.

The load-cell blocks go through a :class:`~superb_experiments.analysis.streams.LoadCellStream`
(bounded memory: per-1 ms-bin reductions), joint states and setpoints through a
:class:`~superb_experiments.analysis.streams.JointStream` (kept whole).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy import signal

from superb_experiments.analysis import model
from superb_experiments.analysis.bagsource import (
    TOPIC_BLOCKS,
    TOPIC_JOINTS,
    TOPIC_METADATA,
    TOPIC_SETPOINTS,
    BagError,
    RunSource,
    open_run,
)
from superb_experiments.analysis.options import AnalysisOptions
from superb_experiments.analysis.result import STATUS_OK, RunResult, run_status
from superb_experiments.analysis.streams import JointStream, LoadCellStream
from superb_experiments.analysis.window import analysis_window, motion_time, motion_window

# the per-run entry point with its options and result (imported from here by the CLI and tools)
__all__ = ["STATUS_OK", "AnalysisOptions", "RunResult", "analyze_run", "run_status"]


# ----------------------------------------------------------------------------- figures
def flatten_metadata(meta: dict[str, Any]) -> dict[str, Any]:
    """The recorder nests the sequencer's run metadata under ``run`` (run.yaml, docs/recording.md):
    lift its keys (dof, build, kind, profile, ...) to the top level, existing keys winning."""
    out = dict(meta)
    inner = meta.get("run")
    if isinstance(inner, dict):
        for k, v in inner.items():
            out.setdefault(k, v)
    return out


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
             chunk: int = 16384) -> tuple[np.ndarray, ...]:
    """Evaluate ``fn(index array) -> n_out arrays`` on the active rows in bounded chunks; 0 else."""
    out = tuple(np.zeros(active.size) for _ in range(n_out))
    idx = np.flatnonzero(active)
    for a in range(0, idx.size, chunk):
        sel = idx[a: a + chunk]
        for o, v in zip(out, fn(sel), strict=True):
            o[sel] = v
    return out


def analyze_run(path: str | Path, opts: AnalysisOptions | None = None) -> RunResult:
    """Analyse one run folder; raise :class:`BagError` if the bag cannot be analysed."""
    opts = opts or AnalysisOptions()
    src = open_run(path)
    try:
        src.require(TOPIC_BLOCKS, TOPIC_JOINTS)
        return _analyze(src, opts)
    finally:
        src.close()


def _analyze(src: RunSource, opts: AnalysisOptions) -> RunResult:
    bag = src.bag_dir
    lc = LoadCellStream(bag, opts)
    js = JointStream(bag, TOPIC_JOINTS)
    sp = JointStream(bag, TOPIC_SETPOINTS, rate=opts.setpoint_rate)
    meta = flatten_metadata(src.metadata)
    pending: list[tuple[str, Any]] = []  # joint messages seen before the first block
    bag_stop: str | None = None
    topics = [TOPIC_BLOCKS, TOPIC_JOINTS, TOPIC_METADATA]
    if str(meta.get("kind") or "sweep") == "sweep":  # setpoints are only needed for sweeps
        topics.append(TOPIC_SETPOINTS)
    for topic, _stamp, msg in src.messages(topics):
        if topic == TOPIC_BLOCKS:
            lc.add(msg)
            if pending:
                for ptopic, pmsg in pending:
                    (js if ptopic == TOPIC_JOINTS else sp).add(pmsg, lc.t0_ns)
                pending.clear()
        elif topic == TOPIC_METADATA:
            try:
                bag_meta = yaml.safe_load(msg.metadata_yaml or "") or {}
            except yaml.YAMLError as err:
                raise BagError(f"{bag}: experiment/metadata holds invalid YAML: {err}") from err
            if isinstance(bag_meta, dict):
                for k, v in flatten_metadata(bag_meta).items():
                    meta.setdefault(k, v)
            meta.setdefault("campaign", msg.campaign)
            meta.setdefault("run_id", msg.run_id)
            if msg.stop_reason:  # the stop message (the start one has none)
                bag_stop = str(msg.stop_reason)
        elif lc.t0_ns is None:
            pending.append((topic, msg))
        else:
            (js if topic == TOPIC_JOINTS else sp).add(msg, lc.t0_ns)
    if lc.samples == 0:
        raise BagError(f"{bag}: loadcell/blocks holds no samples")
    lc.finish()
    # run.yaml's stop reason wins (recover_bag updates it); else the bag's stop message
    stop = src.metadata.get("stop_reason") or bag_stop or None
    meta["stop_reason"] = str(stop) if stop is not None else None
    return _figures(src, meta, lc, js, sp, opts)


def _figures(src: RunSource, meta: dict[str, Any], lc: LoadCellStream, js: JointStream,
             sp: JointStream, opts: AnalysisOptions) -> RunResult:
    bag = src.bag_dir
    notes: list[str] = []
    tj, qj, qdj, _ = js.arrays(lc.t0_ns)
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
    bins = lc.bins
    tb = bins.times()
    cnt = bins.get("count")
    sel = (tb + bins.dt > win[0]) & (tb <= win[1]) & (cnt > 0)
    if not sel.any():
        raise BagError(f"{bag}: no load-cell samples inside the motion window {win}")

    def _wmax(name: str) -> tuple[float, float]:
        v = np.where(sel, bins.get(name), -np.inf)
        i = int(np.argmax(v))
        return float(v[i]), float(tb[i])

    fmax, t_f = _wmax("fmax")
    mmax, t_m = _wmax("mmax")
    n_win = float(cnt[sel].sum())
    rms_f = math.sqrt(float(bins.get("f2")[sel].sum()) / n_win)
    rms_m = math.sqrt(float(bins.get("m2")[sel].sum()) / n_win)
    ffmax = fmmax = None
    if opts.lowpass_hz > 0:
        ffmax, _ = _wmax("ffmax")
        fmmax, _ = _wmax("fmmax")
    # measured series (bin means) for plots, residuals and sweeps
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = {c: bins.get("s" + c) / cnt for c in ("fx", "fy", "mz")}
    tc = tb + 0.5 * bins.dt
    ok = cnt > 0
    series: dict[str, np.ndarray] = {"t": tc[ok], **{c: v[ok] for c, v in mean.items()}}

    # trajectory through the model
    peak_g = model_f = model_m = res_f = res_m = None
    try:
        p = model.params(opts.model_params)
        lo, hi = win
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
            peak_g = float(np.max(np.hypot(ax[inwin], ay[inwin]))) / model.G
            series.update(model_t=grid, q=q, qd=qd, qdd=qdd)
            if build in ("balanced", "unbalanced"):
                fx, fy, mz = _chunked(lambda s_: model.base_reactions(
                    p, q[s_], qd[s_], qdd[s_], build), active, 3)
                model_f = float(np.max(np.hypot(fx, fy)[inwin]))
                model_m = float(np.max(np.abs(mz)[inwin]))
                series.update(model_fx=fx, model_fy=fy, model_mz=mz)
                mfx = np.interp(grid, series["t"], series["fx"])
                mfy = np.interp(grid, series["t"], series["fy"])
                mmz = np.interp(grid, series["t"], series["mz"])
                res_f = float(np.sqrt(np.mean(((mfx - fx) ** 2 + (mfy - fy) ** 2)[inwin])))
                res_m = float(np.sqrt(np.mean(((mmz - mz) ** 2)[inwin])))
            else:
                notes.append(f"build {build!r} is not balanced/unbalanced: no model reactions")
        else:
            notes.append("too few joint states in the window for the model")
    except model.ModelUnavailable as err:
        notes.append(f"model unavailable: {err}")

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
    use_f = opts.lowpass_hz > 0
    result = RunResult(
        id=str(meta.get("run_id") or src.path.name),
        path=str(src.path),
        campaign=str(meta.get("campaign") or src.path.parent.name),
        dof=dof, build=build, kind=kind, profile=dict(prof or {}),
        planned_peak_tip_accel_g=planned_g, peak_tip_accel_g=peak_g,
        samples=lc.samples, sample_rate=fs_nominal, duration_s=t_last - t_first,
        motion_window_s=mw, window_s=win, tare_n=tuple(float(x) for x in lc.tare),
        max_force_n=float(ffmax if use_f else fmax),
        max_moment_nm=float(fmmax if use_f else mmax),
        max_force_raw_n=fmax, max_moment_raw_nm=mmax,
        max_force_filtered_n=ffmax, max_moment_filtered_nm=fmmax,
        rms_force_n=rms_f, rms_moment_nm=rms_m, t_max_force_s=t_f, t_max_moment_s=t_m,
        saturated=lc.sat_samples > 0, saturated_samples=lc.sat_samples,
        saturated_cells=[c for c in range(3) if lc.sat_bits & (1 << c)],
        lost_samples=lc.lost, gaps=lc.gaps, unflagged_gaps=lc.unflagged,
        model_max_force_n=model_f, model_max_moment_nm=model_m,
        residual_rms_force_n=res_f, residual_rms_moment_nm=res_m, notes=notes,
        stop_reason=stop_reason, status=status, sample_rate_range=rate_range, series=series)
    if kind == "sweep":
        from superb_experiments.analysis.sweep import analyze_sweep

        ts, qs, _, _ = sp.arrays(lc.t0_ns)
        result.sweep = analyze_sweep(result, k, (tj, qj, qdj), (ts, qs), opts)
    return result
