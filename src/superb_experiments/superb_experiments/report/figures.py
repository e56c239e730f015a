"""The report's figures as inline SVG (matplotlib, Agg; no display, no files).

- :func:`reactions_svg`: thesis figures 10-12, |F| and Mz against time of a matched pair (or one
  run), measured and model, balanced and unbalanced;
- :func:`bode_svg`: appendix F, gain, phase and coherence of a sweep with its eigenfrequencies,
  the bins whose coherence is below the gate drawn faint and shaded, and the phase there wrapped
  to +-180 deg (an unwrapped phase through incoherent bins runs off to thousands of degrees).

Print and greyscale: every curve differs from the others in line style, not only in colour;
axes are labelled with units; fonts are at least 8 pt at the figure's print width (17 cm).
Long series are reduced to a min/max envelope per display column so the SVG stays small and
the peaks stay drawn. Each SVG's element ids carry a prefix of its own, so several figures can
live in one HTML document.
"""

from __future__ import annotations

import io
import re
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from superb_experiments.analysis.plots import display_series, model_series
from superb_experiments.analysis.result import RunResult

WIDTH_IN = 6.7  # 17 cm: a printed A4 page's text width
#: (colour, dashes) per build and source: distinct in greyscale through the dashes
STYLES = {("unbalanced", "measured"): ("#b2182b", "solid"),
          ("unbalanced", "model"): ("#67001f", (0, (1.2, 1.2))),
          ("balanced", "measured"): ("#2166ac", (0, (6, 2))),
          ("balanced", "model"): ("#053061", (0, (6, 2, 1.2, 2)))}
MAX_POINTS = 1500  # envelope columns of a long series


def _envelope(t: np.ndarray, y: np.ndarray, n: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """At most 2 n points: the min and max of y in each of n equal time columns (in order)."""
    if t.size <= 2 * n:
        return t, y
    edges = np.linspace(t[0], t[-1], n + 1)
    idx = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, n - 1)
    starts = np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])
    out_t, out_y = [], []
    for a, b in zip(starts, [*starts[1:], t.size], strict=True):
        seg = y[a:b]
        i, j = a + int(np.argmin(seg)), a + int(np.argmax(seg))
        for k in sorted({i, j}):
            out_t.append(t[k])
            out_y.append(y[k])
    return np.asarray(out_t), np.asarray(out_y)


def _svg(fig: plt.Figure, prefix: str) -> str:
    """The figure as an ``<svg>`` element (no XML prolog), ids prefixed with ``prefix``."""
    buf = io.StringIO()
    with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": prefix}):
        fig.savefig(buf, format="svg", metadata={"Date": None})
    plt.close(fig)
    text = buf.getvalue()
    text = text[text.index("<svg"):]
    text = re.sub(r'\bid="([^"]+)"', lambda m: f'id="{prefix}-{m.group(1)}"', text)
    text = re.sub(r'(href="#|url\(#)([^")]+)', lambda m: f"{m.group(1)}{prefix}-{m.group(2)}",
                  text)
    # scale with the page: the viewBox stays, the fixed size goes
    text = re.sub(r'<svg([^>]*?) width="[^"]+" height="[^"]+"', r'<svg\1', text, count=1)
    return text.replace("<svg", f'<svg role="img" class="figure" data-figure="{prefix}"', 1)


def _style(ax: plt.Axes) -> None:
    ax.grid(True, which="both", alpha=0.3, lw=0.5)
    ax.tick_params(labelsize=8)


def reactions_svg(runs: Sequence[RunResult], prefix: str, lowpass_hz: float = 0.0) -> str:
    """|F| and Mz over time from the motion's start; measured and model of each run."""
    fig, (ax_f, ax_m) = plt.subplots(2, 1, sharex=True, figsize=(WIDTH_IN, 4.6),
                                     layout="constrained")
    for r in runs:
        build = r.build if r.build in ("balanced", "unbalanced") else "unbalanced"
        t, f, m = display_series(r, lowpass_hz)
        colour, dash = STYLES[(build, "measured")]
        for ax, y in ((ax_f, f), (ax_m, m)):
            ax.plot(*_envelope(t, y), color=colour, ls=dash, lw=1.0,
                    label=f"{r.build} measured ({r.id})")
        mod = model_series(r)
        if mod is not None:
            colour, dash = STYLES[(build, "model")]
            for ax, y in ((ax_f, mod[1]), (ax_m, mod[2])):
                ax.plot(*_envelope(mod[0], y), color=colour, ls=dash, lw=1.3,
                        label=f"{r.build} model")
    ax_f.set_ylabel("shaking force |F| [N]", fontsize=9)
    ax_m.set_ylabel("shaking moment $M_z$ [N m]", fontsize=9)
    ax_m.set_xlabel("time from the motion's start [s]", fontsize=9)
    for ax in (ax_f, ax_m):
        _style(ax)
    fig.legend(*ax_f.get_legend_handles_labels(), loc="outside upper center", fontsize=8,
               ncols=2 if len(runs) > 1 else 1, frameon=False)
    return _svg(fig, prefix)


