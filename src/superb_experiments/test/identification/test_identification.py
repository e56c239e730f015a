"""Identification on synthetic campaigns: the model of an as-built rig (several overlays, errors
inside and outside the counter-masses) makes the measured reactions; identify must recover the
injected counter-mass errors, recommend trims that balance the as-built rig, and say what it
cannot estimate when the campaign lacks what an estimate needs.

The runs are handed to the identification as the analysis hands them over (``RunResult`` with
its series: 1 ms wrench bins, joint states on a 4 ms grid), made here from the model with
environmental vibration and cell noise; the bag reading itself is tested on the simulated rig
(test_identify_sim_rig.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy import signal
from superb_experiments.analysis.campaign import CampaignResult
from superb_experiments.analysis.run import RunResult
from superb_experiments.identification import identify, select_runs
from superb_experiments.identification.recommendation import force_residuals, overlay
from superb_experiments.identification.regressor import (
    PARAMETERS,
    parameter_vector,
    regressor,
)
from superb_kinematics.as_built import load_as_built, write_overlay
from superb_kinematics.dynamics import base_reactions
from superb_kinematics.kinematics import q_from_theta
from superb_kinematics.params import load_params
from superb_kinematics.profiles import plan_single_actuator

START = {1: (30.0, 135.0), 2: (45.0, 150.0)}
GOAL = {1: (60.0, 135.0), 2: (45.0, 120.0)}
NOMINAL = load_params()


def _overlay(tmp_path: Path, name: str, doc: dict) -> str:
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc))
    return str(path)


def _run(plant, dof: int, build: str, g: float, seed: int, saturated: bool = False
         ) -> RunResult:
    """A profile run of the as-built ``plant`` as the analysis returns it."""
    rng = np.random.default_rng(seed)
    tr = plan_single_actuator(NOMINAL, dof, np.radians(START[dof]), np.radians(GOAL[dof]), g,
                              rate_hz=1000.0)
    pre, post = 0.3, 0.4
    t = np.arange(-pre, tr.t[-1] + post, 1e-3)
    q = np.stack([np.interp(t, tr.t, tr.q[:, k]) for k in range(2)], -1)
    qd = np.stack([np.interp(t, tr.t, tr.qd[:, k], left=0, right=0) for k in range(2)], -1)
    qdd = np.stack([np.interp(t, tr.t, tr.qdd[:, k], left=0, right=0) for k in range(2)], -1)
    w = np.stack(base_reactions(plant, q, qd, qdd, build, point="load_cells"), -1)
    # environmental vibration (5-150 Hz, 0.4 N peak per cell) and white noise, as a wrench
    sos = signal.butter(2, [5.0, 150.0], btype="bandpass", fs=1000.0, output="sos")
    vib = signal.sosfilt(sos, rng.standard_normal((t.size, 3)), axis=0)
    vib *= (0.4 / 3.0) / vib.std(axis=0)
    w += (vib + 0.005 * rng.standard_normal(vib.shape)) * np.array([1.0, 1.0, 0.13])
    grid = t[::4]
    series = {"t": t, "fx": w[:, 0], "fy": w[:, 1], "mz": w[:, 2], "model_t": grid,
              "q": q[::4], "qd": qd[::4], "qdd": qdd[::4]}
    return RunResult(
        id=f"dof{dof}-{g}g-{build}-{seed}", path="", campaign="synthetic", dof=dof, build=build,
        kind="profile", profile={}, planned_peak_tip_accel_g=g, peak_tip_accel_g=g,
        samples=t.size * 10, sample_rate=1e4, duration_s=float(t[-1] - t[0]),
        motion_window_s=(0.0, float(tr.t[-1])), window_s=(-0.05, float(tr.t[-1]) + 0.3),
        tare_n=(0.0, 0.0, 0.0), max_force_n=0.0, max_moment_nm=0.0, max_force_raw_n=0.0,
        max_moment_raw_nm=0.0, max_force_filtered_n=None, max_moment_filtered_nm=None,
        rms_force_n=0.0, rms_moment_nm=0.0, t_max_force_s=0.0, t_max_moment_s=0.0,
        saturated=saturated, saturated_samples=10 if saturated else 0,
        saturated_cells=[1] if saturated else [], lost_samples=0, gaps=0, unflagged_gaps=0,
        model_max_force_n=None, model_max_moment_nm=None, residual_rms_force_n=None,
        residual_rms_moment_nm=None, series=series)


def _campaign(plant, dofs=(1, 2), builds=("balanced", "unbalanced"), gs=(1.6, 3.1),
              saturated: tuple[str, ...] = ()) -> CampaignResult:
    runs = [_run(plant, dof, build, g, seed=100 * dof + 10 * i + j,
                 saturated=build in saturated)
            for dof in dofs for j, build in enumerate(builds) for i, g in enumerate(gs)]
    return CampaignResult(runs=runs, reductions=[], sweeps=[], errors=[])


def _identified(res) -> dict[str, tuple[float, float]]:
    return {i["parameter"]: (i["value"], i["sigma"]) for i in res.identified}


def _shaking_after(plant_params, dof: int) -> tuple[float, float]:
    """True balanced force and moment reductions of ``plant_params`` on the thesis moves."""
    tr = plan_single_actuator(NOMINAL, dof, np.radians(START[dof]), np.radians(GOAL[dof]), 3.1)
    b = np.stack(base_reactions(plant_params, tr.q, tr.qd, tr.qdd, "balanced",
                                point="load_cells"), -1)
    u = np.stack(base_reactions(plant_params, tr.q, tr.qd, tr.qdd, "unbalanced",
                                point="load_cells"), -1)
    force = 1 - np.max(np.hypot(b[:, 0], b[:, 1])) / np.max(np.hypot(u[:, 0], u[:, 1]))
    return float(force), float(1 - np.max(np.abs(b[:, 2])) / np.max(np.abs(u[:, 2])))


THESIS_LIKE = {"add": {
    "counter_masses": {"corrected": {"dof1": {"coupler": {"mass_kg": -0.075},
                                              "link3": {"mass_kg": -0.14}}}},
    "four_bars": {"dof1": {"theta_m_deg": 0.2, "coupler": {"inertia_kgm2": 0.000192}},
                  "dof2": {"theta_m_deg": -0.2}},
    "actuators": {"rotor_inertia_kgm2": 0.0001}}}
# errors outside the counter-masses too: link masses, a CoM, beam 1*, opposite signs
OTHER_LINKS = {"add": {
    "counter_masses": {"corrected": {"dof2": {"coupler": {"mass_kg": 0.04},
                                              "link3": {"mass_kg": -0.025}}}},
    "four_bars": {"dof2": {"link1": {"mass_kg": 0.005}, "coupler": {"com_m": 0.002}}},
    "cim": {"beams": {"beam_1s": {"mass_kg": -0.004}}}}}
SMALL_DOF1 = {"add": {
    "counter_masses": {"corrected": {"dof1": {"link3": {"mass_kg": 0.03}},
                                     "dof2": {"link3": {"mass_kg": 0.06}}}},
    "four_bars": {"dof1": {"link3": {"mass_kg": -0.01, "inertia_kgm2": 0.0001}}}}}


@pytest.mark.parametrize(("name", "doc"), [("thesis_like", THESIS_LIKE),
                                           ("other_links", OTHER_LINKS),
                                           ("small", SMALL_DOF1)])
def test_counter_mass_errors_recovered_and_balanced_after(tmp_path: Path, name: str,
                                                           doc: dict) -> None:
    rig = load_as_built(_overlay(tmp_path, name, doc)).params
    data = select_runs(NOMINAL, _campaign(rig))
    assert len(data.runs) == 8 and not data.statements
    res = identify(NOMINAL, data)
    found = _identified(res)
    injected = doc["add"]["counter_masses"]["corrected"]
    for dof in (1, 2):
        for cm in ("coupler", "link3"):
            truth = injected.get(f"dof{dof}", {}).get(cm, {}).get("mass_kg", 0.0)
            value, sigma = found[f"counter_masses.dof{dof}.{cm}.mass_error_kg"]
            assert abs(value - truth) <= max(0.1 * abs(truth), 2 * sigma), (dof, cm, value,
                                                                             sigma, truth)
            assert sigma < 0.03  # against errors of 25-140 g: an estimate, not a guess
    summary = res.summary()
    assert {(c["dof"], c["name"]) for c in summary["counter_masses"]} == {
        (1, "coupler"), (1, "link3"), (2, "coupler"), (2, "link3")}
    assert set(summary["predicted_after"]) == {"dof1", "dof2"}
    # the recommendation, applied on top of the as-built (without knowing it), balances it
    path = write_overlay(tmp_path / "rec.yaml", overlay(res.recommendations, "synthetic"))
    fixed = load_as_built([_overlay(tmp_path, name, doc), str(path)]).params
    verdicts = {(c["dof"], c["name"]): c["verdict"] for c in summary["counter_masses"]}
    for dof in (1, 2):
        # an untouched counter-mass is left as is; one whose error is well above its sigma is
        # changed (an error within 2 sigma may be left: the campaign cannot tell it)
        for cm in ("coupler", "link3"):
            truth = injected.get(f"dof{dof}", {}).get(cm, {}).get("mass_kg", 0.0)
            _, sigma = found[f"counter_masses.dof{dof}.{cm}.mass_error_kg"]
            if truth == 0.0:
                assert verdicts[(dof, cm)] == "leave as is", (dof, cm)
            elif abs(truth) > 4 * sigma:
                assert verdicts[(dof, cm)] == "change", (dof, cm, truth, sigma)
        before, _ = _shaking_after(rig, dof)
        force, moment = _shaking_after(fixed, dof)
        if all(verdicts[(dof, cm)] == "leave as is" for cm in ("coupler", "link3")):
            # nothing to change: the as-built stays as it is
            assert force == pytest.approx(before, abs=1e-9)
            assert all(c["delta_mass_kg"] == 0.0 for c in summary["counter_masses"]
                       if c["dof"] == dof)
            continue
        if any(verdicts[(dof, cm)] == "leave as is" for cm in injected.get(f"dof{dof}", {})):
            # an error this campaign could not tell from zero stays: better, not balanced
            assert force > before, (dof, before, force)
            continue
        # balanced to 99.5 %, or to the design's own balance when a counter-mass is held (DoF
        # 2's coupler counter-mass is 2.6 % heavy by design: 99.4 %)
        design, _ = _shaking_after(NOMINAL, dof)
        assert force >= min(0.995, design - 0.001) and force >= before, (dof, before, force)
        assert moment >= 0.99, (dof, moment)
        pred = summary["predicted_after"][f"dof{dof}"]
        assert pred["force_reduction"] > min(0.995, design - 0.002)


def test_regressor_reproduces_the_model_for_an_as_built_rig(tmp_path: Path) -> None:
    rig = load_as_built(_overlay(tmp_path, "t", THESIS_LIKE)).params
    rng = np.random.default_rng(3)
    theta = np.radians(np.stack([rng.uniform(25, 65, 40), rng.uniform(115, 155, 40)], -1))
    q = q_from_theta(NOMINAL, theta)
    qd, qdd = rng.normal(0, 3, (40, 2)), rng.normal(0, 300, (40, 2))
    Y = regressor(NOMINAL, q, qd, qdd)  # nominal kinematics only
    for build in ("balanced", "unbalanced"):
        want = np.stack(base_reactions(rig, q, qd, qdd, build, point="load_cells"), -1)
        got = Y @ parameter_vector(rig, build, frame=NOMINAL)
        assert np.allclose(got, want, atol=1e-10)
        # linear: a perturbed counter-mass changes the reactions by Y @ (its parameter change)
    bumped = load_as_built(_overlay(tmp_path, "b", {"trim": {"dof1": {"link3": {
        "mass_kg": 0.05, "angle_deg": 10.0}}}})).params
    dw = (np.stack(base_reactions(bumped, q, qd, qdd, point="load_cells"), -1)
          - np.stack(base_reactions(NOMINAL, q, qd, qdd, point="load_cells"), -1))
    dp = parameter_vector(bumped, "balanced") - parameter_vector(NOMINAL, "balanced")
    assert np.allclose(Y @ dp, dw, atol=1e-10)
    # the nominal DoF 1 is force balanced; DoF 2's coupler counter-mass is 2.6 % heavy
    # (docs/model.md, Case II residuals): its residual is that of 2.6 % of 0.72514 kg
    assert np.max(np.abs(force_residuals(NOMINAL, parameter_vector(NOMINAL), 1))) < 1e-6
    r2 = force_residuals(NOMINAL, parameter_vector(NOMINAL), 2)
    assert r2[0] == pytest.approx(0.026 * 0.72514 * (0.312 - 0.450), rel=0.05)


def test_one_dof_only_names_the_other(tmp_path: Path) -> None:
    rig = load_as_built(_overlay(tmp_path, "t", THESIS_LIKE)).params
    res = identify(NOMINAL, select_runs(NOMINAL, _campaign(rig, dofs=(1,))))
    summary = res.summary()
    assert {c["dof"] for c in summary["counter_masses"]} == {1}
    assert set(summary["predicted_after"]) == {"dof1"}
    names = {i["name"]: i["why"] for i in summary["not_identifiable"]}
    assert "counter-masses of DoF 2" in names and "no usable balanced" in \
        names["counter-masses of DoF 2"]
    assert "balanced.dof2.*" in names and "unbalanced.dof2.*" in names
    assert not any(i["parameter"].startswith(("balanced.dof2", "counter_masses.dof2"))
                   for i in summary["identified"])


def test_no_unbalanced_runs_gives_trims_but_no_reduction_and_no_split(tmp_path: Path) -> None:
    rig = load_as_built(_overlay(tmp_path, "t", THESIS_LIKE)).params
    res = identify(NOMINAL, select_runs(NOMINAL, _campaign(rig, builds=("balanced",))))
    summary = res.summary()
    assert len(summary["counter_masses"]) == 4
    assert summary["predicted_after"] == {}
    names = {i["name"]: i["why"] for i in summary["not_identifiable"]}
    assert "no measured unbalanced reference" in names["predicted_after.dof1"]
    assert "unbalanced.dof1.*" in names
    # the counter-masses' own errors need the unbalanced runs: not reported
    assert not any(i["parameter"].startswith("counter_masses.") for i in summary["identified"])
    dm = {(c["dof"], c["name"]): c["delta_mass_kg"] for c in summary["counter_masses"]}
    assert dm[(1, "coupler")] > 0.05 and dm[(1, "link3")] > 0.1  # DoF 1 was too light


def test_saturated_runs_are_left_out_with_the_reason(tmp_path: Path) -> None:
    rig = load_as_built(_overlay(tmp_path, "t", THESIS_LIKE)).params
    data = select_runs(NOMINAL, _campaign(rig, saturated=("unbalanced",)))
    res = identify(NOMINAL, data)
    summary = res.summary()
    why = [i["why"] for i in summary["not_identifiable"] if i["name"].startswith("run ")]
    assert len(why) == 4 and all("saturated" in w for w in why)
    assert summary["predicted_after"] == {}
    assert not any(i["parameter"].startswith("unbalanced.") for i in summary["identified"])


def test_no_profile_runs_no_numbers() -> None:
    res = identify(NOMINAL, select_runs(NOMINAL, CampaignResult(runs=[], reductions=[],
                                                                 sweeps=[], errors=[])))
    summary = res.summary()
    assert summary["counter_masses"] == [] and summary["identified"] == []
    assert summary["predicted_after"] == {}
    assert {"counter-masses of DoF 1", "counter-masses of DoF 2"} <= {
        i["name"] for i in summary["not_identifiable"]}


def test_unexcited_combinations_are_named(tmp_path: Path) -> None:
    rig = load_as_built(_overlay(tmp_path, "t", THESIS_LIKE)).params
    res = identify(NOMINAL, select_runs(NOMINAL, _campaign(rig)))
    combos = [i for i in res.not_identifiable if i["name"].startswith("combination")]
    # per build and four-bar: the inertia combination of psi2 = theta + q + const, and the
    # force-balanced direction of the first moments; plus the theta1-theta2 products that
    # single-axis moves at one pose of the locked axis cannot separate
    assert len(combos) >= 8
    assert sum("psi2 = theta + q" in c["why"] for c in combos) == 4
    assert res.estimate is not None and res.estimate.rank < 40


def test_inertia_trims_never_take_away_more_than_half_a_counter_mass() -> None:
    """A moment that asks for a large inertia removal (here: a made-up 0.01 kg m^2 excess on
    link 3) is not a counter-mass inertia error: the trim stops at the bound and says so."""
    from superb_experiments.identification.recommendation import (
        inertia_lower_bounds,
        solve_inertias,
    )

    tr = plan_single_actuator(NOMINAL, 1, np.radians(START[1]), np.radians(GOAL[1]), 3.1,
                              rate_hz=250.0)
    Ym = regressor(NOMINAL, tr.q, tr.qd, tr.qdd)[:, 2, :]
    theta = parameter_vector(NOMINAL).copy()
    theta[PARAMETERS.index("dof1.link3.J_kgm2")] += 0.01
    x, free = solve_inertias(NOMINAL, theta, 1, np.zeros(4), Ym)
    lb = inertia_lower_bounds(NOMINAL, 1)
    assert np.all(x >= lb - 1e-15) and not free.all()
    assert x[~free] == pytest.approx(lb[~free])
    # a small excess is taken off whole, both free
    theta[PARAMETERS.index("dof1.link3.J_kgm2")] -= 0.01 - 2e-4
    x, free = solve_inertias(NOMINAL, theta, 1, np.zeros(4), Ym)
    assert free.all() and np.all(x > lb)
