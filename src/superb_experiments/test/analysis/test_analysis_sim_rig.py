"""The analysis on bags made by the simulated rig (issues 7 and 22): a balanced and an unbalanced
run of DoF 1 at 1.6 G and a frequency sweep of each DoF through the campaign script, then
``analyze_campaign`` on the bags.

The plant is the as-built rig ``as_built/thesis.yaml`` (DoF 1's counter-masses too light, theta_j
and inertias off), the software nominal, as on the real rig. The analysed reactions are judged
against the truth -- the reactions the as-built set itself computes for the recorded joint states
(``analysis.truth.reaction_mismatch``) -- and the same comparison against the nominal model must
exceed the tolerance the truth meets, so the check could see a plant built otherwise than the
model. Also checked: the planned peak tip acceleration, the measured reductions, the simulated
DAQ's structural modes (108 Hz DoF 1, 91 Hz DoF 2, `superb_drivers.sim.daq.SimDaqConfig`), and a
complete, gap-free recording. Then the rig is stopped and one of its bags is replayed while the
recorder records it again: the same messages, by value.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from superb_drivers.sim.as_built import load_rig_params
from superb_experiments.analysis.campaign import analyze_campaign
from superb_experiments.analysis.run import AnalysisOptions
from superb_experiments.analysis.truth import ReactionMismatch, reaction_mismatch
from superb_experiments.recording.reader import open_run
from superb_kinematics.params import load_params

from tests.harness.recorder_topics import (
    committed,
    recorder_clients,
    start_req,
    stop_req,
    values_equal,
)
from tests.harness.ros_graph import scripted_operator
from tests.harness.sim_graph import start_sim_graph

pytestmark = [pytest.mark.topic, pytest.mark.sim_e2e]

PLAN = """\
campaign: simcheck
description: DoF 1 at 1.6 G, balanced and unbalanced
defaults: {repetitions: 1, settle_time: 0.4, sample_rate: 1000.0}
runs:
  - id: "dof1-1.6g-{build}"
    matrix: {build: [balanced, unbalanced]}
    dof: 1
    peak_tip_accel_g: 1.6
  - id: "sweep-dof{dof}"
    matrix: {dof: [1, 2]}
    kind: sweep
    build: balanced
    settle_time: 0.3
    chirp: {f0_hz: 10.0, f1_hz: 150.0, duration_s: 4.0, amplitude_rad: 1.0e-4}
