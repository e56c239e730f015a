"""Settling after the motion: on synthetic signals with a known decay (pure numpy), and on
synthetic bags whose structural mode rings after the move."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy import signal
from scipy.optimize import brentq
from superb_experiments.analysis.campaign import analyze_campaign
from superb_experiments.analysis.cli import main as analyze_main
from superb_experiments.analysis.options import AnalysisOptions
from superb_experiments.analysis.report import markdown, write_csv
from superb_experiments.analysis.run import analyze_run
from superb_experiments.analysis.settling import (
    NO_MOTION,
    NOT_SETTLED,
    SETTLED,
    reaction_settling,
    settling_time,
    tip_settling,
)
from superb_experiments.analysis.synthetic_bags import (
    START_THETA_DEG,
    Mode,
    SyntheticRunSpec,
    write_run,
)
from superb_kinematics.kinematics import forward_kinematics, q_from_theta
from superb_kinematics.params import load_params

DT = 1e-3          # the 1 ms bins the reactions are settled on
OPTS = AnalysisOptions()  # hold 0.1 s, bands 3x noise / 5 % peak, tip 1 % / 0.1 mm


def _last_exit(f: object, sigma: float, omega: float, t_env: float) -> float:
    """Last downward crossing of the band by A exp(-sigma tau) |cos(omega tau)| - band (``f``):
    on the last half period whose lobe still reaches the band, between its maximum (where
    tan(omega tau) = -sigma / omega) and its zero."""
    n = math.floor(omega * t_env / math.pi + 0.5)
    while n >= 0:
        t_max = (n * math.pi - math.atan(sigma / omega)) / omega
        t_zero = (n * math.pi + 0.5 * math.pi) / omega
        if t_max > 0 and f(t_max) > 0:  # type: ignore[operator]
            return brentq(f, t_max, t_zero, xtol=1e-12)  # type: ignore[arg-type]
        n -= 1
    raise AssertionError("no lobe above the band")


def test_exponential_decay_settles_at_its_analytic_time() -> None:
    t_end, amp, sigma, band = 1.0, 8.0, 6.0, 0.4
    t = np.arange(0.0, 3.0, DT)
    x = np.where(t < t_end, amp, amp * np.exp(-sigma * (t - t_end)))
    ts = settling_time(t, x, t_end, band, 0.1)
    assert ts == pytest.approx(math.log(amp / band) / sigma, abs=DT)   # 0.4993 s


def test_damped_sinusoid_settles_at_the_last_exit_of_its_lobes() -> None:
    t_end = 0.5
    for amp, zeta, freq, band in ((10.0, 0.02, 91.0, 0.5), (3.0, 0.05, 12.0, 0.2),
                                  (1.0, 0.1, 40.0, 0.05)):
        omega = 2 * math.pi * freq
        sigma = zeta * omega

        def f(tau: float, amp: float = amp, sigma: float = sigma, omega: float = omega,
              band: float = band) -> float:
            return amp * math.exp(-sigma * tau) * abs(math.cos(omega * tau)) - band

        t_env = math.log(amp / band) / sigma    # the envelope meets the band here
        expected = _last_exit(f, sigma, omega, t_env)
        assert t_env - math.pi / omega < expected <= t_env
        t = np.arange(0.0, t_end + t_env + 1.0, DT)
        tau = np.maximum(t - t_end, 0.0)
        x = np.abs(amp * np.exp(-sigma * tau) * np.cos(omega * tau))
        ts = settling_time(t, x, t_end, band, 0.1)
        assert ts == pytest.approx(expected, abs=2 * DT), (freq, ts, expected)


def test_a_recording_that_ends_first_is_not_settled() -> None:
    t = np.arange(0.0, 1.0, DT)
    x = 5.0 * np.exp(-2.0 * np.maximum(t - 0.5, 0.0))   # 4.5 at the end: still outside
    assert settling_time(t, x, 0.5, 0.5, 0.1) is None
    # back inside 0.458 s after the motion, less than the hold time before the recording ends
    assert settling_time(t, x, 0.5, 2.0, 0.1) is None
    assert settling_time(t, x, 0.5, 2.0, 0.0) == pytest.approx(math.log(5 / 2.0) / 2, abs=DT)
    assert settling_time(t[:0], x[:0], 0.5, 1.0, 0.1) is None


def test_settled_before_the_motion_ended_is_zero_and_nan_is_outside() -> None:
    t = np.arange(0.0, 1.0, DT)
    x = np.where(t < 0.3, 2.0, 0.0)
    assert settling_time(t, x, 0.5, 1.0, 0.1) == 0.0
    x[800] = np.nan   # an unknown sample cannot count as settled
    assert settling_time(t, x, 0.5, 1.0, 0.1) == pytest.approx(0.301, abs=DT)


def _reactions(noise: float, peak: float, ring: float) -> tuple[np.ndarray, ...]:
    """1 ms series: white noise at rest, a 0.2 s move (a peak along x), then a ringing mode."""
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 2.0, DT)
    move = (t >= 0.5) & (t <= 0.7)
    tau = np.maximum(t - 0.7, 0.0)
    mode = np.where(t > 0.7, ring * np.exp(-4.0 * tau) * np.sin(2 * np.pi * 30.0 * tau), 0.0)
    fx = np.where(move, peak * np.sin(np.pi * (t - 0.5) / 0.2), 0.0) + 0.8 * mode
    fy = 0.6 * mode
    mz = 0.1 * fx
    fx, fy, mz = (v + rng.normal(0.0, noise, t.size) for v in (fx, fy, mz))
    return t, fx, fy, mz


def test_reaction_band_is_the_larger_of_noise_and_peak() -> None:
    t, fx, fy, mz = _reactions(noise=0.01, peak=10.0, ring=2.0)
    f, m = reaction_settling(t, fx, fy, mz, (0.5, 0.7), (0.45, 1.0), OPTS)
    assert f.band_from == "peak" and f.peak == pytest.approx(10.0, rel=0.01)
    assert f.band == pytest.approx(0.05 * f.peak)
    quiet = t < 0.45
    assert f.noise_rms == pytest.approx(np.sqrt(np.mean((fx**2 + fy**2)[quiet])))
    assert m.noise_rms == pytest.approx(np.sqrt(np.mean(mz[quiet] ** 2)))
    # the ring (2 N, 4 1/s) leaves the 0.5 N band for good about ln(4) / 4 = 0.35 s after
    assert f.status == SETTLED and 0.3 < f.time_s < 0.35 and f.recorded_after_s == \
        pytest.approx(1.299)
    noisy = reaction_settling(*_reactions(noise=0.5, peak=10.0, ring=2.0), (0.5, 0.7),
                              (0.45, 1.0), OPTS)[0]
    assert noisy.band_from == "noise"
    assert noisy.band == pytest.approx(3.0 * noisy.noise_rms) and noisy.band > 0.05 * noisy.peak
    # no motion: nothing to settle from
    assert reaction_settling(t, fx, fy, mz, None, (0.0, 2.0), OPTS)[1].status == NO_MOTION


def test_reaction_band_without_a_rest_before_the_motion_is_the_peaks() -> None:
    t, fx, fy, mz = _reactions(noise=0.01, peak=10.0, ring=2.0)
    f, _ = reaction_settling(t, fx, fy, mz, (0.06, 0.7), (0.01, 1.0), OPTS)
    assert f.noise_rms is None and f.band_from == "peak" and f.band == pytest.approx(0.5,
                                                                                     rel=0.01)


def test_tip_settles_to_its_final_position() -> None:
    # the tip travels 40 mm along a direction, overshoots and rings about its final position
    t = np.arange(0.0, 2.0, 0.004)   # joint states at 250 Hz
    final = np.array([0.10, -0.35])
    u = np.array([0.6, 0.8])
    amp, sigma, omega = 2e-3, 5.0, 2 * np.pi * 8.0
    tau = np.maximum(t - 1.0, 0.0)
    s = np.clip((t - 0.6) / 0.4, 0.0, 1.0)
    xy = final + np.outer(-0.04 * (1 - s) + np.where(
        t > 1.0, amp * np.exp(-sigma * tau) * np.cos(omega * tau), 0.0), u)
    st = tip_settling(t, xy, (0.6, 1.0), OPTS)
    # the final position is the mean of the last 0.1 s: within 4 um of the true one here
    assert st.peak == pytest.approx(0.04, rel=1e-3) and st.band == pytest.approx(4e-4, rel=1e-3)
    assert st.band_from == "travel" and st.status == SETTLED

    def f(x: float) -> float:
        return amp * math.exp(-sigma * x) * abs(math.cos(omega * x)) - 4e-4

    expected = _last_exit(f, sigma, omega, math.log(amp / 4e-4) / sigma)
    assert st.time_s == pytest.approx(expected, abs=2 * 0.004)
    # a short move: the absolute minimum band (0.1 mm)
    small = tip_settling(t, final + (xy - final) * 0.05, (0.6, 1.0), OPTS)
    assert small.band == 1e-4 and small.band_from == "minimum"
    # still ringing above the band when the joint states end
    cut = t < 1.2
    late = tip_settling(t[cut], xy[cut], (0.6, 1.0), OPTS)
    assert late.status == NOT_SETTLED and late.time_s is None
    assert late.recorded_after_s == pytest.approx(0.196)
    json.dumps(late.summary())
    assert late.summary()["settled"] is False


# --- on synthetic bags: a structural mode rings after the move --------------------------------
MODE = Mode(12.0, zeta=0.05, gain_fx=0.04, gain_fy=0.03, gain_mz=0.01)


def _ring_spec(run_id: str, post_s: float, **kw: Any) -> SyntheticRunSpec:
    # a 0.1 rad move in 0.1 s and back (about 2 g): the mode rings ~4 N after it and takes about
    # 0.6 s to decay into the band; cell noise 5 mN as on the simulated rig
    return SyntheticRunSpec(run_id=run_id, dof=1, build="unbalanced", modes=(MODE,),
                            move_time_s=0.1, stroke_rad=0.1, post_s=post_s, noise_n=0.005,
                            seed=3, **kw)


def _mode_response(spec: SyntheticRunSpec, t: np.ndarray) -> np.ndarray:
    """The mode's output (unit DC gain) for the forward and back cycloids of ``spec``, simulated
    on its own (continuous-time, scipy.signal.lsim), independent of the bag writer."""
    T, S = spec.move_time_s, spec.stroke_rad

    def accel(tau: np.ndarray) -> np.ndarray:
        return np.where((tau > 0) & (tau < T), S * 2 * np.pi * np.sin(2 * np.pi * tau / T) / T**2,
                        0.0)

    qdd = accel(t - spec.pre_s) - accel(t - spec.pre_s - spec.period_s / 2)
    w = 2 * np.pi * MODE.freq_hz
    _, y, _ = signal.lsim(([w * w], [1.0, 2 * MODE.zeta * w, w * w]), qdd, t)
    return y


@pytest.fixture(scope="module")
def ringing(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    root = tmp_path_factory.mktemp("bags")
    long = _ring_spec("ring", post_s=1.5)
    short = _ring_spec("ring-short", post_s=0.3, joint_noise_rad=2e-3)
    return {"root": root / "synthetic", "long": (long, write_run(root, long)),
            "short": (short, write_run(root, short))}


def test_reactions_settle_when_the_mode_has_rung_down(ringing: dict[str, Any]) -> None:
    spec, tr = ringing["long"]
    r = analyze_run(tr.path)
    t_end = r.motion_window_s[1]
    # after the move the rigid-body reactions are zero: what is left is the mode
    t = np.arange(0.0, tr.motion_end_s + spec.post_s, 1e-4)
    y = np.abs(_mode_response(spec, t))
    after = t > tr.motion_end_s
    for key, gain, raw_peak in (("force", math.hypot(MODE.gain_fx, MODE.gain_fy),
                                 r.max_force_raw_n),
                                ("moment", MODE.gain_mz, r.max_moment_raw_nm)):
        s = r.settling[key]
        assert s.status == SETTLED and s.band_from == "peak"
        assert s.peak == pytest.approx(raw_peak, rel=0.02)  # 1 ms means vs raw samples
        assert s.band == pytest.approx(0.05 * s.peak)
        x = gain * y
        out = np.flatnonzero(after & (x > s.band))
        expected = t[out[-1]] - t_end
        # premise: the last lobe above the band and the first below it are more than 3x the
        # noise away from it, so the noise cannot move the exit by half a period
        peaks, _ = signal.find_peaks(np.where(after, x, 0.0))
        last_above = peaks[x[peaks] > s.band][-1]
        first_below = peaks[peaks > last_above][0]
        assert x[last_above] - s.band > 3 * s.noise_rms
        assert s.band - x[first_below] > 3 * s.noise_rms
        assert 0.3 < expected < 1.0
        assert s.time_s == pytest.approx(expected, abs=2e-3), key   # two 1 ms bins
    assert (r.settling_force_s, r.settling_moment_s) == (r.settling["force"].time_s,
                                                         r.settling["moment"].time_s)
    # the joint states follow the planned cycloids exactly: the tip is at rest when they end
    tip = r.settling["tip"]
    p = load_params("superb")
    q0 = q_from_theta(p, np.radians(START_THETA_DEG[1]))
    moved = q0 + np.array([spec.stroke_rad, 0.0])
    stroke = forward_kinematics(p, moved).xy - forward_kinematics(p, q0).xy
    assert tip.peak == pytest.approx(float(np.hypot(*stroke)), rel=1e-3)  # the travel
    assert tip.band == pytest.approx(0.01 * tip.peak) and tip.band > 1e-4
    assert tip.status == SETTLED and tip.time_s == 0.0 and r.settling_tip_s == 0.0


def test_a_recording_that_ends_while_ringing_says_so(ringing: dict[str, Any],
                                                      capsys: pytest.CaptureFixture) -> None:
    spec, tr = ringing["short"]
    r = analyze_run(tr.path)
    assert r.settling["force"].status == NOT_SETTLED and r.settling_force_s is None
    assert r.settling["moment"].status == NOT_SETTLED and r.settling_moment_s is None
    # the encoder noise (2 mrad) keeps the tip outside its 1 % band
    assert r.settling["tip"].status == NOT_SETTLED and r.settling_tip_s is None
    assert sum("not settled within the recording" in n for n in r.notes) == 3
    assert analyze_main([str(tr.path), "--json"]) == 0
    [doc] = json.loads(capsys.readouterr().out)["runs"]
    assert doc["settling_force_s"] is None and doc["settling"]["force"]["settled"] is False
    assert doc["settling"]["force"]["status"] == NOT_SETTLED
    end = tr.motion_end_s + spec.post_s  # the recording's end (the last 1 ms bin's centre)
    assert doc["settling"]["force"]["recorded_after_s"] == pytest.approx(
        end - r.motion_window_s[1], abs=1e-3)


def test_settling_in_the_tables_and_csv(ringing: dict[str, Any], tmp_path: Path) -> None:
    res = analyze_campaign(ringing["root"])
    section = markdown(res).split("## Settling after the motion", 1)[1].split("\n## ", 1)[0]
    rows = {cells[0]: cells for line in section.splitlines() if line.startswith("| ring")
            for cells in [[c.strip() for c in line.strip("|").split("|")]]}
    long = next(r for r in res.runs if r.id == "ring")
    # run | F [s] | band F | Mz [s] | band Mz | tip [s] | band tip [mm] | recorded after
    assert rows["ring"][1] == f"{long.settling_force_s:.3f}"
    assert rows["ring"][3] == f"{long.settling_moment_s:.3f}" and rows["ring"][5] == "0.000"
    assert rows["ring"][2] == f"{long.settling['force'].band:.3g}"
    assert [rows["ring-short"][i] for i in (1, 3, 5)] == ["not settled"] * 3
    write_csv(res, tmp_path)
    with (tmp_path / "runs.csv").open() as fh:
        table = {row["id"]: row for row in csv.DictReader(fh)}
    assert float(table["ring"]["settling_force_s"]) == pytest.approx(long.settling_force_s)
    assert table["ring-short"]["settling_force_s"] == ""
