"""Plan files: the installed plans replicate the thesis and plan within limits; bad plans fail
with errors naming the entry and the key."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml
from superb_experiments.sequencing.planner import Planner
from superb_experiments.sequencing.plans import PlanError, load_plan, parse_plan

PLANS = Path(__file__).resolve().parents[2] / "plans"


@pytest.fixture(scope="module")
def planner() -> Planner:
    return Planner("superb")


def test_thesis_plan_replicates_the_thesis(planner: Planner) -> None:
    plan = load_plan(PLANS / "thesis.yaml")
    assert plan.name == "thesis"
    got = {(e.kind, e.dof, e.build, e.peak_tip_accel_g) for e in plan.runs}
    want = {("profile", d, b, g) for d in (1, 2) for b in ("balanced", "unbalanced")
            for g in (1.6, 3.1)}
    want |= {("profile", d, "balanced", 8.0) for d in (1, 2)}
    want |= {("sweep", d, "balanced", None) for d in (1, 2)}
    assert got == want and len(plan.runs) == len(want)
    # grouped by build: one counter-mass swap
    builds = [e.build for e in plan.runs]
    assert builds == sorted(builds, key=["balanced", "unbalanced"].index)
    for e in plan.runs:
        deg = tuple(round(math.degrees(x), 9) for x in e.start_theta)
        if e.kind == "sweep":
            assert deg == (45.0, 135.0)
        else:
            assert deg == {1: (30.0, 135.0), 2: (45.0, 150.0)}[e.dof]
        motion = planner.plan(e)   # every run is within the model's limits
        if e.kind == "profile":
            assert motion.peak_tip_accel_g == pytest.approx(e.peak_tip_accel_g, rel=0.01)


def test_demo_plan_is_a_valid_subset(planner: Planner) -> None:
    plan = load_plan(PLANS / "demo.yaml")
    assert {"balanced", "unbalanced"} == {e.build for e in plan.runs}
    assert {e.kind for e in plan.runs} == {"profile", "sweep"}
    for e in plan.runs:
        planner.plan(e)


def test_installed_plan_by_name() -> None:
    assert load_plan("thesis").name == "thesis"
    assert load_plan("thesis", campaign="x-thesis").runs[0].campaign == "x-thesis"


def base(**run) -> dict:
    return {"campaign": "c", "runs": [{"id": "r", "dof": 1, "peak_tip_accel_g": 1.6, **run}]}


@pytest.mark.parametrize("data,needle", [
    ({"runs": []}, "runs: expected a non-empty list"),
    ({"campaign": "c", "runz": []}, "runz: unknown key (did you mean 'runs'?)"),
    (base(peak_tip_accel=2.0), "runs[0].peak_tip_accel: unknown key (did you mean "
                               "'peak_tip_accel_g'?)"),
    (base(dof=3), "runs[0].dof: must be 1 or 2"),
    (base(build="half"), "runs[0] (r): build"),
    (base(peak_tip_accel_g=-1), "runs[0].peak_tip_accel_g: must be > 0"),
    (base(peak_tip_accel_g="fast"), "runs[0].peak_tip_accel_g: expected a number"),
    (base(start_theta_deg=[30]), "runs[0].start_theta_deg: expected [theta_1, theta_2]"),
    (base(kind="sweep"), "runs[0].chirp: a sweep needs chirp"),
    (base(kind="sweep", chirp={"f0_hz": 1, "f1_hz": 2, "duration_s": 1}),
     "runs[0].chirp.amplitude_rad: missing"),
    (base(kind="wiggle"), "runs[0].kind: must be profile or sweep"),
    (base(repetitions=0), "runs[0].repetitions: expected an integer >= 1"),
    (base(id=None), "runs[0].id: required"),
    (base(matrix={"build": "balanced"}), "runs[0].matrix.build: expected a non-empty list"),
    (base(matrix={"dof": [1, 2]}), "runs[0].dof: given both directly and in the matrix"),
    ({"runs": [{"id": "r", "dof": 1, "peak_tip_accel_g": 1.6},
               {"id": "r", "dof": 2, "peak_tip_accel_g": 1.6}]}, "run id 'r' already used"),
    ({"runs": [{"id": "same", "matrix": {"dof": [1, 2]}, "peak_tip_accel_g": 1.6}]},
     "run id 'same' already used"),
])
def test_bad_plans_name_the_problem(data: dict, needle: str) -> None:
    with pytest.raises(PlanError) as info:
        parse_plan(data, "plan.yaml")
    assert needle in str(info.value)
    assert str(info.value).startswith("plan.yaml")


def test_matrix_expansion_and_defaults() -> None:
    plan = parse_plan({
        "campaign": "m", "defaults": {"settle_time": 0.7, "repetitions": 2},
        "runs": [{"id": "d{dof}-{peak_tip_accel_g}g-{build}",
                  "matrix": {"dof": [1, 2], "build": ["unbalanced", "balanced"],
                             "peak_tip_accel_g": [1.6]}}]}, "m.yaml")
    ids = [e.run_id for e in plan.runs]
    # grouped by build in order of first appearance (unbalanced first here)
    assert ids == ["d1-1.6g-unbalanced", "d2-1.6g-unbalanced", "d1-1.6g-balanced",
                   "d2-1.6g-balanced"]
    assert all(e.settle_time == 0.7 and e.repetitions == 2 for e in plan.runs)
    assert plan.runs[0].plan_entry["build"] == "unbalanced"


def test_unreadable_and_invalid_yaml(tmp_path: Path) -> None:
    with pytest.raises(PlanError, match="no such plan file"):
        load_plan(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("runs: [\n")
    with pytest.raises(PlanError, match="invalid YAML"):
        load_plan(bad)
    ok = tmp_path / "ok.yaml"
    ok.write_text(yaml.safe_dump(base()))
    assert load_plan(ok).runs[0].run_id == "r"