def _wrapped_deg(h: np.ndarray) -> np.ndarray:
    return np.degrees(np.angle(h))


def trusted_phase(h: np.ndarray, good: np.ndarray) -> np.ndarray:
    """Phase in degrees: unwrapped along each run of trusted bins (``good``), each run starting
    within +-180 deg; NaN elsewhere."""
    out = np.full(h.shape, np.nan)
    idx = np.flatnonzero(good)
    if idx.size == 0:
        return out
    runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    for seg in runs:
        ph = np.degrees(np.unwrap(np.angle(h[seg])))
        out[seg] = ph - 360.0 * np.round(ph[0] / 360.0)
    return out


def low_coherence_bands(f: np.ndarray, good: np.ndarray) -> list[tuple[float, float]]:
    """Frequency intervals (Hz) of consecutive untrusted bins."""
    bad = np.flatnonzero(~good)
    if bad.size == 0:
        return []
    out = []
    df = float(f[1] - f[0]) if f.size > 1 else 1.0
    for seg in np.split(bad, np.flatnonzero(np.diff(bad) > 1) + 1):
        out.append((float(f[seg[0]] - 0.5 * df), float(f[seg[-1]] + 0.5 * df)))
    return out


def bode_svg(r: RunResult, prefix: str, min_coherence: float) -> str:
    """Gain, phase and coherence of a sweep run; low-coherence bins faint, shaded and named."""
    sw = r.sweep or {}
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(WIDTH_IN, 6.4), layout="constrained",
                             gridspec_kw={"height_ratios": [2, 1.3, 1]})
    lo, hi = sw.get("band_hz", [1.0, 500.0])
    dashes = {"fx": "solid", "fy": (0, (5, 2)), "mz": (0, (1.2, 1.2))}
    colours = {"fx": "#1b7837", "fy": "#762a83", "mz": "#e08214"}
    units = {"fx": "N s²/rad", "fy": "N s²/rad", "mz": "N m s²/rad"}
    common_bad: np.ndarray | None = None
    f_common: np.ndarray | None = None
    for c, ch in sw.get("channels", {}).items():
        f, h, coh = ch["f"], ch["h"], ch["coherence"]
        sel = (f >= lo) & (f <= hi) & np.isfinite(h)
        f, h, coh = f[sel], h[sel], coh[sel]
        good = coh >= min_coherence
        gain = 20 * np.log10(np.maximum(np.abs(h), 1e-30))
        kw = {"color": colours.get(c, "k"), "ls": dashes.get(c, "solid"), "lw": 1.0}
        axes[0].semilogx(f, np.where(good, gain, np.nan), label=f"{c} / q̈ [dB re 1 {units[c]}]",
                         **kw)
        axes[0].semilogx(f, np.where(good, np.nan, gain), alpha=0.3, **{**kw, "lw": 0.7})
        axes[1].semilogx(f, trusted_phase(h, good), label=c, **kw)
        axes[1].semilogx(f, np.where(good, np.nan, _wrapped_deg(h)), alpha=0.25,
                         **{**kw, "lw": 0.6})
        axes[2].semilogx(f, coh, label=c, **kw)
        common_bad = ~good if common_bad is None else common_bad & ~good
        f_common = f
    if common_bad is not None and f_common is not None:
        for a, b in low_coherence_bands(f_common, ~common_bad):
            for ax in axes:
                ax.axvspan(a, b, color="0.85", lw=0, zorder=0)
    axes[2].axhline(min_coherence, color="k", ls=(0, (3, 3)), lw=0.8)
    axes[2].annotate(f"gate {min_coherence:g}", (1.0, min_coherence), xycoords=("axes fraction",
                     "data"), xytext=(-4, 3), textcoords="offset points", ha="right", fontsize=8)
    for fr in sw.get("eigenfrequencies_hz", []):
        for ax in axes:
            ax.axvline(fr, color="k", ls=(0, (1, 2)), lw=0.9)
        axes[0].annotate(f"{fr:.1f} Hz", (fr, 1.0), xycoords=("data", "axes fraction"),
                         xytext=(3, -12), textcoords="offset points", fontsize=8)
    axes[0].set_ylabel("gain [dB]", fontsize=9)
    axes[1].set_ylabel("phase [deg]", fontsize=9)
    axes[1].set_ylim(-200, 200)
    axes[1].set_yticks([-180, -90, 0, 90, 180])
    axes[2].set_ylabel("coherence", fontsize=9)
    axes[2].set_ylim(0, 1.05)
    axes[2].set_xlabel("frequency [Hz]", fontsize=9)
    for ax in axes:
        _style(ax)
    axes[0].legend(fontsize=8, loc="lower left")
    return _svg(fig, prefix)
