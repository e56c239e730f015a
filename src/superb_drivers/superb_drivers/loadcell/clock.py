"""DAQ sample clock -> host time, with drift estimation (numpy, no ROS).

The DAQ's sample clock is a crystal of its own (tens of ppm off the host), and frames reach the
host with a variable, always positive latency. The mapper

1. keeps, per bucket of `bucket_samples` samples, the observation with the least latency
   (receive time minus nominal sample time of the frame's last sample): the lower envelope;
2. fits a line through the bucket minima of the last `window_s` seconds -> estimated host time of
   any sample index (offset + drift);
3. publishes a piecewise-linear mapping that only ever changes its slope, by at most `max_slew`
   (relative), to converge on the fit over `horizon_s`: monotonic, continuous, never jumps.

During the first `warmup_buckets` buckets the mapping follows the fit directly (forward only).
Later, a discrepancy larger than `step_threshold_s` (the host clock was stepped) is corrected by a
single re-anchoring, counted in `steps` and reported: the only case where stamps jump.
"""

from __future__ import annotations

from collections import deque

import numpy as np


class ClockMapper:
    """Maps an unwrapped sample index to host time (s); see the module docstring."""

    def __init__(
        self,
        nominal_rate: float,
        bucket_samples: int = 1000,
        window_s: float = 30.0,
        horizon_s: float = 2.0,
        max_slew: float = 1000e-6,
        warmup_buckets: int = 3,
        step_threshold_s: float = 0.5,
    ) -> None:
        if nominal_rate <= 0:
            raise ValueError("nominal_rate must be positive")
        self.nominal_period = 1.0 / nominal_rate
        self.bucket_samples = bucket_samples
        self.max_buckets = max(3, int(window_s * nominal_rate / bucket_samples))
        self.horizon_samples = horizon_s * nominal_rate
        self.max_slew = max_slew
        self.warmup_buckets = warmup_buckets
        self.step_threshold_s = step_threshold_s
        self.steps = 0
        self._buckets: deque[tuple[int, int, float]] = deque()  # (bucket id, index, residual)
        self._t0: float | None = None  # host time origin of residuals
        # published mapping: t(k) = anchor_t + (k - anchor_k) * period
        self.anchor_k = 0
        self.anchor_t = 0.0
        self.period = self.nominal_period
        self._fit: tuple[float, float] | None = None  # (residual at k=0, extra s/sample)

    @property
    def initialised(self) -> bool:
        return self._t0 is not None

    def observe(self, end_index: np.ndarray, rx_time: np.ndarray) -> None:
        """Frames received: index one past each frame's last sample, and its receive time."""
        end_index = np.asarray(end_index, dtype=np.int64)
        rx_time = np.asarray(rx_time, dtype=np.float64)
        if end_index.size == 0:
            return
        last_sample = end_index - 1
        if self._t0 is None:
            self._t0 = float(rx_time[0] - last_sample[0] * self.nominal_period)
            self.anchor_k = int(last_sample[0])
            self.anchor_t = float(rx_time[0])
        resid = rx_time - self._t0 - last_sample * self.nominal_period
        bucket = last_sample // self.bucket_samples
        cuts = np.flatnonzero(np.diff(bucket)) + 1
        changed = False
        for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(bucket)], strict=True):
            j = int(a + np.argmin(resid[a:b]))
            bid = int(bucket[a])
            entry = (bid, int(last_sample[j]), float(resid[j]))
            if self._buckets and self._buckets[-1][0] == bid:
                if entry[2] < self._buckets[-1][2]:
                    self._buckets[-1] = entry
                    changed = True
            elif not self._buckets or bid > self._buckets[-1][0]:
                self._buckets.append(entry)
                changed = True
        while len(self._buckets) > self.max_buckets:
            self._buckets.popleft()
        if changed:
            self._refit()

    def _refit(self) -> None:
        if len(self._buckets) < 3:
            if self._buckets:
                self._fit = (min(b[2] for b in self._buckets), 0.0)
            return
        k = np.array([b[1] for b in self._buckets], dtype=np.float64)
        r = np.array([b[2] for b in self._buckets])
        km = k.mean()
        span = k.max() - k.min()
        slope = 0.0
        if span * self.nominal_period > 2.0:  # drift only from >= 2 s of data
            slope = float(np.dot(k - km, r - r.mean()) / np.dot(k - km, k - km))
            slope = float(np.clip(slope, -self.max_slew * self.nominal_period,
                                  self.max_slew * self.nominal_period))
        # lower envelope: shift the line down onto the lowest points
        intercept = float(np.min(r - slope * k))
        self._fit = (intercept, slope)

    def fit_time(self, index: int | float) -> float:
        """Host time of sample `index` according to the current fit (jumps when refitted)."""
        assert self._t0 is not None and self._fit is not None
        a, b = self._fit
        return self._t0 + index * (self.nominal_period + b) + a

    def drift_ppm(self) -> float:
        """Estimated DAQ clock error: + = the DAQ runs fast (its samples come more often)."""
        if self._fit is None:
            return 0.0
        return -self._fit[1] / self.nominal_period * 1e6

    def time_of(self, index: int) -> float:
        """Published host time of sample `index` (monotonic in index)."""
        return self.anchor_t + (index - self.anchor_k) * self.period

    def advance(self, index: int) -> None:
        """Re-anchor the published mapping at `index` and steer its slope toward the fit.

        Call this once per published block, with the block's first index (non-decreasing).
        """
        if self._fit is None or index < self.anchor_k:
            return
        t_now = self.time_of(index)
        target = self.fit_time(index)
        err = target - t_now
        if len(self._buckets) <= self.warmup_buckets and target > self.anchor_t:
            # warm-up (first few tenths of a second): follow the fit, still monotonic
            self.anchor_k, self.anchor_t = index, target
            self.period = self.nominal_period + self._fit[1]
            return
        if abs(err) > self.step_threshold_s:
            self.steps += 1
            self.anchor_k, self.anchor_t = index, target
            self.period = self.nominal_period + self._fit[1]
            return
        fit_period = self.nominal_period + self._fit[1]
        wanted = fit_period + err / self.horizon_samples
        lo = self.nominal_period * (1.0 - self.max_slew)
        hi = self.nominal_period * (1.0 + self.max_slew)
        self.anchor_k, self.anchor_t = index, t_now
        self.period = float(np.clip(wanted, lo, hi))

    def predict_index(self, host_time: float) -> int | None:
        """Sample index the fit expects at `host_time` (for counter resyncs)."""
        if self._fit is None or self._t0 is None:
            return None
        a, b = self._fit
        return int((host_time - self._t0 - a) / (self.nominal_period + b))
