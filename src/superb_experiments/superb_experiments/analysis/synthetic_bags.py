"""Synthetic run bags with known content, for tests and benchmarks of the analysis.

A run is written the way the recorder writes one (docs/graph.md): a rosbag2 folder
``<root>/<campaign>/<run_id>/`` (mcap) with ``run.yaml`` beside the bag files, holding
``loadcell/blocks`` (superb_msgs/LoadCellBlock), ``joint_states`` (250 Hz), optionally
``drive/setpoints`` (1 kHz, batched) and the latched ``experiment/metadata``.

The plant behind the load cells is the rigid-body model (superb_kinematics) of ``plant_build``
for the trajectory, times ``reaction_scale``, plus lightly damped modes driven by the moving
actuator's acceleration, white noise and cell offsets (untared). So a test knows exactly what the
analysis should find: see :class:`SyntheticTruth`.

Generation is chunked (one second at a time), so memory stays bounded for long bags.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rosbags.rosbag2 import StoragePlugin, Writer
from scipy import signal

from superb_experiments.analysis import model
from superb_experiments.analysis.bagsource import (
    BLOCK_TYPE,
    JOINT_TYPE,
    METADATA_TYPE,
    TOPIC_BLOCKS,
    TOPIC_JOINTS,
    TOPIC_METADATA,
    TOPIC_SETPOINTS,
    typestore,
)

#: Thesis start poses (chapter 4, section IV), rad: psi_1 moves from (30, 135) deg, psi_2 from
#: (45, 150) deg; sweeps around the centre (45, 135) deg.
START_THETA_DEG = {1: (30.0, 135.0), 2: (45.0, 150.0)}
CENTRE_THETA_DEG = (45.0, 135.0)
T0_NS = 1_700_000_000_000_000_000  # an arbitrary epoch for the ROS stamps


@dataclass(frozen=True)
class Mode:
    """A lightly damped structural mode, driven by the moving actuator's acceleration.

    Output (N or N m) = gain * H(s) * qdd with H = w^2 / (s^2 + 2 zeta w s + w^2) (unit DC gain):
    gains in N s^2/rad (fx, fy) and N m s^2/rad (mz).
    """

    freq_hz: float
    zeta: float = 0.02
    gain_fx: float = 0.01
    gain_fy: float = 0.01
    gain_mz: float = 0.002


@dataclass
class SyntheticRunSpec:
    """What to put in one synthetic run (all SI, rad)."""

    run_id: str
    campaign: str = "synthetic"
    dof: int = 1
    build: str = "unbalanced"            # the build recorded in the metadata
    kind: str = "profile"                # "profile" or "sweep"
    plant_build: str | None = None       # build whose model reactions the plant makes (None: build)
    reaction_scale: float = 1.0          # multiplies the rigid-body reactions
    # profile: cycloidal move of the moving actuator by stroke_rad in move_time_s, and back
    stroke_rad: float = 0.25
    move_time_s: float = 0.25
    repetitions: int = 1                 # forward + back moves, one every period_s
    period_s: float = 1.0
    peak_tip_accel_g: float | None = None  # planned value written to the metadata (None: actual)
    # sweep: linear chirp of the moving actuator around the centre pose
    chirp_f0: float = 20.0
    chirp_f1: float = 200.0
    chirp_duration: float = 8.0
    chirp_amplitude: float = 2e-4        # rad
    pre_s: float = 0.3                   # at rest before the motion (tare window lives here)
    post_s: float = 0.5                  # at rest after it
    sample_rate: float = 10_000.0
    block_size: int = 100
    joint_rate: float = 250.0
    setpoint_rate: float = 1000.0
    setpoint_batch: int = 10             # cycles per drive/setpoints message (0: no setpoints)
    noise_n: float = 0.02                # white noise std per cell, N
    joint_noise_rad: float = 0.0         # encoder noise on joint_states positions
    offsets_n: tuple[float, float, float] = (0.3, -0.2, 0.1)  # cell offsets (y, x-, x+), untared
    modes: tuple[Mode, ...] = ()
    drop_blocks: tuple[int, ...] = ()    # blocks lost between DAQ and bag (gap_before stays 0)
    daq_gaps: dict[int, int] = field(default_factory=dict)  # block -> samples lost at the DAQ
    truncate_bytes: int = 0              # cut this many bytes off the end of the bag file
    stop_reason: str | None = "completed"  # run.yaml and the final metadata (None: never closed)
    rate_jitter_ppm: float = 0.0         # published sample_rate per block: fs (1 + u ppm), |u|<=1
    rate_changes: dict[int, float] = field(default_factory=dict)  # block -> published rate
    #                                      factor from that block on (an inconsistent bag)
    topics: tuple[str, ...] = (TOPIC_BLOCKS, TOPIC_JOINTS, TOPIC_SETPOINTS, TOPIC_METADATA)
    seed: int = 1


@dataclass
class SyntheticTruth:
    """What the analysis should find in the run (computed from the noise- and mode-free plant)."""

    path: Path
    samples: int                         # load-cell samples written to the bag
    lost_samples: int                    # samples lost (DAQ gaps + dropped blocks)
    peak_tip_accel_g: float
    max_force_n: float                   # plant rigid-body max |F| (after scale)
    max_moment_nm: float
    model_max_force_n: float             # model of ``build`` for the same trajectory
    model_max_moment_nm: float
    saturated: bool
    motion_start_s: float                # relative to the first sample
    motion_end_s: float


# --------------------------------------------------------------------------- trajectories
class _Trajectory:
    """Analytic q, qd, qdd (N, 2) of the spec, any time vector."""

    def __init__(self, spec: SyntheticRunSpec, p: Any) -> None:
        self.spec = spec
        k = spec.dof - 1
        theta0 = CENTRE_THETA_DEG if spec.kind == "sweep" else START_THETA_DEG[spec.dof]
        self.q0 = model.q_from_theta(p, np.radians(np.asarray(theta0, dtype=float)))
        self.k = k
        if spec.kind == "sweep":
            self.motion = (spec.pre_s, spec.pre_s + spec.chirp_duration)
        else:
            last = spec.pre_s + (spec.repetitions - 1) * spec.period_s + spec.period_s / 2
            self.motion = (spec.pre_s, last + spec.move_time_s)
        self.duration = self.motion[1] + spec.post_s

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = self.spec
        q = np.tile(self.q0, (t.size, 1))
        qd = np.zeros_like(q)
        qdd = np.zeros_like(q)
        if s.kind == "sweep":
            a, b, acc = self._chirp(t - s.pre_s)
        else:
            a, b, acc = (np.zeros_like(t) for _ in range(3))
            for r in range(s.repetitions):
                t_fwd = s.pre_s + r * s.period_s
                for start, sign in ((t_fwd, 1.0), (t_fwd + s.period_s / 2, -1.0)):
                    pa, pb, pc = self._cycloid(t - start)
                    a += sign * pa
                    b += sign * pb
                    acc += sign * pc
        q[:, self.k] += a
        qd[:, self.k] = b
        qdd[:, self.k] = acc
        return q, qd, qdd

    def _cycloid(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        T, S = self.spec.move_time_s, self.spec.stroke_rad
        x = np.clip(tau / T, 0.0, 1.0)
        inside = (tau > 0) & (tau < T)
        w = 2 * np.pi * x
        pos = S * (x - np.sin(w) / (2 * np.pi))
        vel = np.where(inside, S * (1 - np.cos(w)) / T, 0.0)
        acc = np.where(inside, S * 2 * np.pi * np.sin(w) / T**2, 0.0)
        return pos, vel, acc

    def _chirp(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A = amp * win(t) sin(phi), phi = 2 pi (f0 t + (f1 - f0) t^2 / (2 D)), Tukey-tapered."""
        s = self.spec
        D, f0, f1, amp = s.chirp_duration, s.chirp_f0, s.chirp_f1, s.chirp_amplitude
        inside = (tau >= 0) & (tau <= D)
        tt = np.clip(tau, 0, D)
        k = (f1 - f0) / D
        phi = 2 * np.pi * (f0 * tt + 0.5 * k * tt * tt)
        w = 2 * np.pi * (f0 + k * tt)          # dphi/dt
        wd = 2 * np.pi * k                     # d2phi/dt2
        # 0.2 s cosine ramps in and out keep q, qd, qdd continuous
        r = 0.2
        e = np.ones_like(tt)
        ed = np.zeros_like(tt)
        edd = np.zeros_like(tt)
        for sel, x, sgn in ((tt < r, tt / r, 1.0), (tt > D - r, (D - tt) / r, -1.0)):
            e = np.where(sel, 0.5 * (1 - np.cos(np.pi * x)), e)
            ed = np.where(sel, sgn * 0.5 * np.pi / r * np.sin(np.pi * x), ed)
            edd = np.where(sel, 0.5 * (np.pi / r) ** 2 * np.cos(np.pi * x), edd)
        sn, cs = np.sin(phi), np.cos(phi)
        pos = amp * e * sn
        vel = amp * (ed * sn + e * w * cs)
        acc = amp * (edd * sn + 2 * ed * w * cs + e * (wd * cs - w * w * sn))
        return (np.where(inside, pos, 0.0), np.where(inside, vel, 0.0),
                np.where(inside, acc, 0.0))