"""
# (the thesis plan's sweep amplitude, 4 s up to 150 Hz instead of 8 s up to 200 Hz: the modes
# are below 110 Hz)
MODES_HZ = {1: 108.0, 2: 91.0}  # the simulated DAQ's defaults
AS_BUILT = "thesis"
#: the low-pass of the comparison, on both sides alike (so its own distortion cancels): the
#: 0.25 s moves' band, not the simulated vibration (5-150 Hz) nor the modes (91-108 Hz)
TRUTH_LOWPASS_HZ = 10.0


def tolerance(m: ReactionMismatch) -> dict[str, float]:
    """What the truth must meet, rms over the analysis window: the simulated DAQ's vibration
    and cell precision left by the low-pass (about 0.05 N, 0.007 N m measured), plus 1 % of
    the reference's peak for the Savitzky-Golay qdd and the structural modes' lag."""
    return {"rms_force_error_n": 0.08 + 0.01 * m.reference_max_force_n,
            "rms_moment_error_nm": 0.02 + 0.01 * m.reference_max_moment_nm}


def peak_misses(m: ReactionMismatch) -> dict[str, bool]:
    """Whether the low-passed measured peaks miss the reference's by more than the vibration's
    excursions (0.1 N, 0.02 N m) plus 10 %."""
    return {"force": abs(m.measured_max_force_n - m.reference_max_force_n)
            > 0.1 + 0.1 * m.reference_max_force_n,
            "moment": abs(m.measured_max_moment_nm - m.reference_max_moment_nm)
            > 0.02 + 0.1 * m.reference_max_moment_nm}


REPLAYED = ["/loadcell/blocks", "/joint_states", "/drive/state", "/drive/setpoints",
            "/end_effector_state"]


def test_reductions_peaks_and_modes_from_simulated_rig_bags(ros_graph: Any, tmp_bags: Path,
                                                      tmp_path: Path) -> None:
    # nothing auto-confirmed: a scripted operator answers the campaign's lock prompts
    # composed: in the processes layout the load cells are stamped on receipt, on the wall clock,
    # and a sweep's FRF against the lock-stepped setpoints found a spurious mode (docs/operating.md)
    start_sim_graph(ros_graph, tmp_bags, as_built=AS_BUILT, operator_timeout=60.0,
                    layout="composed")
    plan = tmp_path / "simcheck.yaml"
    plan.write_text(PLAN)
    out = ros_graph.run("superb_experiments", "campaign", str(plan), "--sim", "--yes",
                        "--retries", "1", "--wait-sequencer", "60", timeout=240,
                        input=scripted_operator())
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    assert out.stdout.count(">>> Fit the mechanical lock") >= 4  # each run asked the operator

    # the default coherence gate (0.8): the simulated rig stamps everything on the nominal
    # SYNC schedule, so the chirp and the load cells share one time axis (docs/drives.md)
    res = analyze_campaign(tmp_bags / "simcheck", opts=AnalysisOptions(lowpass_hz=60.0))
    for sweep in res.sweeps:
        # the configured mode of the swept DoF is found, within two of the 1 Hz bins, and
        # nothing else (a resonance must show in two of Fx, Fy, Mz)
        found = sweep["eigenfrequencies_hz"]
        assert len(found) == 1 and abs(found[0] - MODES_HZ[sweep["dof"]]) < 2.0, sweep
    assert sorted(s["dof"] for s in res.sweeps) == [1, 2]
    ok = [r for r in res.runs if r.status == "ok" and r.kind != "sweep"]
    assert {r.build for r in ok} == {"balanced", "unbalanced"}, [r.id for r in res.runs]
    for r in ok:
        assert r.lost_samples == 0 and r.gaps == 0 and not r.saturated, r.id
        # measured from the recorded joint states (4 ms apart, stamped with their SYNCs): the
        # analysis' smoothing takes ~1 % off a 1.6 g peak; 1.54-1.60 measured
        assert r.peak_tip_accel_g == pytest.approx(1.6, rel=0.06), r.id
    # judged against the truth: the as-built plant's own reactions for the recorded motion
    truth = load_rig_params("superb", AS_BUILT).params
    nominal = load_params("superb")
    figures: dict[Any, dict[str, Any]] = {}
    for r in ok:
        against = {name: reaction_mismatch(r.series, r.window_s, p, str(r.build),
                                           lowpass_hz=TRUTH_LOWPASS_HZ)
                   for name, p in (("truth", truth), ("nominal", nominal))}
        figures[r.build] = against
    print(f"mismatch ({TRUTH_LOWPASS_HZ:g} Hz low-pass):", figures)
    for r in ok:
        against = figures[r.build]
        for key, tol in tolerance(against["truth"]).items():
            assert getattr(against["truth"], key) <= tol, (r.id, key, against)
        # the low-passed measured peaks are the truth's
        assert not any(peak_misses(against["truth"]).values()), (r.id, against)
    # not circular: the nominal model misses the balanced run's as-built imbalance (DoF 1's
    # counter-masses too light) by more than the tolerance the truth meets, in the force and
    # in the moment, and its peaks are not the measured ones
    nominal_fit = figures["balanced"]["nominal"]
    for key, tol in tolerance(nominal_fit).items():
        assert getattr(nominal_fit, key) > tol, (key, figures)
    assert all(peak_misses(nominal_fit).values()), figures
    unbal = next(r for r in ok if r.build == "unbalanced")
    assert unbal.model_max_force_n > 3.0
    [red] = [x for x in res.reductions if x.dof == 1]
    assert red.model_force_reduction > 0.99 and red.model_moment_reduction > 0.95
    # measured: what is left of the balanced build is vibration and the cells' precision
    assert red.force_reduction > 0.85 and red.moment_reduction > 0.85

    # replay round trip: only the recorder stays; the unbalanced run is replayed and recorded
    for proc in ros_graph.processes:
        if proc.name in ("sim_rig", "sim_devices", "drive_node", "loadcell_node",
                         "kinematics_node", "sequencer"):
            proc.stop()
    original = Path(unbal.path)
    start, stop = recorder_clients(ros_graph.node)
    reply = ros_graph.call(start, start_req("replayed", "unbalanced"))
    assert reply.success, reply.message
    replayed = Path(reply.bag_path)
    player = ros_graph.start("superb_experiments", "replay", str(original), "--quiet",
                             "--wait-subscribers", "20")
    ros_graph.wait_until(lambda: not player.alive(), 90, "the replay to finish")
    assert player.popen.returncode == 0, player.log_text()
    with open_run(original, required_topics=REPLAYED) as run:
        before = {t: [m for _ts, m in run.read(t)] for t in REPLAYED}
    ros_graph.wait_until(lambda: all(committed(replayed, t) >= len(before[t]) for t in REPLAYED),
                         20, "the replayed messages committed")
    assert ros_graph.call(stop, stop_req("completed")).success
    with open_run(replayed, required_topics=REPLAYED) as run:
        after = {t: [m for _ts, m in run.read(t)] for t in REPLAYED}
    for topic in REPLAYED:
        assert len(after[topic]) == len(before[topic]) > 0, topic
        for k, (a, b) in enumerate(zip(before[topic], after[topic], strict=True)):
            diff = values_equal(a, b, f"{topic}[{k}]")
            assert diff is None, diff
