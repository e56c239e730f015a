"""Aborted, crashed and incomplete runs, repetitions and retries, and the load-cell rate check."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from superb_experiments.analysis.bagsource import BagError
from superb_experiments.analysis.campaign import analyze_campaign
from superb_experiments.analysis.cli import main as analyze_main
from superb_experiments.analysis.report import markdown, to_json
from superb_experiments.analysis.run import AnalysisOptions, analyze_run, run_status
from superb_experiments.analysis.synthetic_bags import SyntheticRunSpec, write_run

LP = AnalysisOptions(lowpass_hz=50.0)
BAL = 0.08      # the completed balanced run makes 8 % of the unbalanced reactions
ABORTED = 0.5   # the aborted attempt 50 %: it would change the reduction if it were used


def _spec(run_id: str, build: str, scale: float = 1.0, **kw: object) -> SyntheticRunSpec:
    return SyntheticRunSpec(run_id=run_id, campaign="c", dof=1, build=build,
                            plant_build="unbalanced", reaction_scale=scale,
                            peak_tip_accel_g=1.0, **kw)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("bags")
    # two repetitions of the unbalanced run, the second with 90 % of the reactions
    write_run(root, _spec("dof1-1g-unbalanced-r01", "unbalanced", 1.0, seed=1))
    write_run(root, _spec("dof1-1g-unbalanced-r02", "unbalanced", 0.9, seed=2))
    # the balanced run was aborted, its retry completed
    write_run(root, _spec("dof1-1g-balanced", "balanced", ABORTED, seed=3,
                          stop_reason="aborted: load-cell gap: 12 samples lost"))
    write_run(root, _spec("dof1-1g-balanced-retry1", "balanced", BAL, seed=4))
    # a crashed and a never-closed run of the same profile
    write_run(root, _spec("dof1-1g-unbalanced-crash", "unbalanced", 3.0, seed=5,
                          stop_reason="crashed (recovered by recover_bag: 3 segments kept)"))
    write_run(root, _spec("dof1-1g-unbalanced-open", "unbalanced", 3.0, seed=6,
                          stop_reason=None))
    # an aborted run so short that its bag holds no joint states: not analysable, not an error
    write_run(root, _spec("dof1-1g-balanced-early", "balanced", BAL, seed=7,
                          topics=("loadcell/blocks", "experiment/metadata"),
                          stop_reason="aborted: drive_node lost"))
    return root / "c"


def test_run_status_from_stop_reason() -> None:
    assert run_status("completed") == "ok"
    assert run_status("completed: duration elapsed") == "ok"
    assert run_status("stopped") == "ok"
    assert run_status("aborted: cancelled") == "aborted"
    assert run_status("disk full: 3 MB free") == "aborted"
    assert run_status("crashed (recovered by recover_bag: 1 segments kept, 0 dropped)") == \
        "crashed"
    assert run_status("interrupted: SIGINT") == "interrupted"
    assert run_status("") == run_status(None) == "incomplete"


def test_aborted_runs_are_reported_but_not_matched(campaign: Path) -> None:
    res = analyze_campaign(campaign, opts=LP)
    assert not res.errors
    status = {r.id: r.status for r in res.runs}
    assert status == {"dof1-1g-unbalanced-r01": "ok", "dof1-1g-unbalanced-r02": "ok",
                      "dof1-1g-balanced": "aborted", "dof1-1g-balanced-retry1": "ok",
                      "dof1-1g-unbalanced-crash": "crashed",
                      "dof1-1g-unbalanced-open": "incomplete"}
    assert [k.id for k in res.skipped] == ["dof1-1g-balanced-early"]
    assert res.skipped[0].status == "aborted" and "joint_states" in res.skipped[0].error
    [red] = res.reductions
    assert red.balanced == ["dof1-1g-balanced-retry1"]
    assert sorted(red.unbalanced) == ["dof1-1g-unbalanced-r01", "dof1-1g-unbalanced-r02"]
    assert sorted(red.excluded) == ["dof1-1g-balanced", "dof1-1g-unbalanced-crash",
                                    "dof1-1g-unbalanced-open"]
    # repetitions: ratio of the means; range over the (balanced, unbalanced) pairs
    assert red.force_reduction == pytest.approx(1 - BAL / 0.95, abs=0.01)
    assert red.moment_reduction == pytest.approx(1 - BAL / 0.95, abs=0.01)
    lo, hi = red.force_reduction_range
    assert lo == pytest.approx(1 - BAL / 0.9, abs=0.01)
    assert hi == pytest.approx(1 - BAL / 1.0, abs=0.01)

    doc = to_json(res)
    json.dumps(doc)
    by_id = {r["id"]: r for r in doc["runs"]}
    assert by_id["dof1-1g-balanced"]["aborted"] is True
    assert by_id["dof1-1g-balanced"]["stop_reason"].startswith("aborted: load-cell gap")
    assert by_id["dof1-1g-balanced-retry1"]["aborted"] is False
    assert by_id["dof1-1g-balanced-early"]["status"] == "aborted"
    assert by_id["dof1-1g-unbalanced-open"]["status"] == "incomplete"
    md = markdown(res)
    assert "dof1-1g-balanced (ABORTED)" in md and "Runs left out of the reductions" in md
    assert "excluded (not completed): " in md
    assert "dof1-1g-unbalanced-crash: crashed" in md


def test_include_aborted_uses_them(campaign: Path) -> None:
    res = analyze_campaign(campaign, opts=LP, include_excluded=True)
    [red] = res.reductions
    assert "dof1-1g-balanced" in red.balanced and not red.excluded
    # the aborted 50 % run and the 300 % unbalanced runs now count: a different reduction
    assert red.force_reduction != pytest.approx(1 - BAL / 0.95, abs=0.05)


def test_cli_says_what_it_left_out(campaign: Path, tmp_path: Path,
                                   capsys: pytest.CaptureFixture) -> None:
    assert analyze_main([str(campaign), "--csv", str(tmp_path)]) == 0
    cap = capsys.readouterr()
    assert "dof1-1g-balanced: run aborted (stop reason: aborted: load-cell gap" in cap.err
    assert "left out of the reductions" in cap.err
    assert "dof1-1g-balanced-early: run aborted" in cap.err and "not analysable" in cap.err
    with (tmp_path / "runs.csv").open() as fh:
        rows = {r["id"]: r for r in csv.DictReader(fh)}
    assert rows["dof1-1g-balanced"]["aborted"] == "True"
    assert rows["dof1-1g-balanced-retry1"]["aborted"] == "False"
    assert rows["dof1-1g-balanced-early"]["status"] == "aborted"
    with (tmp_path / "reductions.csv").open() as fh:
        [red] = list(csv.DictReader(fh))
    assert "dof1-1g-balanced" in red["excluded"].split()


def test_completed_run_that_does_not_read_is_still_an_error(tmp_path: Path) -> None:
    write_run(tmp_path, _spec("ok-but-empty", "balanced", topics=("loadcell/blocks",)))
    res = analyze_campaign(tmp_path / "c")
    assert len(res.errors) == 1 and "joint_states" in res.errors[0] and not res.skipped


def test_drifting_sample_rate_is_accepted(tmp_path: Path) -> None:
    tr = write_run(tmp_path, _spec("drift", "unbalanced", rate_jitter_ppm=300.0))
    r = analyze_run(tr.path, LP)
    lo, hi = r.sample_rate_range
    assert lo < 10_000.0 < hi and hi - lo > 1.0  # it did vary (+-300 ppm = +-3 Hz)
    assert r.sample_rate == pytest.approx(10_000.0, rel=1e-4)  # the median
    assert r.samples == tr.samples and r.lost_samples == 0
    assert r.max_force_n == pytest.approx(tr.max_force_n, rel=0.02)


def test_inconsistent_sample_rate_is_an_error(tmp_path: Path) -> None:
    tr = write_run(tmp_path, _spec("jump", "unbalanced", rate_changes={30: 1.01}))
    with pytest.raises(BagError, match=r"LoadCellBlock #30 sample_rate 10100.0 Hz differs"):
        analyze_run(tr.path)
