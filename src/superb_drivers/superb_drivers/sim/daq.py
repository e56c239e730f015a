"""Simulated load-cell DAQ: the rig's base reactions as CAN FD frames on a python-can bus.

For the motion of a source (the plant of the simulated rig, or a synthetic motion) it computes
the base reactions with `superb_kinematics.dynamics.base_reactions` at the DAQ's sample rate,
passes each DoF's share through its lightly damped structural modes (second-order low-pass with
unit DC gain: the rigid reaction plus ringing after a move; thesis table III: 108 Hz for DoF 1,
91 Hz for DoF 2), adds the modes' direct response to each actuator's acceleration (what a sweep
of the balanced build sees, see `StructuralMode`), maps the wrench onto the three cells, and
adds what the thesis reports of the real rig: environmental vibration (~0.4 N peak), cell gain
error (+-0.1 %), pre-tension of the rods, saturation of the cells at their range, 24-bit
quantisation and a DAQ clock a few tens of ppm off. Samples leave as CAN FD frames in the
layout of `superb_drivers.loadcell.frames`, so the production load-cell node reads them through
its CAN FD path.

Time: the DAQ runs free on host monotonic time (the time axis of its motion source, `now()`);
sample k is taken at t_start + k / f_true, f_true = sample_rate * (1 + clock_ppm * 1e-6). Frames
carry modelled receive timestamps (sample time + ~0.4 ms latency), like a CAN controller's.

As-built cells (`apply_as_built_cells`, done by `for_plant` from the plant's parameters): the
true cells may differ from the calibration the load-cell node decodes with -- a gain error and
a zero offset per cell (`load_cells.cell_gains`, `cell_offsets_n`) and the lever arm of the x
cells (`x_cell_offset_m`) -- so the wrench is put on the cells with the as-built geometry and
gains, and decoded with the node's calibration, as on the real rig.

Test hooks: `inject_gap(n)`, `inject_malformed(kind)`, `disconnect()` / `reconnect()`;
`apply_load(wrench)` puts a known static load on the base (commissioning's known-load check).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol, cast

import can
import numpy as np
from scipy import signal

from superb_drivers.loadcell.backend import name_os_thread
from superb_drivers.loadcell.calibration import Calibration, default_calibration
from superb_drivers.loadcell.frames import (
    DEFAULT_ARBITRATION_ID,
    FRAME_BYTES,
    INT24_MAX,
    INT24_MIN,
    SAMPLES_PER_FRAME,
    STATUS_ADC_OVERRANGE,
    VERSION_OFFSET,
    encode_frames,
)

MotionArrays = tuple[np.ndarray, np.ndarray, np.ndarray]
ReactionFn = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]

MALFORMED_KINDS = ("short", "classic", "bad_version", "bad_count")


class _SimFrame(can.Message):
    """A can.Message with a cheap deep copy (the virtual bus deep-copies every frame it carries;
    the generic copy of the bytearray costs more than everything else the simulator does)."""

    __slots__ = ()

    def __deepcopy__(self, memo: dict[int, Any] | None) -> can.Message:
        return can.Message(timestamp=self.timestamp, arbitration_id=self.arbitration_id,
                           is_extended_id=self.is_extended_id, channel=self.channel,
                           dlc=self.dlc, data=self.data, is_fd=self.is_fd,
                           bitrate_switch=self.bitrate_switch)


# --- motion sources -----------------------------------------------------------------------------
class MotionSource(Protocol):
    """Where the DAQ's mechanism motion comes from."""

    def now(self) -> float:
        """Latest time (s) for which motion is available, on the source's own time axis."""

    def sample(self, t: np.ndarray) -> MotionArrays:
        """(q, qd, qdd), each (len(t), 2), at times t (non-decreasing, <= now())."""


