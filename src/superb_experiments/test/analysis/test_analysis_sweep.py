"""Frequency sweeps: the analysis finds the modes put into the synthetic rig."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from superb_experiments.analysis.campaign import analyze_campaign
from superb_experiments.analysis.plots import plot_campaign
from superb_experiments.analysis.run import analyze_run
from superb_experiments.analysis.synthetic_bags import Mode, SyntheticRunSpec, write_run

MODES = {1: (108.0, 146.0), 2: (91.0, 122.0)}


def _spec(dof: int, build: str, **kw: object) -> SyntheticRunSpec:
    # without counter-masses the rigid reactions are far larger, and so is the modes' share
    g = 10.0 if build == "unbalanced" else 1.0
    return SyntheticRunSpec(
        run_id=f"sweep_dof{dof}_{build}", dof=dof, build=build, kind="sweep", noise_n=0.05,
        chirp_duration=6.0, chirp_amplitude=5e-5,
        modes=tuple(Mode(f, zeta=0.02, gain_fx=2e-3 * g, gain_fy=1e-3 * g, gain_mz=4e-4 * g)
                    for f in MODES[dof]), **kw)


@pytest.mark.parametrize(("dof", "build"), [(1, "balanced"), (2, "unbalanced")])
def test_sweep_finds_the_modes(tmp_path: Path, dof: int, build: str) -> None:
    tr = write_run(tmp_path, _spec(dof, build))
    r = analyze_run(tr.path)
    assert r.kind == "sweep" and not r.saturated
    assert r.sweep["source"] == "drive/setpoints"
    found = r.sweep["eigenfrequencies_hz"]
    assert len(found) == len(MODES[dof]), found
    for want, got in zip(MODES[dof], found, strict=True):
        assert got == pytest.approx(want, abs=2.0)


def test_sweep_from_joint_states_only(tmp_path: Path) -> None:
    """Without drive/setpoints the 250 Hz joint states limit the band (noted), 91 Hz is found."""
    tr = write_run(tmp_path, _spec(2, "balanced", setpoint_batch=0))
    r = analyze_run(tr.path)
    assert r.sweep["source"] == "joint_states"
    assert r.sweep["band_hz"][1] < 125.0
    assert any("only up to" in n for n in r.sweep["notes"])
    assert r.sweep["eigenfrequencies_hz"][0] == pytest.approx(91.0, abs=2.0)


def test_sweep_campaign_and_bode_plot(tmp_path: Path) -> None:
    write_run(tmp_path, _spec(1, "balanced"))
    res = analyze_campaign(tmp_path / "synthetic")
    [sw] = res.sweeps
    assert sw["dof"] == 1 and sw["eigenfrequencies_hz"][0] == pytest.approx(108.0, abs=2.0)
    [png] = plot_campaign(res, tmp_path / "fig")
    assert png.name == "bode_sweep_dof1_balanced.png" and png.stat().st_size > 20_000


def test_resonance_gate_uses_the_coherence_next_to_the_peak() -> None:
    from superb_experiments.analysis.sweep import find_resonances

    f = np.arange(0.0, 200.0, 1.0)
    w0, zeta = 2 * np.pi * 91.0, 0.02
    s = 2j * np.pi * f
    h = 1.0 / (s * s + 2 * zeta * w0 * s + w0 * w0)
    coh = np.full(f.size, 0.3)
    coh[89:94] = [0.82, 0.86, 0.75, 0.84, 0.81]  # the peak bin itself (91 Hz) is below the gate
    assert find_resonances(f, h, coh, (10.0, 190.0)) == pytest.approx([91.0], abs=0.5)
    coh[86:97] = 0.5  # no coherent bin near the peak: not a resonance
    assert find_resonances(f, h, coh, (10.0, 190.0)) == []


def test_sweep_joint_states_keep_their_stamps(tmp_path: Path) -> None:
    """dq / qd of a chirp's encoder-quantised joint states says nothing about their timing: the
    `auto` joint time axis keeps a sweep's stamps (profiles may be re-timed)."""
    tr = write_run(tmp_path, _spec(1, "balanced", joint_noise_rad=6e-6))
    r = analyze_run(tr.path)
    assert not any("stamps disagree" in n for n in r.notes), r.notes
    assert any(abs(f - 108.0) < 2.0 for f in r.sweep["eigenfrequencies_hz"])


def test_a_resonance_needs_two_channels_by_default() -> None:
    from superb_experiments.analysis.sweep import merge_frequencies

    peaks = [(108.1, "fx"), (108.4, "fy"), (107.9, "mz"), (127.3, "fy"), (127.9, "fy")]
    assert merge_frequencies(peaks, min_channels=2) == [108.13]
    assert merge_frequencies(peaks, min_channels=1) == [108.13, 127.6]
    assert merge_frequencies(peaks, min_channels=3) == [108.13]
