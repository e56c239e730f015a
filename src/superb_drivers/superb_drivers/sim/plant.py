"""The simulated Super-B mechanism: 2-DoF rigid-body dynamics the simulated drives act on.

No ROS, no CAN, no clock: the plant advances only when :meth:`Plant.step` is called, so a
simulation is deterministic and can run in lock-step with SYNC (the simulated drives step it by
one SYNC period at every SYNC) or faster than real time (tests, benchmarks).

Model (``superb_kinematics``): state-dependent mass matrix M(q) (rotor inertia included) and bias
h(q, qd) for the balanced or unbalanced build, joint friction, applied actuator torques ``tau``:
``M qdd = tau - h - f(qd)``. The bias is quadratic in qd; M(q) and the coefficients of that
quadratic form are re-evaluated every ``model_period`` of simulated time (4 ms by default: M
changes by well under 1 % in 4 ms at the rig's speeds), interpolated on a grid of model calls
filled as the mechanism visits it (:class:`ModelTermsGrid`; a library call costs ~1 ms), h and
friction are evaluated from them at every sub-step (0.1 ms, the drive servo rate). Integration
is semi-implicit Euler.

Mechanical lock: a locked axis is held (qd = qdd = 0) whatever the torques; the lock reaction is
implicit. :meth:`force_motion` is a test hook that moves a locked axis anyway (a slipping lock),
a smooth (cosine) displacement of ``delta`` rad over ``duration`` s.

Listeners for other simulated devices (the simulated DAQ computes base reactions from the true
state): ``plant.add_chunk_listener(fn)`` calls ``fn(t, q, qd, qdd)`` once per :meth:`step` with
the states after each of its sub-steps (t (n,), q, qd, qdd (n, 2) fresh numpy arrays; the cheap
way, 1 kHz of calls in lock-step with SYNC); ``plant.add_step_listener(fn)`` calls
``fn(t, q, qd, qdd)`` after every sub-step (10 kHz of simulated time; q, qd, qdd of shape (2,));
``plant.state()`` returns a :class:`PlantState` snapshot. All are thread-safe with respect to
:meth:`step`.

Cost: the sub-steps are a feedback recursion (the drives' servo loops read the encoder at every
sub-step), so they run one by one in a tight loop; listener states are recorded as plain floats
and turned into arrays once per step; M(q) and G(q) are not re-evaluated while q has not changed
(a plant at rest costs no model calls).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from superb_drivers.drive.units import COUNTS_PER_RAD

if TYPE_CHECKING:
    from superb_kinematics.params import ModelParams

StepListener = Callable[[float, np.ndarray, np.ndarray, np.ndarray], None]
ChunkListener = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]

BUILDS = ("balanced", "unbalanced")


@dataclass(frozen=True)
class PlantState:
    """True state of the mechanism at simulated time ``t`` (s); arrays of shape (2,)."""

    t: float
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    locked: tuple[bool, bool]


class ModelDynamics:
    """M(q), h(q, qd) and friction from ``superb_kinematics`` (one place that knows its API)."""

    def __init__(self, params: ModelParams, build: str, friction: bool = True) -> None:
        from superb_kinematics import dynamics

        if build not in BUILDS:
            raise ValueError(f"build must be one of {BUILDS}, got {build!r}")
        self._dyn = dynamics
        self.params = params
        self.build = build
        self.friction_on = friction
        f = params.friction
        self._viscous, self._coulomb, self._smooth = f.viscous, f.coulomb, f.smoothing

    def mass_and_bias(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M (2,2), h (2,)) without friction."""
        M = self._dyn.mass_matrix(self.params, q, self.build)
        h = self._dyn.bias_torque(self.params, q, qd, self.build, friction=False)
        return np.asarray(M, dtype=float), np.asarray(h, dtype=float)

    def model_terms(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M (2,2), G (3,2)) at q: the bias is quadratic in qd,
        h = G[0] qd0^2 + G[1] qd1^2 + G[2] qd0 qd1 (two library calls, batched)."""
        terms = self.model_terms_at(np.asarray(q, dtype=float).reshape(1, 2))[0]
        return terms[:4].reshape(2, 2), terms[4:].reshape(3, 2)

    def model_terms_at(self, qs: np.ndarray) -> np.ndarray:
        """M and G of :meth:`model_terms` at each row of ``qs`` (n, 2), flattened: (n, 10)."""
        n = qs.shape[0]
        M = np.asarray(self._dyn.mass_matrix(self.params, qs, self.build), dtype=float)
        unit = np.tile(np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]), (n, 1))
        h = np.asarray(self._dyn.bias_torque(self.params, np.repeat(qs, 3, axis=0), unit,
                                             self.build, friction=False)).reshape(n, 3, 2)
        G = np.stack((h[:, 0], h[:, 1], h[:, 2] - h[:, 0] - h[:, 1]), axis=1)
        return np.concatenate((M.reshape(n, 4), G.reshape(n, 6)), axis=1)

    def friction(self, qd: float) -> float:
        if not self.friction_on:
            return 0.0
        return self._viscous * qd + self._coulomb * math.tanh(qd / self._smooth)


class ModelTermsGrid:
    """M(q) and G(q) of a :class:`ModelDynamics`, bilinearly interpolated between the nodes of a
    grid of ``spacing`` rad that is filled as the mechanism visits it.

    The library call costs ~1 ms (numpy on tiny arrays) and was a third of the simulated drives'
    time per SYNC in a moving plant; a visited cell costs four multiply-adds per term. Both terms
    are smooth in q (they vary on the scale of the link angles, ~1 rad): at 5 mrad spacing the
    interpolation error measured 5e-6 of the largest M term and 4e-5 of the largest G term
    (test/sim/test_plant.py bounds them at 1e-4 and 1e-3).
    """

    MAX_NODES = 60_000  # ~0.5 kB each as Python objects: ~30 MB; 1.2 x 1.2 rad at 5 mrad

    def __init__(self, dynamics: ModelDynamics, spacing: float = 5e-3) -> None:
        if spacing <= 0:
            raise ValueError("spacing must be > 0")
        self.dynamics = dynamics
        self.spacing = spacing
        self._nodes: dict[tuple[int, int], tuple[float, ...]] = {}

    def __call__(self, q0: float, q1: float) -> tuple[float, ...]:
        """(m00, m01, m10, m11, g00, g01, g10, g11, g20, g21) at q = (q0, q1)."""
        h = self.spacing
        x, y = q0 / h, q1 / h
        i, j = math.floor(x), math.floor(y)
        fx, fy = x - i, y - j
        keys = ((i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1))
        nodes = self._nodes
        missing = [k for k in keys if k not in nodes]
        if missing:
            if len(nodes) + len(missing) > self.MAX_NODES:
                nodes.clear()
                missing = list(keys)
            self._fill(missing)
        a, b, c, d = (nodes[k] for k in keys)
        w00, w10, w01, w11 = (1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy
        return tuple(w00 * p + w10 * r + w01 * s + w11 * t for p, r, s, t in zip(a, b, c, d,
                                                                                strict=True))

    def _fill(self, keys: list[tuple[int, int]]) -> None:
        qs = np.array(keys, dtype=float) * self.spacing
        for k, row in zip(keys, self.dynamics.model_terms_at(qs), strict=True):
            self._nodes[k] = tuple(float(v) for v in row)


class Plant:
    """Deterministically steppable 2-DoF Super-B (see module docstring)."""

    def __init__(self, dynamics: ModelDynamics, q0: tuple[float, float],
                 substep: float = 1e-4, counts_per_rad: float = COUNTS_PER_RAD,
                 model_period: float = 4e-3, model_grid: float | None = 5e-3) -> None:
        """``model_grid``: spacing (rad) of the :class:`ModelTermsGrid`; None = a library call
        at every re-evaluation (exact, ~25x slower)."""
        if substep <= 0 or model_period < 0:
            raise ValueError("substep must be > 0 and model_period >= 0")
        self.model_period = model_period
        self._model_t = -math.inf
        self._model_q: tuple[float, float] | None = None  # q at which _M, _G were evaluated
        self._terms: tuple[float, ...] = (1.0, 0.0, 0.0, 1.0, *(0.0,) * 6)  # M, G flattened
        self.dynamics = dynamics
        self.model_grid = model_grid
        self._grids: dict[str, ModelTermsGrid] = {}
        self._grid = self._model_terms_fn(dynamics)
        self.substep = substep
        self.counts_per_rad = counts_per_rad
        self._lock = threading.RLock()
        self._t = 0.0
        self._q = [float(q0[0]), float(q0[1])]
        self._qd = [0.0, 0.0]
        self._qdd = [0.0, 0.0]
        self._tau = [0.0, 0.0]
        self._locked = [False, False]
        self._forced: list[tuple[float, float, float, float] | None] = [None, None]
        self._listeners: list[StepListener] = []
        self.step_host_time = time.monotonic()  # see step()
        self._chunk_listeners: list[ChunkListener] = []

    def _model_terms_fn(self, dynamics: ModelDynamics) -> Callable[[float, float],
                                                                    tuple[float, ...]]:
        if self.model_grid is not None:
            # one grid per build, kept across counter-mass swaps (the demo swaps every run)
            grid = self._grids.get(dynamics.build)
            if grid is None or grid.dynamics.params is not dynamics.params:
                grid = self._grids[dynamics.build] = ModelTermsGrid(dynamics, self.model_grid)
            return grid
        return lambda q0, q1: tuple(float(v) for v in dynamics.model_terms_at(
            np.array([[q0, q1]]))[0])

    def set_build(self, build: str) -> None:
        """Swap the mechanism's build (counter-masses fitted or removed) between runs."""
        dynamics = ModelDynamics(self.dynamics.params, build, self.dynamics.friction_on)
        with self._lock:
            self.dynamics = dynamics
            self._grid = self._model_terms_fn(dynamics)
            self._model_q = None  # M(q), G(q) of the new build at the next step
            self._model_t = -math.inf

    # --- listeners / inspection ------------------------------------------------------------------
    def add_step_listener(self, fn: StepListener) -> None:
        """Call ``fn(t, q, qd, qdd)`` after every sub-step (from the stepping thread)."""
        with self._lock:
            self._listeners.append(fn)

    def remove_step_listener(self, fn: StepListener) -> None:
        with self._lock:
            self._listeners.remove(fn)

    def add_chunk_listener(self, fn: ChunkListener) -> None:
        """Call ``fn(t, q, qd, qdd)`` once per :meth:`step` with the states after each of its
        sub-steps: t (n,), q, qd, qdd (n, 2) (from the stepping thread)."""
        with self._lock:
            self._chunk_listeners.append(fn)

    def remove_chunk_listener(self, fn: ChunkListener) -> None:
        with self._lock:
            self._chunk_listeners.remove(fn)

    def state(self) -> PlantState:
        with self._lock:
            return PlantState(self._t, np.array(self._q), np.array(self._qd), np.array(self._qdd),
                              np.array(self._tau), (self._locked[0], self._locked[1]))

    @property
    def t(self) -> float:
        return self._t

    def position(self, axis: int) -> float:
        return self._q[axis]

    def velocity(self, axis: int) -> float:
        return self._qd[axis]

    def encoder_counts(self, axis: int) -> int:
        """Quantised encoder reading (increments) of an axis."""
        return math.floor(self._q[axis] * self.counts_per_rad + 0.5)

    # --- lock ------------------------------------------------------------------------------------
    def set_locked(self, axis: int, locked: bool) -> None:
        """Fit (True) or remove (False) the mechanical lock of an axis (0 or 1)."""
        with self._lock:
            self._locked[axis] = bool(locked)
            if locked:
                self._qd[axis] = 0.0
                self._qdd[axis] = 0.0
            self._forced[axis] = None

    def locked(self, axis: int) -> bool:
        return self._locked[axis]

    def force_motion(self, axis: int, delta: float, duration: float = 0.05) -> None:
        """Test hook: move a locked axis by ``delta`` rad over ``duration`` s (a slipping lock)."""
        if duration <= 0:
            raise ValueError("duration must be > 0")
        with self._lock:
            if not self._locked[axis]:
                raise ValueError(f"axis {axis} is not locked")
            self._forced[axis] = (self._t, duration, self._q[axis], float(delta))

    # --- integration -----------------------------------------------------------------------------
    def step(self, torque_fn: Callable[[float], tuple[float, float]], duration: float,
             host_time: float | None = None) -> None:
        """Advance by ``duration`` s in sub-steps; ``torque_fn(t)`` gives the actuator torques.

        ``torque_fn`` is called once per sub-step (the drives' servo loops read the encoders
        through :meth:`encoder_counts` inside it). ``host_time``: the host monotonic time at
        which the step begins physically (e.g. when the SYNC that triggers it was sent; default
        now), kept in :attr:`step_host_time` for the chunk listeners (the simulated DAQ maps
        host to plant time with it).
        """
        self.step_host_time = time.monotonic() if host_time is None else host_time
        n = max(1, round(duration / self.substep))
        dt = duration / n
        with self._lock:
            q = self._q
            qd = self._qd
            qdd = self._qdd
            if self._t - self._model_t >= self.model_period - 1e-12:
                # M and G depend on q only: at rest (q bit-identical) the last ones still hold
                qkey = (q[0], q[1])
                if qkey != self._model_q:
                    self._terms = self._grid(q[0], q[1])
                    self._model_q = qkey
                self._model_t = self._t
            m00, m01, m10, m11, g00, g01, g10, g11, g20, g21 = self._terms
            det = m00 * m11 - m01 * m10
            fr = self.dynamics.friction
            locked = self._locked
            listeners = self._listeners
            record = bool(self._chunk_listeners)
            rows: list[tuple[float, float, float, float, float, float, float]] = []
            t = self._t
            for _ in range(n):
                t0, t1 = torque_fn(t)
                self._tau = [t0, t1]
                v0, v1 = qd
                h0 = g00 * v0 * v0 + g10 * v1 * v1 + g20 * v0 * v1
                h1 = g01 * v0 * v0 + g11 * v1 * v1 + g21 * v0 * v1
                r0 = t0 - h0 - fr(v0)
                r1 = t1 - h1 - fr(v1)
                held0, held1 = locked[0], locked[1]
                if not (held0 or held1):
                    a0 = (m11 * r0 - m01 * r1) / det
                    a1 = (-m10 * r0 + m00 * r1) / det
                    qdd[0] = a0
                    qdd[1] = a1
                    v0 += a0 * dt
                    v1 += a1 * dt
                    qd[0] = v0
                    qd[1] = v1
                    q[0] += v0 * dt
                    q[1] += v1 * dt
                else:
                    self._step_held(t + dt, dt, r0, r1, m00, m01, m10, m11)
                t += dt
                self._t = t
                if listeners:
                    aq, aqd, aqdd = np.array(q), np.array(qd), np.array(qdd)
                    for fn in listeners:
                        fn(t, aq, aqd, aqdd)
                if record:
                    rows.append((t, q[0], q[1], qd[0], qd[1], qdd[0], qdd[1]))
            if record:
                self._emit_chunk(rows)

    def _emit_chunk(self, rows: list[tuple[float, float, float, float, float, float, float]]
                    ) -> None:
        """The chunk listeners with the states after each sub-step of a step: ``rows`` of
        (t, q0, q1, qd0, qd1, qdd0, qdd1)."""
        arr = np.array(rows)
        ts, aq = arr[:, 0], arr[:, 1:3]
        aqd, aqdd = arr[:, 3:5], arr[:, 5:7]
        for cfn in self._chunk_listeners:
            cfn(ts, aq, aqd, aqdd)

    def _step_held(self, t_next: float, dt: float, r0: float, r1: float, m00: float,
                   m01: float, m10: float, m11: float) -> None:
        """One sub-step with at least one axis held by its lock (forced motion possible)."""
        held = [self._locked[0], self._locked[1]]
        acc = [0.0, 0.0]
        forced_state = [self._forced_motion(k, t_next) for k in (0, 1)]
        if held[0] and held[1]:
            pass
        elif held[0]:
            a0 = forced_state[0][2] if forced_state[0] else 0.0
            acc = [a0, (r1 - m10 * a0) / m11]
        else:
            a1 = forced_state[1][2] if forced_state[1] else 0.0
            acc = [(r0 - m01 * a1) / m00, a1]
        for k in (0, 1):
            if held[k]:
                fs = forced_state[k]
                if fs is not None:
                    self._q[k], self._qd[k], self._qdd[k] = fs
                else:
                    self._qd[k] = 0.0
                    self._qdd[k] = 0.0
            else:
                self._qdd[k] = acc[k]
                self._qd[k] += acc[k] * dt
                self._q[k] += self._qd[k] * dt

    def _forced_motion(self, axis: int, t: float) -> tuple[float, float, float] | None:
        """(q, qd, qdd) of a forced locked-axis motion at time t, or None."""
        f = self._forced[axis]
        if f is None:
            return None
        t_start, duration, q_start, delta = f
        s = min(max((t - t_start) / duration, 0.0), 1.0)
        w = math.pi / duration
        q = q_start + 0.5 * delta * (1.0 - math.cos(math.pi * s))
        if s >= 1.0:
            return q, 0.0, 0.0
        qd = 0.5 * delta * w * math.sin(math.pi * s)
        qdd = 0.5 * delta * w * w * math.cos(math.pi * s)
        return q, qd, qdd


def make_plant(params: str | ModelParams = "superb", build: str = "balanced",
               q0: tuple[float, float] | None = None, friction: bool = True,
               substep: float = 1e-4, model_grid: float | None = 5e-3) -> Plant:
    """A plant for a parameter set name/path (or a ModelParams), at ``q0`` (default: the thesis
    start pose for psi_2 moves, theta = (45, 150) deg); ``model_grid``: see :class:`Plant`."""
    from superb_kinematics.kinematics import q_from_theta
    from superb_kinematics.params import load_params

    p = load_params(params) if isinstance(params, str) else params
    if q0 is None:
        q = q_from_theta(p, np.radians([45.0, 150.0]))
        q0 = (float(q[0]), float(q[1]))
    return Plant(ModelDynamics(p, build, friction), q0, substep=substep, model_grid=model_grid)