# --------------------------------------------------------------------------- writer
class _ModeBank:
    """Digital resonators (bilinear transform at the DAQ rate) with state across chunks."""

    def __init__(self, modes: Sequence[Mode], fs: float) -> None:
        self.items = []
        for m in modes:
            w = 2 * np.pi * m.freq_hz
            b, a = signal.bilinear([w * w], [1.0, 2 * m.zeta * w, w * w], fs)
            sos = signal.tf2sos(b, a)
            self.items.append((m, sos, np.zeros((sos.shape[0], 2))))

    def __call__(self, qdd: np.ndarray) -> np.ndarray:
        out = np.zeros((qdd.size, 3))
        for i, (m, sos, zi) in enumerate(self.items):
            y, zf = signal.sosfilt(sos, qdd, zi=zi)
            self.items[i] = (m, sos, zf)
            out += y[:, None] * np.array([m.gain_fx, m.gain_fy, m.gain_mz])
        return out


def run_metadata(spec: SyntheticRunSpec, peak_g: float) -> dict[str, Any]:
    """The run.yaml content of a synthetic run (the fields the analysis reads)."""
    theta0 = CENTRE_THETA_DEG if spec.kind == "sweep" else START_THETA_DEG[spec.dof]
    profile: dict[str, Any] = {
        "mode": "chirp" if spec.kind == "sweep" else "single_actuator",
        "dof": spec.dof,
        "start_theta": [math.radians(x) for x in theta0],
        "peak_tip_accel_g": float(spec.peak_tip_accel_g if spec.peak_tip_accel_g is not None
                                  else round(peak_g, 2)),
    }
    if spec.kind == "sweep":
        profile.update(chirp_f0=spec.chirp_f0, chirp_f1=spec.chirp_f1,
                       chirp_duration=spec.chirp_duration,
                       chirp_amplitude=spec.chirp_amplitude, start_time_s=spec.pre_s)
    else:
        profile.update(stroke_rad=spec.stroke_rad, move_time_s=spec.move_time_s)
    return {"campaign": spec.campaign, "run_id": spec.run_id, "dof": spec.dof,
            "build": spec.build, "kind": spec.kind, "repetitions": spec.repetitions,
            "profile": profile, "synthetic": True}


