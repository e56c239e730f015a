"""The campaign and run_experiment scripts without a rig: argument handling, plan checks,
spec conversion both ways, summary merging."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml
from superb_experiments.sequencing import run_campaign as campaign
from superb_experiments.sequencing import run_experiment
from superb_experiments.sequencing.plans import load_plan
from superb_experiments.sequencing.ros_rig import experiment_from_msg
from superb_experiments.sequencing.spec import SpecError

PLANS = Path(__file__).resolve().parents[2] / "plans"


def test_spec_round_trip_through_the_message() -> None:
    for exp in load_plan(PLANS / "thesis.yaml").runs:
        back = experiment_from_msg(run_experiment.spec_msg(exp))
        assert back.to_dict() == exp.to_dict() | (
            {"goal_theta": back.to_dict()["goal_theta"]} if exp.kind == "sweep" else {})
        assert back.plan_entry == exp.plan_entry


def test_run_experiment_arguments() -> None:
    ap = run_experiment.build_parser()
    exp = run_experiment.experiment_from_args(
        ap.parse_args(["--dof", "1", "--accel-g", "3.1", "--build", "unbalanced",
                       "--run-id", "x", "--repetitions", "2"]))
    assert exp.run_ids() == ["x-r01", "x-r02"]
    assert [round(math.degrees(v), 6) for v in exp.start_theta] == [30.0, 135.0]
    assert [round(math.degrees(v), 6) for v in exp.goal_theta] == [60.0, 135.0]
    sweep = run_experiment.experiment_from_args(ap.parse_args(["--dof", "2", "--sweep"]))
    assert sweep.kind == "sweep" and sweep.goal_theta is None
    with pytest.raises(SpecError, match="peak_tip_accel_g"):
        run_experiment.experiment_from_args(ap.parse_args(["--dof", "2"]))


def test_run_experiment_refuses_bad_spec_with_exit_2(capsys: pytest.CaptureFixture) -> None:
    code = run_experiment.main(["run_experiment", "--dof", "2", "--accel-g", "1.6",
                                "--run-id", "bad/id"])
    assert code == run_experiment.EXIT_REFUSED
    assert "run_id" in capsys.readouterr().err


def test_campaign_check_and_list(capsys: pytest.CaptureFixture) -> None:
    assert campaign.main(["campaign", str(PLANS / "thesis.yaml"), "--check"]) == 0
    out = capsys.readouterr().out
    assert out.count("  ok  ") == 12 and "BAD" not in out
    assert campaign.main(["campaign", "thesis", "--builds", "unbalanced", "--list-only"]) == 0
    listed = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("  ")]
    assert len(listed) == 4 and all("unbalanced" in ln for ln in listed)


def test_campaign_rejects_bad_plan(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bad = tmp_path / "p.yaml"
    bad.write_text(yaml.safe_dump({"runs": [{"id": "a", "dof": 1, "peak_tip_accel_g": 99}]}))
    assert campaign.main(["campaign", str(bad), "--check"] ) == 2   # the velocity limit
    assert "BAD a: profile refused: velocity limit" in capsys.readouterr().out
    bad.write_text(yaml.safe_dump({"runs": [{"id": "a", "dof": 5}]}))
    assert campaign.main(["campaign", str(bad)]) == 2
    assert "runs[0].dof" in capsys.readouterr().err
    assert campaign.main(["campaign", "thesis", "--only", "nope", "--list-only"]) == 2


def test_summary_merges_parts(tmp_path: Path) -> None:
    plan = load_plan(PLANS / "demo.yaml")
    bag = str(tmp_path / "camp" / "run-a")
    (tmp_path / "camp").mkdir()
    row_a = {"run_id": "a", "success": True, "bags": [bag]}
    row_b = {"run_id": "b", "success": False, "bags": [str(tmp_path / "camp" / "run-b")]}
    path = campaign.write_summary([row_a], plan, "camp", "t0")
    campaign.write_summary([row_b], plan, "camp", "t1")
    doc = yaml.safe_load(path.read_text())
    assert [r["run_id"] for r in doc["runs"]] == ["a", "b"] and doc["started"] == "t0"


def test_operator_prompt_pattern_matches_the_core_message() -> None:
    from superb_experiments.sequencing.rig import OPERATOR_RE, OPERATOR_WAIT

    for joint in ("actuator_1", "actuator_2"):
        for what in ("fitted", "removed"):
            m = OPERATOR_RE.search(OPERATOR_WAIT.format(joint=joint, what=what))
            assert m and m["joint"] == joint and m["what"] == what
