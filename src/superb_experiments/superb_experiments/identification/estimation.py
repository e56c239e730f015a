"""Weighted linear least squares of the inertial parameters, with what the data cannot tell.

Unknowns: the 20 parameters of ``regressor.PARAMETERS`` for each build that has runs
(``balanced.*`` from the balanced runs, ``unbalanced.*`` from the unbalanced ones), as
deviations from the nominal model, so that what the runs do not excite stays nominal
(minimum-norm solution). The rows are the low-passed Fx, Fy and Mz / d (d: the x cells' offset,
so a moment row counts like a cell force) of every sample inside each run's analysis window,
weighted by each channel's residual RMS (two passes).

Identifiability: the columns are scaled to unit norm and decomposed (SVD, through the
eigen-decomposition of the 40 x 40 normal matrix). Singular values
below ``rcond`` times the largest span the directions the runs do not excite; a parameter is
identified when it has (almost) no component along them (``null_tolerance``), else it is
named with the unexcited combinations it is part of. Uncertainties: covariance sigma^2 (A^T
A)^+ of the excited part, sigma^2 from the residuals, inflated by the residuals' correlation
time (the samples of a low-passed signal are not independent).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from superb_experiments.identification.regressor import N_PARAMS, PARAMETERS

BUILDS = ("balanced", "unbalanced")
CHANNELS = ("fx", "fy", "mz")


@dataclass
class RunRows:
    """One run's contribution: regressor Y (n, 3, 20) and measured minus nominal b (n, 3)."""

    id: str
    dof: int
    build: str
    Y: np.ndarray
    b: np.ndarray
    #: (n, 3, E) columns of campaign-wide nuisance parameters (the x cells' gain errors
    #: relative to the y cell: ``data.cell_gain_columns``); None: not modelled
    extra: np.ndarray | None = None


@dataclass
class Estimate:
    """Deviations from nominal of every build's parameters, and what supports them."""

    names: list[str]                 # "balanced.dof1.coupler.mx_kgm", ... (2 x 20)
    delta: np.ndarray                # (2P,) estimated deviation from nominal
    cov: np.ndarray                  # (2P, 2P), zero on unidentified directions
    identified: np.ndarray           # (2P,) bool: the parameter is identified on its own
    null_space: np.ndarray           # (2P, r0) unexcited directions (physical units, unit norm)
    singular_values: np.ndarray      # of the column-scaled matrix, descending
    condition: float                 # largest / smallest kept singular value
    rank: int
    residual_rms: dict[str, float]   # per channel, N (mz: N m)
    correlation_inflation: float
    samples: int
    builds: list[str] = field(default_factory=list)  # builds with rows
    extra: np.ndarray = field(default_factory=lambda: np.zeros(0))      # nuisance estimates
    extra_sigma: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def sigma(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.cov), 0.0, None))

    def block(self, build: str) -> slice:
        k = BUILDS.index(build)
        return slice(k * N_PARAMS, (k + 1) * N_PARAMS)


def _design(rows: Sequence[RunRows], weights: np.ndarray, n_extra: int
            ) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Stacked weighted A (N, 2P + E), b (N,), and each run's row indices."""
    blocks_a, blocks_b, where = [], [], []
    start = 0
    for r in rows:
        n = r.Y.shape[0]
        a = np.zeros((n, 3, 2 * N_PARAMS + n_extra))
        k = BUILDS.index(r.build)
        a[:, :, k * N_PARAMS:(k + 1) * N_PARAMS] = r.Y
        if n_extra and r.extra is not None:
            a[:, :, 2 * N_PARAMS:] = r.extra
        a = a * weights[None, :, None]
        blocks_a.append(a.reshape(3 * n, -1))
        blocks_b.append((r.b * weights[None, :]).reshape(-1))
        where.append(np.arange(start, start + 3 * n))
        start += 3 * n
    return np.concatenate(blocks_a), np.concatenate(blocks_b), where


