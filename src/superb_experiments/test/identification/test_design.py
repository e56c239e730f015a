"""The designed identification campaign (issue 26): a plan the campaign's preflight accepts,
the predicted uncertainties, what a plan cannot identify or separate, and "leave as is" for an
untouched counter-mass on a campaign simulated at the level of the measured signals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from superb_experiments.identification import identify, select_runs
from superb_experiments.identification.candidates import Candidate
from superb_experiments.identification.cli import main
from superb_experiments.identification.design import (
    default_noise,
    design,
    evaluate_plan,
)
from superb_experiments.identification.simulate import simulate_campaign
from superb_experiments.sequencing.planner import Planner
from superb_experiments.sequencing.plans import load_plan, parse_plan
from superb_kinematics.as_built import load_as_built
from superb_kinematics.params import load_params

NOMINAL = load_params()
#: x cells' gains relative to the y cell known to +-0.02 % (a known-load calibration)
CALIBRATED = 2e-4 / np.sqrt(3.0) * np.sqrt(2.0)


@pytest.fixture(scope="module")
def designed():
    return design(NOMINAL, 0.003, 30, default_noise(NOMINAL), cell_gain_sigma=CALIBRATED)


def test_uncalibrated_cells_set_a_floor_the_design_names() -> None:
    """With the cells' +-0.1 % precision alone their gain errors floor the mass errors near
    4 g: 30 runs do not reach 3 g, and the design says so instead of pretending."""
    d = design(NOMINAL, 0.003, 30, default_noise(NOMINAL))
    assert not d.reached and d.runs == 30
    assert np.all(d.sigma_kg > 0.003) and np.all(d.sigma_kg < 0.006)
    assert any(s["name"] == "target" for s in d.unidentified)


def test_designed_plan_reaches_the_target_and_passes_preflight(designed) -> None:
    assert designed.reached and designed.runs <= 30
    assert np.all(designed.sigma_kg <= 0.003)
    # both builds of both DoF, more than the thesis' single pose per DoF
    assert {(c.dof, c.build) for c, _ in designed.picks} == {
        (d, b) for d in (1, 2) for b in ("balanced", "unbalanced")}
    plan = parse_plan(designed.plan_document("ident"), "<design>")
    assert sum(e.repetitions for e in plan.runs) == designed.runs
    planner = Planner(NOMINAL)
    for exp in plan.runs:  # the campaign's preflight (campaign --check) plans every run
        m = planner.plan(exp)
        assert m.peak_torque_nm <= NOMINAL.actuators.torque_limit
    # the thesis campaign is predicted far short of 3 g (its 1.6 and 3.1 G at one pose)
    _, sig, _, _ = evaluate_plan(NOMINAL, load_plan("thesis").runs, designed.noise,
                                 cell_gain_sigma=CALIBRATED)
    assert np.all(sig > 2 * designed.sigma_kg)
    # every position is named as not separable from its mass
    assert sum(s["name"].endswith("position_m") for s in designed.unidentified) == 4


def test_a_plan_without_unbalanced_runs_cannot_identify_the_mass_errors() -> None:
    only = [Candidate(1, "balanced", (30.0, 135.0), (60.0, 135.0), 3.1)]
    d = design(NOMINAL, 0.003, 3, default_noise(NOMINAL), candidates=only)
    assert not d.reached and np.all(np.isinf(d.sigma_kg))
    named = {s["name"] for s in d.unidentified}
    for dof in (1, 2):
        for cm in ("coupler", "link3"):
            assert f"counter_masses.dof{dof}.{cm}.mass_error_kg" in named


def test_a_refused_candidate_is_named_with_the_limit() -> None:
    too_fast = [Candidate(1, "unbalanced", (30.0, 135.0), (60.0, 135.0), 8.0),
                Candidate(1, "balanced", (10.0, 135.0), (60.0, 135.0), 3.1)]
    d = design(NOMINAL, 0.003, 2, default_noise(NOMINAL), candidates=too_fast)
    assert d.picks == []
    assert "load cells" in d.refused[too_fast[0].label]
    assert d.refused[too_fast[1].label].startswith("workspace")


def test_untouched_counter_masses_are_left_as_is(designed, tmp_path: Path) -> None:
    path = tmp_path / "one.yaml"
    path.write_text(yaml.safe_dump({"add": {"counter_masses": {"corrected": {
        "dof1": {"link3": {"mass_kg": 0.06}}}}}}))
    plant = load_as_built(str(path)).params
    data = select_runs(NOMINAL, simulate_campaign(plant, NOMINAL,
                                                  designed.experiments("t"), seed=5))
    res = identify(NOMINAL, data)
    errs = {(e["dof"], e["name"]): e for e in res.counter_mass_errors}
    assert errs[(1, "link3")]["verdict"] == "change"
    assert abs(errs[(1, "link3")]["error_kg"] - 0.06) <= 3 * errs[(1, "link3")]["sigma_kg"]
    for key in ((1, "coupler"), (2, "coupler"), (2, "link3")):
        assert errs[key]["verdict"] == "leave as is", errs[key]
    doc = res.summary()
    moved = {(c["dof"], c["name"]): c for c in doc["counter_masses"]}
    # only the wrong one is moved; DoF 2 and DoF 1's coupler stay
    assert moved[(1, "link3")]["delta_mass_kg"] < -0.04
    for key in ((1, "coupler"), (2, "coupler"), (2, "link3")):
        assert moved[key]["delta_mass_kg"] == 0.0 and moved[key]["verdict"] == "leave as is"
    assert len(doc["correlations"]["names"]) == 4


def test_cli_design_writes_a_plan(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "plan.yaml"
    assert main(["--design", "--max-runs", "4", "--out", str(out)]) == 1  # 4 runs: not reached
    text = capsys.readouterr().out
    assert "predicted uncertainty" in text and "NOT reached" in text
    plan = load_plan(out)
    assert sum(e.repetitions for e in plan.runs) == 4
    assert main(["--design"]) == 2  # nowhere to write
