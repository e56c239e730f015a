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
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rosbags.rosbag2 import StoragePlugin, Writer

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
from superb_experiments.analysis.synthetic_plant import (
    CENTRE_THETA_DEG,
    START_THETA_DEG,
    T0_NS,
    Mode,
    ModeBank,
    SyntheticRunSpec,
    SyntheticTruth,
    Trajectory,
)

# the spec's names are importable from here too: this module is where synthetic runs are made
__all__ = ["CENTRE_THETA_DEG", "START_THETA_DEG", "Mode", "SyntheticRunSpec", "SyntheticTruth",
           "iter_spec_dicts", "run_metadata", "write_campaign", "write_run"]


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
    traj = Trajectory(spec, p)
    fs = spec.sample_rate
    plant_build = spec.plant_build or spec.build
    d = model.x_cell_offset(p)
    rng_n = model.cell_range(p)
    run_dir = Path(root) / spec.campaign / spec.run_id
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    modes = ModeBank(spec.modes, fs)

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