class CallableMotion:
    """Wraps `motion_source(t) -> (q, qd, qdd)` (vectorised over t) on host monotonic time."""

    def __init__(self, fn: Callable[[np.ndarray], MotionArrays],
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._fn = fn
        self._clock = clock

    def now(self) -> float:
        return self._clock()

    def sample(self, t: np.ndarray) -> MotionArrays:
        q, qd, qdd = self._fn(t)
        n = len(t)
        return (np.broadcast_to(q, (n, 2)), np.broadcast_to(qd, (n, 2)),
                np.broadcast_to(qdd, (n, 2)))


def sine_motion(q0: Sequence[float], axis: int | None = None, amplitude: float = 0.0,
                frequency: float = 1.0, t0: float | None = None
                ) -> Callable[[np.ndarray], MotionArrays]:
    """At rest at q0, or q_axis = q0 + amplitude * sin(2 pi f (t - t0)) on one actuator."""
    q0a = np.asarray(q0, dtype=float).reshape(2)
    start = time.monotonic() if t0 is None else t0

    def fn(t: np.ndarray) -> MotionArrays:
        n = len(t)
        q = np.tile(q0a, (n, 1))
        qd = np.zeros((n, 2))
        qdd = np.zeros((n, 2))
        if axis is not None and amplitude != 0.0:
            w = 2.0 * math.pi * frequency
            ph = w * (np.asarray(t) - start)
            q[:, axis] += amplitude * np.sin(ph)
            qd[:, axis] = amplitude * w * np.cos(ph)
            qdd[:, axis] = -amplitude * w * w * np.sin(ph)
        return q, qd, qdd

    return fn


class PlantMotion:
    """Motion of the simulated plant, recorded through its chunk listener (one call per plant
    step, i.e. per SYNC, with the states of all its sub-steps; the per-sub-step listener for a
    plant without chunks).

    The DAQ runs free on host time, like a real one. The simulated drives step the plant in
    lock-step with SYNC, so plant time only advances when a SYNC is processed: a late SYNC
    stretches the motion in host time, and that is also how the master's setpoint and feedback
    stamps see it. Host time is therefore mapped to plant time piecewise linearly through knots
    (host time a plant step began, i.e. when its SYNC was sent, and plant time at its start),
    one per step: the DAQ sees the motion
    on the same time axis as the recorded setpoints and joint states, and the DAQ's structural
    modes ring at their true frequencies in host time. (A single offset, as before, made the
    sampled motion hold and jump whenever the plant fell behind, which rang the modes.) The
    source lags host time by `delay_s`, and never runs past the host time up to which the plant
    has stepped (`now()`): when the SYNC producer runs late and catches up
    (`MasterConfig.sync_catch_up`), the DAQ waits for the plant instead of sampling a state that
    does not exist yet. Only when the plant has not stepped for `max_wait_s` (no SYNC, no free
    run) does the DAQ run on, past the newest knot at rate 1 and then holding the newest state.
    """

    MAX_KNOTS = 4000

    def __init__(self, plant: Any, delay_s: float = 0.05, max_history_s: float = 1.0,
                 max_wait_s: float = 1.0) -> None:
        self._lock = threading.Lock()
        self._rows: list[tuple[float, ...]] = []
        self._chunks: list[np.ndarray] = []  # (n, 7) blocks [t, q, qd, qdd], oldest first
        self._chunk_rows = 0
        self._max_rows = int(max_history_s / float(getattr(plant, "substep", 1e-4)))
        self._plant = plant
        self.delay_s = delay_s
        self.max_wait_s = max_wait_s
        st = plant.state()
        self._knots_host: list[float] = [time.monotonic()]
        self._knots_plant: list[float] = [float(st.t)]
        self._tail = np.array([[st.t, *st.q, *st.qd, *st.qdd]], dtype=float)
        self._known_host = self._knots_host[0]  # host time up to which the plant has stepped
        self._chunked = hasattr(plant, "add_chunk_listener")
        if self._chunked:
            plant.add_chunk_listener(self._on_chunk)
        else:
            plant.add_step_listener(self._on_step)

    def close(self) -> None:
        if self._chunked:
            self._plant.remove_chunk_listener(self._on_chunk)
        else:
            self._plant.remove_step_listener(self._on_step)

    def _on_chunk(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> None:
        block = np.column_stack((t, q, qd, qdd))
        # the step began (plant time t_start) when its SYNC was sent (Plant.step_host_time)
        mono = float(getattr(self._plant, "step_host_time", time.monotonic()))
        t_start = float(t[0]) - (float(t[1] - t[0]) if t.size > 1 else 0.0)
        with self._lock:
            self._chunks.append(block)
            self._chunk_rows += block.shape[0]
            while self._chunk_rows - self._chunks[0].shape[0] >= self._max_rows:
                self._chunk_rows -= self._chunks.pop(0).shape[0]
            self._note_knot(mono, t_start)
            self._known_host = max(self._known_host, mono + float(t[-1]) - t_start)

    def _on_step(self, t: float, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> None:
        row = (t, float(q[0]), float(q[1]), float(qd[0]), float(qd[1]), float(qdd[0]),
               float(qdd[1]))
        mono = time.monotonic()
        with self._lock:
            self._rows.append(row)
            if len(self._rows) > self._max_rows:
                del self._rows[: len(self._rows) - self._max_rows]
            self._note_knot(mono, t)
            self._known_host = max(self._known_host, mono)

    def _note_knot(self, host: float, plant_t: float) -> None:
        """Add a (host, plant) knot; both must increase (a knot that would not is dropped)."""
        if host > self._knots_host[-1] and plant_t > self._knots_plant[-1]:
            self._knots_host.append(host)
            self._knots_plant.append(plant_t)
            if len(self._knots_host) > 2 * self.MAX_KNOTS:
                del self._knots_host[: self.MAX_KNOTS]
                del self._knots_plant[: self.MAX_KNOTS]

    def plant_time(self, t: np.ndarray, newest: float | None = None) -> np.ndarray:
        """Plant time for host times ``t`` (see the class docstring); ``newest`` caps it."""
        with self._lock:
            hk = np.array(self._knots_host)
            pk = np.array(self._knots_plant)
        t = np.asarray(t, dtype=float)
        tp = np.interp(t, hk, pk)
        beyond = t > hk[-1]
        if np.any(beyond):
            tp[beyond] = pk[-1] + (t[beyond] - hk[-1])
        if newest is not None:
            tp = np.minimum(tp, newest)
        return tp

    def now(self) -> float:
        host = time.monotonic() - self.delay_s
        with self._lock:
            known = self._known_host
        return host if host - known > self.max_wait_s else min(host, known)

    def sample(self, t: np.ndarray) -> MotionArrays:
        with self._lock:
            rows, self._rows = self._rows, []
            chunks, self._chunks, self._chunk_rows = self._chunks, [], 0
        parts = [self._tail, *chunks]
        if rows:
            parts.append(np.asarray(rows))
        hist = self._tail if len(parts) == 1 else np.vstack(parts)
        ts = hist[:, 0]
        tp = self.plant_time(t, float(ts[-1]))
        cols = [np.interp(tp, ts, hist[:, j]) for j in range(1, 7)]
        # keep what the next call may still need: the plant runs ahead of the sampled time (by
        # the source delay), so the rows after the last sampled plant time must not be dropped
        first = max(0, int(np.searchsorted(ts, float(tp[-1]) if tp.size else ts[-1])) - 2)
        first = max(first, hist.shape[0] - self._max_rows)
        self._tail = hist[first:]
        return (np.stack(cols[0:2], axis=1), np.stack(cols[2:4], axis=1),
                np.stack(cols[4:6], axis=1))


# --- configuration ------------------------------------------------------------------------------
@dataclass
class StructuralMode:
    """A lightly damped in-plane mode of one DoF's structure, seen by the load cells two ways:

    - the DoF's rigid base reaction passes through it (2nd-order low-pass, unit DC gain): the
      ringing after a move of the unbalanced build;
    - the DoF's actuator acceleration excites it directly through the flexibility of the links
      (a resonator of unit peak gain at ``frequency_hz``, zero at DC): ``coupling`` N of base force
      per rad/s^2 at resonance, along ``direction`` (fx, fy in N, mz in N m, per N). A rigid
      balanced mechanism has no base reaction at all; this term is what lets a frequency sweep
      find the modes of the balanced build, as on the real rig (thesis table III). The coupling
      and direction are illustrative assumptions, not measured values.
    """

    frequency_hz: float
    damping_ratio: float
    dof: int  # 1 or 2: the DoF whose base reaction drives this mode
    coupling: float = 0.06  # N per rad/s^2 of actuator acceleration, at resonance
    direction: tuple[float, float, float] = (0.8, 0.6, 0.05)


@dataclass
class SimDaqConfig:
    sample_rate: float = 10000.0
    clock_ppm: float = 30.0  # DAQ crystal error: + = samples come faster than nominal
    vibration_n: float = 0.4  # environmental vibration, approx. peak (3 sigma) per cell, N
    noise_n: float = 0.005  # white electrical noise per cell (1 sigma), N
    gain_error: float = 1e-3  # cell precision: gains drawn uniformly in +-gain_error
    preload_n: tuple[float, float, float] = (1.2, -0.8, 0.6)  # rod pre-tension per cell, N
    modes: list[StructuralMode] = field(default_factory=lambda: [
        StructuralMode(108.0, 0.02, 1, direction=(0.8, 0.6, 0.05)),
        StructuralMode(91.0, 0.02, 2, direction=(-0.6, 0.8, 0.05))])
    arbitration_id: int = DEFAULT_ARBITRATION_ID
    counter_start: int = 0
    chunk_s: float = 0.05  # how often the simulator computes and sends (s of DAQ time)
    seed: int | None = 1
    build: str = "balanced"
    params: str = "superb"


class ModelReactions:
    """(q, qd, qdd) -> base wrench (fx, fy, mz) at the load-cell point, from superb_kinematics."""

    def __init__(self, params: Any = "superb", build: str = "balanced") -> None:
        from superb_kinematics.dynamics import base_reactions
        from superb_kinematics.params import load_params

        self.params = load_params(params) if isinstance(params, str) else params
        self.build = build
        self._fn = base_reactions

    def __call__(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        fx, fy, mz = self._fn(self.params, q, qd, qdd, self.build, point="load_cells")
        return np.stack([fx, fy, mz], axis=1)


class _ModeFilter:
    """Unit-DC-gain 2nd-order low-pass on 3 channels, state kept across chunks (bilinear)."""

    def __init__(self, mode: StructuralMode, fs: float) -> None:
        w = 2.0 * math.pi * mode.frequency_hz
        b, a = signal.bilinear([w * w], [1.0, 2.0 * mode.damping_ratio * w, w * w], fs)
        self.b, self.a = b, a
        self.dof = mode.dof
        self.zi: np.ndarray | None = None

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self.zi is None:  # start in steady state for the first value
            self.zi = signal.lfilter_zi(self.b, self.a)[:, None] * x[0][None, :]
        y, self.zi = signal.lfilter(self.b, self.a, x, axis=0, zi=self.zi)
        return y


class _FlexFilter:
    """Resonator 2 zeta w s / (s^2 + 2 zeta w s + w^2) (unit peak gain, zero DC gain) from the
    DoF's actuator acceleration to its modal base wrench; state kept across chunks."""

    def __init__(self, mode: StructuralMode, fs: float) -> None:
        w = 2.0 * math.pi * mode.frequency_hz
        zw2 = 2.0 * mode.damping_ratio * w
        self.b, self.a = signal.bilinear([zw2, 0.0], [1.0, zw2, w * w], fs)
        self.k = mode.dof - 1
        self.wrench = mode.coupling * np.asarray(mode.direction, dtype=float)
        self.zi = np.zeros(max(len(self.a), len(self.b)) - 1)

    def __call__(self, qdd: np.ndarray) -> np.ndarray:
        y, self.zi = signal.lfilter(self.b, self.a, qdd[:, self.k], zi=self.zi)
        return y[:, None] * self.wrench[None, :]


class _Vibration:
    """Band-limited (5-150 Hz) random vibration per cell, scaled to ~peak/3 standard deviation."""

    def __init__(self, fs: float, peak_n: float, noise_n: float, rng: np.random.Generator) -> None:
        self.sos = signal.butter(2, [5.0, 150.0], btype="bandpass", fs=fs, output="sos")
        imp = signal.sosfilt(self.sos, np.r_[1.0, np.zeros(int(fs))])
        self.gain = (peak_n / 3.0) / math.sqrt(float(np.sum(imp * imp)))
        self.noise_n = noise_n
        self.rng = rng
        self.zi = np.zeros((self.sos.shape[0], 2, 3))

    def __call__(self, n: int) -> np.ndarray:
        w = self.rng.standard_normal((n, 3))
        y, self.zi = signal.sosfilt(self.sos, w, axis=0, zi=self.zi)
        return y * self.gain + self.noise_n * self.rng.standard_normal((n, 3))


# --- the simulated DAQ --------------------------------------------------------------------------
class SimulatedDaq:
    """A 10 kHz, 3-channel DAQ sending CAN FD frames on a python-can bus (see module docstring)."""

    def __init__(
        self,
        motion: MotionSource | Callable[[np.ndarray], MotionArrays],
        config: SimDaqConfig | None = None,
        channel: str = "loadcell",
        interface: str = "virtual",
        reactions: ReactionFn | None = None,
        calibration: Calibration | None = None,
    ) -> None:
        self.config = cfg = config or SimDaqConfig()
        self.motion: MotionSource = (
            cast(MotionSource, motion) if hasattr(motion, "now")
            else CallableMotion(motion))
        self.channel = channel
        self.interface = interface
        self._reactions = reactions or ModelReactions(cfg.params, cfg.build)
        self.calibration = calibration or default_calibration()
        #: where the cells truly are (the calibration's positions unless as-built)
        self.geometry = self.calibration
        self._load = np.zeros(3)  # a known static load on the base (apply_load)
        self.f_true = cfg.sample_rate * (1.0 + cfg.clock_ppm * 1e-6)
        rng = np.random.default_rng(cfg.seed)
        self._rng = rng
        self.gains = 1.0 + rng.uniform(-cfg.gain_error, cfg.gain_error, 3)
        self._vibration = _Vibration(cfg.sample_rate, cfg.vibration_n, cfg.noise_n, rng)
        self._modes = [_ModeFilter(m, cfg.sample_rate) for m in cfg.modes]
        self._flex = [_FlexFilter(m, cfg.sample_rate) for m in cfg.modes if m.coupling]
        self._lock = threading.Lock()
        self._bus: can.BusABC | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._t_start: float | None = None
        self._epoch_offset = time.time() - time.monotonic()
        self.k_next = 0  # next DAQ sample to acquire
        self._pend: list[tuple[np.ndarray, np.ndarray]] = []  # acquired, not framed: (raw, over)
        self._pend_first = 0  # DAQ counter of the first pending sample
        self._pend_n = 0
        # hooks
        self._skip = 0
        self._malformed: list[str] = []
        self._connected = True
        # counters for tests
        self.frames_sent = 0
        self.samples_acquired = 0
        self.samples_skipped = 0
        self.samples_withheld = 0
        self.send_errors = 0
        self.on_error: Callable[[BaseException], None] | None = None
        self._owns_motion = False

    def set_build(self, build: str) -> None:
        """Compute the reactions of another build from now on (the plant was rebuilt)."""
        if not isinstance(self._reactions, ModelReactions):
            raise TypeError("set_build needs the model's reactions (ModelReactions)")
        self._reactions = ModelReactions(self._reactions.params, build)

    @classmethod
    def for_plant(cls, plant: Any, channel: str = "loadcell", config: SimDaqConfig | None = None,
                  **kwargs: Any) -> SimulatedDaq:
        """A DAQ fed by a `superb_drivers.sim.plant.Plant`, with the plant's model and build."""
        dyn = plant.dynamics
        daq = cls(PlantMotion(plant), config=config, channel=channel,
                  reactions=ModelReactions(dyn.params, dyn.build), **kwargs)
        daq._owns_motion = True
        daq.apply_as_built_cells(dyn.params)
        return daq

    def apply_as_built_cells(self, params: Any) -> None:
        """Make the cells those of ``params.load_cells`` (a ``ModelParams``, e.g. an as-built
        overlay's merged set): gains ``cell_gains`` times the precision drawn at construction,
        offsets ``cell_offsets_n`` (N) added to the rod pre-tension, and the x cells at
        +-``x_cell_offset`` from the reference point; the calibration (what the node decodes
        with) is left as it is. Apply once: the gains and offsets compound."""
        cells = getattr(params, "load_cells", None)
        if cells is None:
            return
        self.gains = self.gains * np.asarray(cells.cell_gains, dtype=float)
        p0, p1, p2 = (float(a + b) for a, b in zip(
            self.config.preload_n, cells.cell_offsets, strict=True))
        self.config = replace(self.config, preload_n=(p0, p1, p2))
        lever = float(cells.x_cell_offset)
        self.geometry = replace(self.calibration, cells=tuple(  # type: ignore[arg-type]
            replace(c, position=(c.position[0], math.copysign(lever, c.position[1])))
            if c.axis == "x" else c for c in self.calibration.cells))

    def apply_load(self, wrench: Sequence[float] | None) -> None:
        """Put a known static load on the base from the next sample on: ``wrench`` = Fx, Fy
        (N), Mz (N m) about the load-cell reference point, in loadcell_link; None removes it.
        It adds to the mechanism's reactions and reaches the cells like them (as-built
        geometry and gains), not through the structural modes."""
        load = np.zeros(3) if wrench is None else np.asarray(wrench, dtype=float).reshape(3)
        with self._lock:
            self._load = load

    # --- hooks -----------------------------------------------------------------------------------
    def inject_gap(self, n: int) -> None:
        """Lose the next `n` samples (the counter jumps over them)."""
        if n < 1:
            raise ValueError("gap must be >= 1 sample")
        with self._lock:
            self._skip += n

    def inject_malformed(self, kind: str = "short", count: int = 1) -> None:
        """Send `count` malformed frames with the DAQ's id (kinds: MALFORMED_KINDS)."""
        if kind not in MALFORMED_KINDS:
            raise ValueError(f"kind must be one of {MALFORMED_KINDS}")
        with self._lock:
            self._malformed.extend([kind] * count)

    def disconnect(self) -> None:
        """Stop answering: samples are still acquired but never sent."""
        with self._lock:
            self._connected = False

    def reconnect(self) -> None:
        with self._lock:
            self._connected = True

    @property
    def connected(self) -> bool:
        return self._connected

    # --- life cycle ------------------------------------------------------------------------------
    def start(self) -> None:
        if self._thread is not None:
            return
        self._bus = can.Bus(interface=self.interface, channel=self.channel, fd=True,
                            preserve_timestamps=True)
        self._t_start = self.motion.now()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="sim-daq", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None
        if self._owns_motion and hasattr(self.motion, "close"):
            self.motion.close()
            self._owns_motion = False

    def __enter__(self) -> SimulatedDaq:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        name_os_thread("sim-daq")
        period = self.config.chunk_s
        while not self._stop.wait(period):
            try:
                self.step()
            except Exception as exc:  # keep the device alive; report through the hook
                self.send_errors += 1
                if self.on_error is not None:
                    self.on_error(exc)

    # --- acquisition -----------------------------------------------------------------------------
    def sample_time(self, k: np.ndarray | int) -> np.ndarray | float:
        """Time of DAQ sample k on the motion source's time axis."""
        assert self._t_start is not None
        return self._t_start + np.asarray(k) / self.f_true

    def step(self) -> int:
        """Acquire every sample that is due and send the complete frames; returns frames sent."""
        if self._t_start is None:
            self._t_start = self.motion.now()
        now = self.motion.now()
        k_due = math.floor((now - self._t_start) * self.f_true) + 1
        n = k_due - self.k_next
        if n <= 0:
            return self._send_malformed()
        n = min(n, int(self.f_true))  # at most 1 s per step (bounded work after a stall)
        k = self.k_next + np.arange(n)
        raw, over = self._acquire(k)
        self.k_next += n
        self.samples_acquired += n
        return self._frame_and_send(raw, over, now) + self._send_malformed()

    def _acquire(self, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cfg = self.config
        t = np.asarray(self.sample_time(k), dtype=float)
        q, qd, qdd = self.motion.sample(t)
        with self._lock:
            load = self._load
        wrench = self._wrench(q, qd, qdd) + load[None, :]
        cells = self.geometry.cells_from_wrench(wrench)
        cells = cells * self.gains + np.asarray(cfg.preload_n) + self._vibration(len(k))
        rng_n = self.calibration.range_n
        over = np.abs(cells) > rng_n
        cells = np.clip(cells, -rng_n, rng_n)  # the cell/amplifier saturates at its range
        counts = np.rint(self.calibration.counts_for_force(cells))
        counts = np.clip(counts, INT24_MIN, INT24_MAX).astype(np.int32)
        return counts, over.any(axis=1)

    def _wrench(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        total = self._reactions(q, qd, qdd)
        if not self._modes:
            return total
        flex = np.zeros_like(total)
        for fm in self._flex:
            flex += fm(qdd)
        return self._through_modes(total, q, qd, qdd) + flex

    def _through_modes(self, total: np.ndarray, q: np.ndarray, qd: np.ndarray,
                       qdd: np.ndarray) -> np.ndarray:
        """The rigid reaction, each DoF's share through its modes' low-pass."""
        moving = [bool(np.any(qd[:, j]) or np.any(qdd[:, j])) for j in (0, 1)]
        if not moving[1]:
            parts = {1: total, 2: np.zeros_like(total)}
        elif not moving[0]:
            parts = {1: np.zeros_like(total), 2: total}
        else:
            only1 = self._reactions(q, qd * [1.0, 0.0], qdd * [1.0, 0.0])
            parts = {1: only1, 2: total - only1}
        by_dof: dict[int, list[_ModeFilter]] = {1: [], 2: []}
        for m in self._modes:
            by_dof.setdefault(m.dof, []).append(m)
        out = np.zeros_like(total)
        for dof, part in parts.items():
            modes = by_dof.get(dof, [])
            if not modes:
                out += part
                continue
            # modes of one DoF in parallel, equal shares (each has unit DC gain)
            acc = np.zeros_like(part)
            for m in modes:
                acc += m(part)
            out += acc / len(modes)
        return out

    def _frame_and_send(self, raw: np.ndarray, over: np.ndarray, now: float) -> int:
        """Frame acquired samples (6 per frame) and send; a partial frame waits for more."""
        with self._lock:
            skip = min(self._skip, raw.shape[0] + self._pend_n)
            self._skip -= skip
            connected = self._connected
        if skip:
            # the lost samples are the oldest not yet framed ones
            self._append_pending(raw, over)
            self._drop_pending(skip)
            self.samples_skipped += skip
        else:
            self._append_pending(raw, over)
        m = self._pend_n // SAMPLES_PER_FRAME
        if m == 0:
            return 0
        allraw = np.concatenate([p[0] for p in self._pend])
        allover = np.concatenate([p[1] for p in self._pend])
        take = m * SAMPLES_PER_FRAME
        first = self._pend_first
        rest_raw, rest_over = allraw[take:], allover[take:]
        self._pend = [(rest_raw, rest_over)] if rest_raw.shape[0] else []
        self._pend_first = first + take
        self._pend_n = rest_raw.shape[0]
        if not connected:
            self.samples_withheld += take
            return 0
        frames_raw = allraw[:take].reshape(m, SAMPLES_PER_FRAME, 3)
        status = np.where(allover[:take].reshape(m, SAMPLES_PER_FRAME).any(axis=1),
                          STATUS_ADC_OVERRANGE, 0).astype(np.uint8)
        counters = self.config.counter_start + first + SAMPLES_PER_FRAME * np.arange(m)
        data = encode_frames(counters, frames_raw, status=status)
        stamps = self._frame_stamps(first + SAMPLES_PER_FRAME * (np.arange(m) + 1) - 1, now)
        return self._send(data, stamps)

    def _append_pending(self, raw: np.ndarray, over: np.ndarray) -> None:
        if self._pend_n == 0:  # invariant: _pend_first + _pend_n == k_next
            self._pend_first = int(self.k_next - raw.shape[0])
        self._pend.append((raw, over))
        self._pend_n += raw.shape[0]

    def _drop_pending(self, n: int) -> None:
        allraw = np.concatenate([p[0] for p in self._pend])
        allover = np.concatenate([p[1] for p in self._pend])
        self._pend = [(allraw[n:], allover[n:])] if allraw.shape[0] > n else []
        self._pend_first += n
        self._pend_n = allraw.shape[0] - n

    def _frame_stamps(self, last_sample: np.ndarray, now: float) -> np.ndarray:
        """Host receive times: when the frame's last sample was taken, plus wire/driver latency.

        Modelled (so frames look like a continuous stream although the simulator works in chunks)
        from the sample time on host monotonic time, never later than now.
        """
        t = np.asarray(self.sample_time(last_sample), dtype=float) + self._epoch_offset
        latency = 3.0e-4 + self._rng.exponential(1.0e-4, t.shape)
        return np.minimum(t + latency, time.time())

    def _send(self, data: np.ndarray, stamps: np.ndarray) -> int:
        bus = self._bus
        if bus is None:
            return 0
        aid = self.config.arbitration_id
        sent = 0
        for row, ts in zip(data, stamps, strict=True):
            msg = _SimFrame(arbitration_id=aid, is_extended_id=False, is_fd=True,
                            bitrate_switch=True, data=row.tobytes(), timestamp=float(ts))
            bus.send(msg)
            sent += 1
        self.frames_sent += sent
        return sent

    def _send_malformed(self) -> int:
        with self._lock:
            kinds, self._malformed = self._malformed, []
        bus = self._bus
        if not kinds or bus is None:
            return 0
        good = encode_frames([0], np.zeros((1, SAMPLES_PER_FRAME, 3), dtype=np.int32))[0]
        for kind in kinds:
            data = bytearray(good.tobytes())
            fd = True
            if kind == "short":
                data = data[:32]
            elif kind == "classic":
                data, fd = data[:8], False
            elif kind == "bad_version":
                data[VERSION_OFFSET] = 0x7F
            elif kind == "bad_count":
                data[4] = SAMPLES_PER_FRAME + 1
            assert len(data) in (8, 32, FRAME_BYTES)
            bus.send(can.Message(arbitration_id=self.config.arbitration_id,
                                 is_extended_id=False, is_fd=fd, data=bytes(data),
                                 timestamp=time.time()))
        return len(kinds)
