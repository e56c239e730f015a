"""`export`: tables read back with pandas and pyarrow equal what rosbags reads from the bag."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from superb_experiments.analysis.synthetic_bags import SyntheticRunSpec, write_run
from superb_experiments.export import ExportOptions, export_campaign, export_run
from superb_experiments.export.cli import main as export_main
from superb_experiments.recording.reader import open_run

from tests.harness.recorder_topics import rerecord


def _bag(run: Path, topic: str) -> list[tuple[int, Any]]:
    with open_run(run) as r:
        return list(r.read(topic))


def _spec(run_id: str, **kw: Any) -> SyntheticRunSpec:
    return SyntheticRunSpec(run_id=run_id, campaign="camp", daq_gaps={5: 30}, drop_blocks=(7,),
                            reaction_scale=60.0, **kw)


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_run(tmp_path_factory.mktemp("bags"), _spec("r1")).path


def _loadcell_truth(run: Path) -> dict[str, np.ndarray]:
    blocks = [m for _t, m in _bag(run, "loadcell/blocks")]
    t0 = blocks[0].header.stamp.sec * 10**9 + blocks[0].header.stamp.nanosec
    time_ns = np.concatenate([
        m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
        + np.rint(np.arange(m.sample_count) * 1e9 / m.sample_rate).astype(np.int64)
        for m in blocks])
    cells = np.concatenate([m.cell_forces for m in blocks]).reshape(-1, 3)
    return {
        "time_ns": time_ns, "t_s": (time_ns - t0) * 1e-9,
        "sample_index": np.concatenate([m.first_sample_index + np.arange(m.sample_count)
                                        for m in blocks]),
        "fx_N": np.concatenate([m.fx for m in blocks]),
        "fy_N": np.concatenate([m.fy for m in blocks]),
        "mz_Nm": np.concatenate([m.mz for m in blocks]),
        "cell_y_N": cells[:, 0], "cell_x_neg_N": cells[:, 1], "cell_x_pos_N": cells[:, 2],
        "raw_x_pos": np.concatenate([m.raw_counts for m in blocks]).reshape(-1, 3)[:, 2],
        "saturation": np.concatenate([m.saturation for m in blocks]),
        "gap_before": np.concatenate([np.r_[m.gap_before, np.zeros(m.sample_count - 1)]
                                      for m in blocks]),
    }


def test_parquet_tables_equal_the_bag(run: Path, tmp_path: Path) -> None:
    res = export_run(run, tmp_path, ExportOptions(row_group=4000))
    assert set(res.files) == {"loadcells", "joint_states", "setpoints"}
    truth = _loadcell_truth(run)
    lc = pd.read_parquet(res.files["loadcells"])
    assert len(lc) == len(truth["fx_N"]) == res.rows["loadcells"]
    for name, want in truth.items():
        np.testing.assert_array_equal(lc[name].to_numpy(), want, err_msg=name)
    assert lc["fx_N"].dtype == np.float32 and lc["time_ns"].dtype == np.int64
    assert lc["gap_before"].sum() == 30  # the flagged DAQ gap; the dropped block is not flagged
    jumps = np.diff(lc["sample_index"].to_numpy())
    assert sorted(jumps[jumps > 1]) == [31, 101]  # 30 lost at the DAQ, block 7 dropped
    # streamed: row groups of ~4000 samples (blocks of 100), plain columns with units
    f = pq.ParquetFile(res.files["loadcells"])
    assert f.num_row_groups == -(-len(lc) // 4000)
    schema = f.schema_arrow
    assert all(not pa.types.is_nested(fl.type) for fl in schema)
    assert schema.field("fx_N").metadata[b"unit"] == b"N"
    assert schema.field("mz_Nm").metadata[b"unit"] == b"N m"
    assert json.loads(schema.metadata[b"superb.run"])["run_id"] == "r1"

    js = pq.read_table(res.files["joint_states"]).to_pandas()
    bag_js = [m for _t, m in _bag(run, "joint_states")]
    assert len(js) == len(bag_js)
    np.testing.assert_array_equal(js["position_actuator_2_rad"], [m.position[1] for m in bag_js])
    np.testing.assert_array_equal(js["velocity_actuator_1_rad_s"], [m.velocity[0] for m in bag_js])
    np.testing.assert_array_equal(js["effort_actuator_1_Nm"], [m.effort[0] for m in bag_js])
    np.testing.assert_array_equal(js["time_ns"], [m.header.stamp.sec * 10**9
                                                  + m.header.stamp.nanosec for m in bag_js])
    assert pq.read_schema(res.files["joint_states"]).field(
        "position_actuator_1_rad").metadata[b"unit"] == b"rad"

    sp = pd.read_parquet(res.files["setpoints"])
    bag_sp = [m for _t, m in _bag(run, "drive/setpoints")]
    assert len(sp) == sum(len(m.position) // 2 for m in bag_sp)  # one row per SYNC cycle
    np.testing.assert_array_equal(sp["position_actuator_1_rad"],
                                  np.concatenate([m.position[0::2] for m in bag_sp]))
    assert np.allclose(np.diff(sp["time_ns"]), 1e6)  # 1 kHz cycles
    meta = json.loads((res.path / "run.json").read_text())
    assert meta["stop_reason"] == "completed" and meta["dof"] == 1


def test_csv_tables_equal_the_bag(run: Path, tmp_path: Path) -> None:
    res = export_run(run, tmp_path, ExportOptions(fmt="csv", row_group=3000))
    truth = _loadcell_truth(run)
    lc = pd.read_csv(res.files["loadcells"])
    assert list(lc.columns[:5]) == ["time_ns", "t_s", "sample_index", "fx_N", "fy_N"]
    np.testing.assert_array_equal(lc["time_ns"], truth["time_ns"])
    np.testing.assert_array_equal(lc["sample_index"], truth["sample_index"])
    for name in ("fx_N", "mz_Nm", "cell_x_neg_N"):  # float32 written exactly (shortest repr)
        np.testing.assert_array_equal(lc[name].to_numpy().astype(np.float32), truth[name])
    np.testing.assert_allclose(lc["t_s"], truth["t_s"], rtol=0, atol=1e-12)
    js = pd.read_csv(res.files["joint_states"])
    bag_js = [m for _t, m in _bag(run, "joint_states")]
    np.testing.assert_array_equal(js["position_actuator_1_rad"], [m.position[0] for m in bag_js])


@pytest.mark.parametrize("merge", [False, True], ids=["compressed_segments", "merged"])
def test_compressed_and_merged_runs_export_the_same_tables(run: Path, tmp_path: Path,
                                                           merge: bool) -> None:
    copy = rerecord(run, tmp_path / "bags", compression="zstd", merge=merge)
    assert len(list(copy.glob("*.mcap"))) == 1 if merge else len(list(copy.glob("*.mcap"))) > 1
    want = export_run(run, tmp_path / "want", ExportOptions(row_group=4000))
    got = export_run(copy, tmp_path / "got", ExportOptions(row_group=4000))
    assert got.rows == want.rows and set(got.files) == set(want.files)
    for name, path in want.files.items():
        pd.testing.assert_frame_equal(pd.read_parquet(got.files[name]), pd.read_parquet(path))


def test_campaign_runs_table_and_a_broken_run(tmp_path: Path) -> None:
    bags = tmp_path / "bags"
    write_run(bags, _spec("a", build="balanced"))
    write_run(bags, _spec("b", build="unbalanced", stop_reason="aborted: fault"))
    write_run(bags, _spec("c", truncate_bytes=5000))
    results, errors, table = export_campaign(bags / "camp", tmp_path / "out")
    assert [r.run_id for r in results] == ["a", "b"]
    assert len(errors) == 1 and "camp/c" in errors[0]
    runs = pd.read_parquet(table)
    assert list(runs["run_id"]) == ["a", "b"]
    assert list(runs["status"]) == ["ok", "aborted"]
    assert list(runs["build"]) == ["balanced", "unbalanced"]
    assert list(runs["loadcell_samples"]) == [r.rows["loadcells"] for r in results]
    assert runs["profile_peak_tip_accel_g"].dtype == np.float64
    assert all(not pa.types.is_nested(f.type) for f in pq.read_schema(table))
    assert (tmp_path / "out" / "camp" / "a" / "loadcells.parquet").is_file()
    assert not list((tmp_path / "out").rglob("*.partial"))
    # the command line: exit 2 for the broken run, and the runs table as CSV
    assert export_main([str(bags / "camp"), "--out", str(tmp_path / "csv"), "--format", "csv",
                        "--quiet"]) == 2
    assert list(pd.read_csv(tmp_path / "csv" / "camp" / "runs.csv")["run_id"]) == ["a", "b"]


def test_cli_errors_and_help(run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
                             ) -> None:
    with pytest.raises(SystemExit) as exc:
        export_main(["--help"])
    assert exc.value.code == 0 and "--format" in capsys.readouterr().out
    assert export_main([str(tmp_path / "nope"), "--out", str(tmp_path)]) == 2
    assert "no such" in capsys.readouterr().err
    assert export_main([str(run), "--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err
    assert "loadcells.parquet" in err and "%" in err  # what was written, and progress
    assert export_main([str(run), "--out", str(tmp_path / "o")]) == 1
    assert "--overwrite" in capsys.readouterr().err
    assert export_main([str(run), "--out", str(tmp_path / "o"), "--overwrite", "--quiet"]) == 0
    with pytest.raises(SystemExit):
        export_main([str(run), "--format", "xlsx"])