def _stamp(ns: int) -> Any:
    t = typestore().types["builtin_interfaces/msg/Time"]
    return t(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def _header(ns: int, frame: str) -> Any:
    return typestore().types["std_msgs/msg/Header"](stamp=_stamp(ns), frame_id=frame)


def write_run(root: str | Path, spec: SyntheticRunSpec) -> SyntheticTruth:
    """Write one synthetic run under ``root/<campaign>/<run_id>/`` and return its truth."""
    p = model.params("superb")
    store = typestore()
    T = store.types
    rng = np.random.default_rng(spec.seed)
    rng_rate = np.random.default_rng(spec.seed + 7919)  # own stream: noise stays as without
    traj = _Trajectory(spec, p)
    fs = spec.sample_rate
    plant_build = spec.plant_build or spec.build
    d = model.x_cell_offset(p)
    rng_n = model.cell_range(p)
    run_dir = Path(root) / spec.campaign / spec.run_id
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    modes = _ModeBank(spec.modes, fs)

    # truth from a fine, noise-free evaluation of the plant and the model on the motion window
    t_true = np.arange(0.0, traj.duration, 1.0 / fs)
    peak_a = 0.0
    maxf = maxm = mmaxf = mmaxm = 0.0
    for chunk in np.array_split(t_true, max(1, int(t_true.size // 20000))):
        q, qd, qdd = traj(chunk)
        a = model.tip_acceleration(p, q, qd, qdd)
        peak_a = max(peak_a, float(np.max(np.hypot(a[:, 0], a[:, 1]))))
        fx, fy, mz = model.base_reactions(p, q, qd, qdd, plant_build)
        maxf = max(maxf, spec.reaction_scale * float(np.max(np.hypot(fx, fy))))
        maxm = max(maxm, spec.reaction_scale * float(np.max(np.abs(mz))))
        fx, fy, mz = model.base_reactions(p, q, qd, qdd, spec.build)
        mmaxf = max(mmaxf, float(np.max(np.hypot(fx, fy))))
        mmaxm = max(mmaxm, float(np.max(np.abs(mz))))
    peak_g = peak_a / model.G
    meta = run_metadata(spec, peak_g)
    meta_yaml = yaml.safe_dump(meta, sort_keys=False)

    n_total = round(traj.duration * fs)
    n_blocks = n_total // spec.block_size
    lost = 0
    written = 0
    saturated = False
    names = ["actuator_1", "actuator_2"]
    with Writer(run_dir, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}
        types = {TOPIC_BLOCKS: BLOCK_TYPE, TOPIC_JOINTS: JOINT_TYPE,
                 TOPIC_SETPOINTS: JOINT_TYPE, TOPIC_METADATA: METADATA_TYPE}
        for topic in spec.topics:
            if topic == TOPIC_SETPOINTS and spec.setpoint_batch <= 0:
                continue
            conns[topic] = writer.add_connection("/" + topic, types[topic], typestore=store)

        def put(topic: str, ns: int, msg: Any, msgtype: str) -> None:
            if topic in conns:
                writer.write(conns[topic], ns, store.serialize_cdr(msg, msgtype))

        put(TOPIC_METADATA, T0_NS, T[METADATA_TYPE](
            header=_header(T0_NS, ""), campaign=spec.campaign, run_id=spec.run_id,
            bag_path=str(run_dir), software_version="synthetic", git_commit="", start_reason="test",
            stop_reason="", metadata_yaml=meta_yaml), METADATA_TYPE)

        rate_factor = 1.0                # published sample_rate / fs (the timing stays fs)
        sample_index = 1000  # DAQ counter does not start at 0
        next_joint = 0
        next_sp = 0
        blocks_per_chunk = max(1, int(fs // spec.block_size))
        for b0 in range(0, n_blocks, blocks_per_chunk):
            nb = min(blocks_per_chunk, n_blocks - b0)
            # time of each sample of these blocks (DAQ gaps advance the counter and the time)
            starts = []
            for b in range(b0, b0 + nb):
                gap = spec.daq_gaps.get(b, 0)
                sample_index += gap
                starts.append((b, sample_index, gap))
                sample_index += spec.block_size
            idx = np.concatenate([np.arange(s, s + spec.block_size) for _, s, _ in starts])
            t = (idx - 1000) / fs
            q, qd, qdd = traj(t)
            fx, fy, mz = model.base_reactions(p, q, qd, qdd, plant_build)
            w = spec.reaction_scale * np.stack((fx, fy, mz), axis=1)
            w += modes(qdd[:, traj.k])
            cy, cxn, cxp = model.load_cell_split(p, w[:, 0], w[:, 1], w[:, 2])
            cells = np.stack((cy, cxn, cxp), axis=1) + np.asarray(spec.offsets_n)
            cells += rng.normal(0.0, spec.noise_n, cells.shape)
            sat = np.abs(cells) >= rng_n
            cells = np.clip(cells, -rng_n, rng_n).astype(np.float32)
            satmask = (sat * np.array([1, 2, 4])).sum(axis=1).astype(np.uint8)
            counts = np.round(cells / rng_n * (2**23 - 1)).astype(np.int32)
            bfx = (cells[:, 1] + cells[:, 2]).astype(np.float32)
            bfy = cells[:, 0].astype(np.float32)
            bmz = ((cells[:, 1] - cells[:, 2]) * d).astype(np.float32)
            out: list[tuple[int, str, Any, str]] = []
            for j, (b, first, gap) in enumerate(starts):
                lost += gap
                sl = slice(j * spec.block_size, (j + 1) * spec.block_size)
                if b in spec.drop_blocks:
                    lost += spec.block_size
                    continue
                saturated |= bool(satmask[sl].any())
                stamp = T0_NS + round((first - 1000) / fs * 1e9)
                rate_factor = spec.rate_changes.get(b, rate_factor)
                rate = fs * rate_factor
                if spec.rate_jitter_ppm:
                    rate *= 1.0 + spec.rate_jitter_ppm * 1e-6 * rng_rate.uniform(-1.0, 1.0)
                msg = T[BLOCK_TYPE](
                    header=_header(stamp, "loadcell_link"), first_sample_index=first,
                    sample_rate=rate, sample_count=spec.block_size, gap_before=gap, tared=False,
                    raw_counts=counts[sl].ravel(), cell_forces=cells[sl].ravel(),
                    fx=bfx[sl], fy=bfy[sl], mz=bmz[sl], saturation=satmask[sl])
                out.append((stamp + 1_000_000 + int(spec.block_size / fs * 1e9), TOPIC_BLOCKS,
                            msg, BLOCK_TYPE))
            # joint states and setpoints due before the end of this chunk (vectorized)
            t_end = (sample_index - 1000) / fs
            n_j = math.floor(min(t_end, traj.duration) * spec.joint_rate - 1e-9) + 1
            if n_j > next_joint:
                tj = np.arange(next_joint, n_j) / spec.joint_rate
                jq, jqd, jqdd = traj(tj)
                if spec.joint_noise_rad:
                    jq = jq + rng.normal(0.0, spec.joint_noise_rad, jq.shape)
                eff = model.inverse_dynamics(p, jq, jqd, jqdd, spec.build)
                for i in range(tj.size):
                    ns = T0_NS + round(tj[i] * 1e9)
                    out.append((ns + 300_000, TOPIC_JOINTS, T[JOINT_TYPE](
                        header=_header(ns, ""), name=names, position=jq[i].copy(),
                        velocity=jqd[i].copy(), effort=eff[i].copy()), JOINT_TYPE))
                next_joint = n_j
            if spec.setpoint_batch > 0:
                per = spec.setpoint_batch / spec.setpoint_rate
                n_s = math.floor(t_end / per - 1e-9) + 1
                if n_s > next_sp:
                    ts = (np.arange(next_sp * spec.setpoint_batch, n_s * spec.setpoint_batch)
                          / spec.setpoint_rate)
                    sq, sqd, sqdd = traj(ts)
                    tau = model.inverse_dynamics(p, sq, sqd, sqdd, spec.build)
                    nb_ = spec.setpoint_batch
                    for i in range(n_s - next_sp):
                        sl = slice(i * nb_, (i + 1) * nb_)
                        ns = T0_NS + round(ts[i * nb_] * 1e9)
                        out.append((ns + 200_000, TOPIC_SETPOINTS, T[JOINT_TYPE](
                            header=_header(ns, ""), name=names, position=sq[sl].ravel(),
                            velocity=sqd[sl].ravel(), effort=tau[sl].ravel()), JOINT_TYPE))
                    next_sp = n_s
            out.sort(key=lambda x: x[0])
            for ns, topic, msg, msgtype in out:
                put(topic, ns, msg, msgtype)
                if topic == TOPIC_BLOCKS:
                    written += spec.block_size
        if spec.stop_reason is not None:  # the recorder's stop message
            end_ns = T0_NS + round(traj.duration * 1e9) + 2_000_000
            put(TOPIC_METADATA, end_ns, T[METADATA_TYPE](
                header=_header(end_ns, ""), campaign=spec.campaign, run_id=spec.run_id,
                bag_path=str(run_dir), software_version="synthetic", git_commit="",
                start_reason="test", stop_reason=spec.stop_reason, metadata_yaml=meta_yaml),
                METADATA_TYPE)
    run_doc = dict(meta)
    if spec.stop_reason is not None:
        run_doc["stop_reason"] = spec.stop_reason
    (run_dir / "run.yaml").write_text(yaml.safe_dump(run_doc, sort_keys=False))
    if spec.truncate_bytes:
        bag = next(run_dir.glob("*.mcap"))
        size = bag.stat().st_size
        with bag.open("r+b") as fh:
            fh.truncate(max(0, size - spec.truncate_bytes))
    return SyntheticTruth(
        path=run_dir, samples=written, lost_samples=lost, peak_tip_accel_g=peak_g,
        max_force_n=maxf, max_moment_nm=maxm, model_max_force_n=mmaxf,
        model_max_moment_nm=mmaxm, saturated=saturated, motion_start_s=traj.motion[0],
        motion_end_s=traj.motion[1])


def write_campaign(root: str | Path, specs: Sequence[SyntheticRunSpec]) -> list[SyntheticTruth]:
    """Write several runs (typically of one campaign)."""
    return [write_run(root, s) for s in specs]


def iter_spec_dicts(specs: Sequence[SyntheticRunSpec]) -> Iterator[dict[str, Any]]:
    for s in specs:
        yield asdict(s)
