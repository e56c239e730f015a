"""Simulated load-cell DAQ: the rig's base reactions as CAN FD frames on a python-can bus.

For the motion of a source (``.motion``: the plant of the simulated rig, or a synthetic motion)
it computes the base reactions at the DAQ's sample rate, passes them through the structure's
modes (``.modes``), maps the wrench onto the three cells, and adds what the thesis reports of
the real rig: environmental vibration (~0.4 N peak), cell gain error (+-0.1 %), pre-tension of
the rods, saturation, 24-bit quantisation and a DAQ clock tens of ppm off. Samples leave as CAN
FD frames of ``superb_drivers.loadcell.frames`` (``.daq_frames``) for the load-cell node.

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
from typing import TYPE_CHECKING, Any, cast

import can
import numpy as np

from superb_drivers.loadcell.backend import name_os_thread
from superb_drivers.loadcell.calibration import Calibration, default_calibration
from superb_drivers.loadcell.frames import (
    DEFAULT_ARBITRATION_ID,
    INT24_MAX,
    INT24_MIN,
    SAMPLES_PER_FRAME,
    STATUS_ADC_OVERRANGE,
    encode_frames,
)
from superb_drivers.sim.daq_frames import (
    MALFORMED_KINDS,
    PendingSamples,
    SimFrame,
    malformed_frame,
)
from superb_drivers.sim.modes import (
    FlexFilter,
    ModeFilter,
    ModelReactions,
    ReactionFn,
    StructuralMode,
    Vibration,
)
from superb_drivers.sim.motion import (
    CallableMotion,
    MotionArrays,
    MotionSource,
    PlantMotion,
)

if TYPE_CHECKING:
    from superb_drivers.sim.daq_link import DaqLink

__all__ = ["SimDaqConfig", "SimulatedDaq"]


# --- configuration ------------------------------------------------------------------------------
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
        link: DaqLink | None = None,
    ) -> None:
        """``link``: frames in blocks to another process (:mod:`.daq_link`), not one by one."""
        self.config = cfg = config or SimDaqConfig()
        self.link = link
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
        self._vibration = Vibration(cfg.sample_rate, cfg.vibration_n, cfg.noise_n, rng)
        self._modes = [ModeFilter(m, cfg.sample_rate) for m in cfg.modes]
        self._flex = [FlexFilter(m, cfg.sample_rate) for m in cfg.modes if m.coupling]
        self._lock = threading.Lock()
        self._bus: can.BusABC | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._t_start: float | None = None
        self._epoch_offset = time.time() - time.monotonic()
        self.k_next = 0  # next DAQ sample to acquire
        self._pending = PendingSamples()  # acquired, not framed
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
        if self.link is None:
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
        by_dof: dict[int, list[ModeFilter]] = {1: [], 2: []}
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
            skip = min(self._skip, raw.shape[0] + self._pending.n)
            self._skip -= skip
            connected = self._connected
        self._pending.append(raw, over, self.k_next)
        if skip:  # the lost samples are the oldest not yet framed ones
            self._pending.drop_oldest(skip)
            self.samples_skipped += skip
        frames = self._pending.take_frames()
        if frames is None:
            return 0
        first, allraw, allover = frames
        take = allraw.shape[0]
        m = take // SAMPLES_PER_FRAME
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

    def _frame_stamps(self, last_sample: np.ndarray, now: float) -> np.ndarray:
        """Host receive times: when the frame's last sample was taken, plus wire/driver latency.

        Modelled (so frames look like a continuous stream although the simulator works in chunks)
        from the sample time on host monotonic time, never later than now.
        """
        t = np.asarray(self.sample_time(last_sample), dtype=float) + self._epoch_offset
        latency = 3.0e-4 + self._rng.exponential(1.0e-4, t.shape)
        return np.minimum(t + latency, time.time())

    def _send(self, data: np.ndarray, stamps: np.ndarray) -> int:
        bus, aid = self._bus, self.config.arbitration_id
        if self.link is not None:  # one block (the link's receiver stamps the frames)
            self.frames_sent += (sent := self.link.send_block(data, aid))
            return sent
        if bus is None:
            return 0
        sent = 0
        for row, ts in zip(data, stamps, strict=True):
            msg = SimFrame(arbitration_id=aid, is_extended_id=False, is_fd=True,
                            bitrate_switch=True, data=row.tobytes(), timestamp=float(ts))
            bus.send(msg)
            sent += 1
        self.frames_sent += sent
        return sent

    def _send_malformed(self) -> int:
        with self._lock:
            kinds, self._malformed = self._malformed, []
        bus = self.link or self._bus
        if not kinds or bus is None:
            return 0
        for kind in kinds:
            data, fd = malformed_frame(kind)
            bus.send(can.Message(arbitration_id=self.config.arbitration_id,
                                 is_extended_id=False, is_fd=fd, data=data,
                                 timestamp=time.time()))
        return len(kinds)
