"""Motion sources of the simulated load-cell DAQ: what the mechanism does at given times.

A source has a clock (``now()``, s, host monotonic: the DAQ samples up to it) and ``sample(t)``:
joint positions, velocities and accelerations (rad, rad/s, rad/s^2; arrays (n, 2)) at the
times ``t``. ``PlantMotion`` follows the simulated plant, ``CallableMotion`` wraps a function
of time, ``sine_motion`` is a synthetic one.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

__all__ = ["CallableMotion", "MotionArrays", "MotionSource", "PlantMotion", "sine_motion"]

#: (q, qd, qdd), each (n, 2): rad, rad/s, rad/s^2
MotionArrays = tuple[np.ndarray, np.ndarray, np.ndarray]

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


def _columns_of(t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
                ) -> np.ndarray | None:
    """The (n, 7) float array whose columns t, q, qd, qdd are (the plant's chunk:
    ``Plant._emit_chunk`` slices one fresh array), or None: then they are stacked."""
    base = t.base
    if not (isinstance(base, np.ndarray) and base.dtype == np.float64
            and base.flags.c_contiguous and base.shape == (t.size, 7)):
        return None
    start = base.ctypes.data
    for part, column in ((t, 0), (q, 1), (qd, 3), (qdd, 5)):
        if part.base is not base or part.ctypes.data - start != 8 * column:
            return None
    return base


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
    modes ring at their true frequencies in host time (a single offset would make the sampled
    motion hold and jump whenever the plant fell behind, which rings the modes). The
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
        block = _columns_of(t, q, qd, qdd)
        if block is None:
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
