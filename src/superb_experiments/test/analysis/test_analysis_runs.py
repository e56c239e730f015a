"""Per-run and campaign analysis on synthetic bags with known content (no ROS running)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from superb_experiments.analysis.bagsource import BagError
from superb_experiments.analysis.campaign import analyze_campaign
from superb_experiments.analysis.cli import main as analyze_main
from superb_experiments.analysis.report import markdown, to_json, write_csv
from superb_experiments.analysis.run import AnalysisOptions, analyze_run
from superb_experiments.analysis.synthetic_bags import SyntheticRunSpec, write_run

from tests.harness.recorder_topics import rerecord

SCALE = 0.08  # the "balanced" plant makes 8 % of the unbalanced reactions: 92 % reduction
LP = AnalysisOptions(lowpass_hz=50.0)


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> dict:
    root = tmp_path_factory.mktemp("bags")
    truths = {}
    for dof in (1, 2):
        truths[f"u{dof}"] = write_run(root, SyntheticRunSpec(
            run_id=f"dof{dof}_unbal", dof=dof, build="unbalanced", peak_tip_accel_g=1.0,
            seed=dof))
        truths[f"b{dof}"] = write_run(root, SyntheticRunSpec(
            run_id=f"dof{dof}_bal", dof=dof, build="balanced", plant_build="unbalanced",
            reaction_scale=SCALE, peak_tip_accel_g=1.0, seed=10 + dof))
    return {"root": root / "synthetic", "truths": truths}


def test_run_figures_match_the_plant(campaign: dict) -> None:
    tr = campaign["truths"]["u1"]
    r = analyze_run(tr.path, LP)
    assert r.dof == 1 and r.build == "unbalanced" and r.kind == "profile"
    assert r.samples == tr.samples and r.lost_samples == 0 and not r.saturated
    assert r.max_force_n == pytest.approx(tr.max_force_n, rel=0.02)
    assert r.max_moment_nm == pytest.approx(tr.max_moment_nm, rel=0.02)
    # raw maxima carry the noise (0.02 N per cell): above the filtered ones, not by much
    assert tr.max_force_n * 0.98 < r.max_force_raw_n < tr.max_force_n + 0.2
    assert r.peak_tip_accel_g == pytest.approx(tr.peak_tip_accel_g, rel=0.03)
    assert r.model_max_force_n == pytest.approx(tr.model_max_force_n, rel=0.03)
    assert r.model_max_moment_nm == pytest.approx(tr.model_max_moment_nm, rel=0.03)
    assert r.residual_rms_force_n < 0.1 * tr.max_force_n
    lo, hi = r.motion_window_s
    assert lo == pytest.approx(tr.motion_start_s, abs=0.03)
    assert hi == pytest.approx(tr.motion_end_s, abs=0.03)
    # the cell offsets (y, x-, x+) = (0.3, -0.2, 0.1) N are tared away
    assert r.tare_n == pytest.approx((-0.1, 0.3, -0.3 * 0.13), abs=0.005)


@pytest.mark.parametrize("merge", [False, True], ids=["compressed_segments", "merged"])
def test_compressed_and_merged_runs_analyse_the_same(campaign: dict, tmp_path: Path,
                                                     merge: bool,
                                                     capsys: pytest.CaptureFixture) -> None:
    src = campaign["truths"]["u1"].path
    copy = rerecord(src, tmp_path, compression="zstd", merge=merge)
    def same(doc: dict) -> dict:  # everything but where the bag is
        return {k: v for k, v in doc.items() if k != "path"}

    assert same(analyze_run(copy, LP).summary()) == same(analyze_run(src, LP).summary())
    docs = []
    for path in (src, copy):  # the command line too
        assert analyze_main([str(path), "--lowpass-hz", "50", "--json"]) == 0
        docs.append([same(r) for r in json.loads(capsys.readouterr().out)["runs"]])
    assert docs[0] == docs[1] and docs[0]


def test_campaign_reductions(campaign: dict) -> None:
    res = analyze_campaign(campaign["root"], opts=LP)
    assert not res.errors
    assert len(res.runs) == 4 and len(res.reductions) == 2
    t = campaign["truths"]
    for red in res.reductions:
        assert red.force_reduction == pytest.approx(1 - SCALE, abs=0.01)
        assert red.moment_reduction == pytest.approx(1 - SCALE, abs=0.01)
        u, b = t[f"u{red.dof}"], t[f"b{red.dof}"]
        assert red.model_force_reduction == pytest.approx(
            1 - b.model_max_force_n / u.model_max_force_n, abs=0.01)
        assert red.model_moment_reduction == pytest.approx(
            1 - b.model_max_moment_nm / u.model_max_moment_nm, abs=0.01)
        assert red.peak_tip_accel_g == 1.0
    doc = to_json(res)
    json.dumps(doc)  # serializable
    assert {"runs", "reductions", "sweeps"} <= set(doc)
    for key in ("id", "dof", "build", "peak_tip_accel_g", "max_force_n", "max_moment_nm",
                "saturated", "lost_samples"):
        assert all(key in run for run in doc["runs"])
    for key in ("dof", "peak_tip_accel_g", "force_reduction", "moment_reduction",
                "model_force_reduction", "model_moment_reduction"):
        assert all(key in x for x in doc["reductions"])
    md = markdown(res)
    assert "92.0 %" in md
    files = write_csv(res, campaign["root"].parent / "csv")
    assert (campaign["root"].parent / "csv" / "reductions.csv").read_text().count("\n") == 3
    assert len(files) == 2


def test_baseline_matching(campaign: dict, tmp_path: Path) -> None:
    """--baseline: balanced runs in one folder, unbalanced runs in another."""
    write_run(tmp_path, SyntheticRunSpec(run_id="dof1_bal_again", campaign="bal", dof=1,
                                         build="balanced", plant_build="unbalanced",
                                         reaction_scale=0.2, peak_tip_accel_g=1.0))
    res = analyze_campaign(tmp_path / "bal", baseline=campaign["root"], opts=LP)
    [red] = [x for x in res.reductions if x.balanced == ["dof1_bal_again"]]
    assert red.force_reduction == pytest.approx(0.8, abs=0.01)
    assert red.unbalanced == ["dof1_unbal"]


def test_gaps_are_counted(tmp_path: Path) -> None:
    tr = write_run(tmp_path, SyntheticRunSpec(run_id="gappy", daq_gaps={5: 37, 40: 3},
                                              drop_blocks=(12, 13, 60)))
    assert tr.lost_samples == 37 + 3 + 300
    r = analyze_run(tr.path)
    assert r.lost_samples == tr.lost_samples
    assert r.gaps == 4  # two DAQ gaps, one run of two dropped blocks, one dropped block
    assert r.unflagged_gaps == 2
    assert any("not flagged" in n for n in r.notes)


def test_saturation_is_flagged(tmp_path: Path) -> None:
    tr = write_run(tmp_path, SyntheticRunSpec(run_id="sat", reaction_scale=25.0))
    assert tr.saturated
    r = analyze_run(tr.path)
    assert r.saturated and r.saturated_samples > 0 and r.saturated_cells
    assert r.max_force_n < tr.max_force_n  # clipped at the cells: a lower bound


def test_truncated_bag_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    tr = write_run(tmp_path, SyntheticRunSpec(run_id="cut", truncate_bytes=40_000))
    with pytest.raises(BagError) as exc:
        analyze_run(tr.path)
    assert str(tr.path) in str(exc.value)
    assert analyze_main([str(tr.path)]) == 2
    err = capsys.readouterr().err
    assert str(tr.path) in err


def test_missing_topic_and_incomplete_bag(tmp_path: Path) -> None:
    tr = write_run(tmp_path, SyntheticRunSpec(run_id="nojoints",
                                              topics=("loadcell/blocks",)))
    with pytest.raises(BagError, match="joint_states"):
        analyze_run(tr.path)
    tr = write_run(tmp_path, SyntheticRunSpec(run_id="crashed"))
    (tr.path / "metadata.yaml").unlink()
    with pytest.raises(BagError, match="incomplete"):
        analyze_run(tr.path)
    with pytest.raises(BagError, match="no such"):
        analyze_run(tmp_path / "nothing_here")


def test_cli_json_and_plots(campaign: dict, tmp_path: Path,
                            capsys: pytest.CaptureFixture) -> None:
    rc = analyze_main([str(campaign["root"]), "--json", "--lowpass-hz", "50",
                       "--plots", str(tmp_path / "fig")])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["runs"]) == 4 and len(doc["reductions"]) == 2 and doc["sweeps"] == []
    pngs = sorted(p.name for p in (tmp_path / "fig").glob("*.png"))
    assert pngs == ["reactions_dof1_1p00g.png", "reactions_dof2_1p00g.png"]
    assert all((tmp_path / "fig" / p).stat().st_size > 20_000 for p in pngs)


def test_cli_help() -> None:
    with pytest.raises(SystemExit) as exc:
        analyze_main(["--help"])
    assert exc.value.code == 0


def test_series_are_bounded(campaign: dict) -> None:
    r = analyze_run(campaign["truths"]["u1"].path)
    # 1 ms bins: about a tenth of the samples, never per-sample storage
    assert r.series["t"].size <= r.samples // 10 + 2
    assert np.all(np.diff(r.series["t"]) > 0)


def test_recorder_style_run_yaml(tmp_path: Path) -> None:
    """The recorder nests the sequencer's metadata under ``run:`` in run.yaml."""
    import yaml

    tr = write_run(tmp_path, SyntheticRunSpec(run_id="nested", dof=2, build="balanced",
                                              topics=("loadcell/blocks", "joint_states")))
    inner = yaml.safe_load((tr.path / "run.yaml").read_text())
    (tr.path / "run.yaml").write_text(yaml.safe_dump(
        {"campaign": "synthetic", "run_id": "nested", "stop_reason": "stopped", "run": inner}))
    r = analyze_run(tr.path)
    assert (r.dof, r.build, r.kind) == (2, "balanced", "profile")
    assert r.planned_peak_tip_accel_g == inner["profile"]["peak_tip_accel_g"]