def correlation_inflation(residual: np.ndarray, max_lag: int = 200) -> float:
    """1 + 2 sum of the residual's autocorrelation up to its first drop below 0.05 (>= 1)."""
    x = residual - residual.mean()
    n = x.size
    if n < 8 or not np.any(x):
        return 1.0
    lags = min(max_lag, n // 4)
    spec = np.fft.rfft(x, 2 * n)
    acf = np.fft.irfft(spec * np.conj(spec))[: lags + 1]
    acf = acf / acf[0]
    total = 0.0
    for k in range(1, lags + 1):
        if acf[k] < 0.05:
            break
        total += acf[k]
    return 1.0 + 2.0 * total


def estimate(rows: Sequence[RunRows], moment_arm: float, rcond: float = 1e-3,
             null_tolerance: float = 0.05, extra_prior_sigma: float | None = None) -> Estimate:
    """Least-squares deviations from nominal for ``rows`` (see the module docstring).

    ``extra_prior_sigma``: the nuisance parameters' (``RunRows.extra``) prior standard
    deviation (zero mean), as pseudo-measurement rows scaled so that the final covariance
    carries it (None: no prior)."""
    if not rows:
        raise ValueError("no runs to estimate from")
    weights = np.array([1.0, 1.0, 1.0 / moment_arm])
    n_extra = max((r.extra.shape[2] for r in rows if r.extra is not None), default=0)
    K = 2 * N_PARAMS + n_extra
    sol = None
    prior_scale = 1.0  # sqrt(sigma^2 * inflation) of the previous pass (weighted units)
    for _pass in range(2):
        A, b, where = _design(rows, weights, n_extra)
        n_meas = A.shape[0]
        if n_extra and extra_prior_sigma:
            Ap = np.zeros((n_extra, K))
            Ap[:, 2 * N_PARAMS:] = np.eye(n_extra) * prior_scale / extra_prior_sigma
            A, b = np.concatenate((A, Ap)), np.concatenate((b, np.zeros(n_extra)))
        norms = np.linalg.norm(A, axis=0)
        live = norms > 0.0
        As = np.zeros_like(A)
        As[:, live] = A[:, live] / norms[live]
        # singular values and right vectors from the 40 x 40 normal matrix (the tall SVD
        # costs seconds on a shared machine; cond <= 1 / rcond keeps the squares accurate)
        # (einsum: no multi-threaded BLAS, which stalls on a loaded 2-core machine)
        ev, V = np.linalg.eigh(np.einsum("ni,nj->ij", As, As))
        order = np.argsort(ev)[::-1]
        s = np.sqrt(np.clip(ev[order], 0.0, None))
        Vt = V[:, order].T
        keep = s > rcond * s[0] if s.size and s[0] > 0 else np.zeros(s.size, bool)
        r = int(keep.sum())
        sr, Vr = s[:r], Vt[:r].T
        xs = Vr @ ((Vr.T @ np.einsum("ni,n->i", As, b)) / sr**2)
        sol = np.zeros(K)
        sol[live] = xs[live] / norms[live]
        res = (b - np.einsum("ni,i->n", A, sol))[:n_meas]
        # per channel residual RMS (in the weighted units), for the second pass
        per = res.reshape(-1, 3)
        rms = np.sqrt(np.mean(per**2, axis=0))
        rms = np.where(rms > 0, rms, 1.0)
        if _pass == 0:
            weights = weights / rms
            infl0 = float(np.mean([correlation_inflation((res[w].reshape(-1, 3) / rms)[:, c])
                                   for w in where for c in range(3)]))
            prior_scale = float(np.sqrt(infl0))
    assert sol is not None
    n_rows = n_meas
    dof_free = max(n_rows - r, 1)
    sigma2 = float(res @ res) / dof_free
    # per run and channel: the rows of a run interleave Fx, Fy, Mz, whose lag-1 neighbours are
    # other channels (taken together the correlation time read about half of what it is)
    infl = float(np.mean([correlation_inflation(res[w].reshape(-1, 3)[:, c])
                          for w in where for c in range(3)]))
    cov_s = (Vr / sr**2) @ Vr.T * sigma2 * infl
    cov_k = np.zeros((K, K))
    li = np.flatnonzero(live)
    cov_k[np.ix_(li, li)] = cov_s[np.ix_(li, li)] / np.outer(norms[li], norms[li])
    null_s = Vt[r:].T if r < Vt.shape[0] else np.zeros((Vt.shape[1], 0))
    # dead columns (nothing excites them) are null directions too
    dead = np.flatnonzero(~live)
    basis = [null_s[:, j] for j in range(null_s.shape[1])
             if np.linalg.norm(null_s[live, j]) > 1e-9]
    basis += [np.eye(K)[d] for d in dead]
    N = np.stack(basis, axis=1) if basis else np.zeros((K, 0))
    projection = np.linalg.norm(N, axis=1) if N.size else np.zeros(K)
    identified = projection[:2 * N_PARAMS] < null_tolerance
    # null directions back in physical units, the parameters' part (each normalised)
    phys_k = np.zeros_like(N)
    for j in range(N.shape[1]):
        phys_k[:, j] = np.where(live, N[:, j] / np.where(live, norms, 1.0), N[:, j])
    P = phys_k[:2 * N_PARAMS]
    if P.shape[1]:
        U, sv, _ = np.linalg.svd(P, full_matrices=False)
        phys = U[:, sv > 1e-9 * max(float(sv.max()), 1e-300)]
    else:
        phys = P
    cov = cov_k[:2 * N_PARAMS, :2 * N_PARAMS]
    extra = sol[2 * N_PARAMS:]
    extra_sigma = np.sqrt(np.clip(np.diag(cov_k)[2 * N_PARAMS:], 0.0, None))
    sol = sol[:2 * N_PARAMS]
    per_w = res.reshape(-1, 3) / weights[None, :]
    rms_ch = np.sqrt(np.mean(per_w**2, axis=0))
    names = [f"{bld}.{p}" for bld in BUILDS for p in PARAMETERS]
    return Estimate(
        names=names, delta=sol, cov=cov, identified=identified, null_space=phys,
        singular_values=s, condition=float(s[0] / s[r - 1]) if r else float("inf"), rank=r,
        residual_rms={c: float(v) for c, v in zip(CHANNELS, rms_ch, strict=True)},
        correlation_inflation=infl, samples=n_rows // 3,
        builds=sorted({r.build for r in rows}, key=BUILDS.index), extra=extra,
        extra_sigma=extra_sigma)


def describe_direction(names: Sequence[str], v: np.ndarray, top: int = 4) -> str:
    """'0.71 balanced.dof1.theta.mx_kgm - 0.70 balanced.dof1.coupler.mx_kgm ...'."""
    order = np.argsort(-np.abs(v))[:top]
    parts = [f"{v[i]:+.2f} {names[i]}" for i in order if abs(v[i]) > 0.05]
    return " ".join(parts) if parts else "(none)"
