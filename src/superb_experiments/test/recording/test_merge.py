"""Merging a run's segments into one file (no ROS): verified before the segments go, and a merge
cut short at any step leaves a readable bag and a state that ``merge_bag``/``recover_bag`` settle.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.rosbag2.storage_mcap import McapWriter
from ruamel.yaml import YAML
from superb_experiments.recording.layout import RecordingError, dump_yaml
from superb_experiments.recording.merge import MERGE_DIR, MergeError, main, merge_run
from superb_experiments.recording.merge_jobs import BackgroundMerges
from superb_experiments.recording.reader import open_run, run_typestore
from superb_experiments.recording.recover import recover
from superb_experiments.recording.writer import SegmentedBagWriter

BLOCKS = "/loadcell/blocks"
N_BLOCKS = 120


def make_run(root: Path, compression: str = "none", storage: str = "mcap") -> Path:
    """A cleanly stopped run as the recorder writes it: blocks, joint states, a silent topic,
    in segments of 0.2 s (a clock driven by the receive stamps), with its run.yaml."""
    ts = run_typestore()
    header = ts.types["std_msgs/msg/Header"]
    stamp = ts.types["builtin_interfaces/msg/Time"]
    block_t = ts.types["superb_msgs/msg/LoadCellBlock"]
    joints_t = ts.types["sensor_msgs/msg/JointState"]
    run_dir = root / "camp" / "r1"
    now = [0.0]
    writer = SegmentedBagWriter(run_dir, ts, storage=storage, compression=compression,
                                segment_duration=0.2, fsync=False, clock=lambda: now[0])
    writer.open()
    writer.add_topic(BLOCKS, "superb_msgs/msg/LoadCellBlock")
    writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    writer.add_topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")  # never published
    rng = np.random.default_rng(3)
    t0 = 1_700_000_000 * 10**9
    for i in range(N_BLOCKS):
        t_ns = t0 + i * 10**7
        now[0] = i * 0.01
        hdr = header(stamp=stamp(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id="lc")
        fx = rng.normal(size=100).astype(np.float32)
        block = block_t(header=hdr, first_sample_index=100 * i, sample_rate=1e4, sample_count=100,
                        raw_counts=rng.integers(-2**20, 2**20, 300).astype(np.int32),
                        cell_forces=np.zeros(300, np.float32), fx=fx, fy=fx, mz=fx,
                        saturation=np.zeros(100, np.uint8), gap_before=False, tared=True)
        writer.write(BLOCKS, t_ns, bytes(ts.serialize_cdr(block, block.__msgtype__)))
        for k in range(2):
            js = joints_t(header=hdr, name=["a1", "a2"], position=rng.normal(size=2),
                          velocity=np.zeros(2), effort=np.zeros(2))
            writer.write("/joint_states", t_ns + k, bytes(ts.serialize_cdr(js, js.__msgtype__)))
    writer.close()
    doc = {"campaign": "camp", "run_id": "r1", "stop_reason": "completed",
           "recorder": {"compression": compression}, "segments": [s.name for s in writer.segments]}
    (run_dir / "run.yaml").write_text(dump_yaml(doc))
    return run_dir


def contents(run_dir: Path) -> dict[str, list[tuple[int, bytes]]]:
    """Every message of the run (rosbags, through metadata.yaml), per topic in time order."""
    out: dict[str, list[tuple[int, bytes]]] = {}
    with open_run(run_dir) as run:
        for conn, t_ns, raw in run.messages():
            out.setdefault(conn.topic, []).append((t_ns, bytes(raw)))
    return out


def chunk_compressions(path: Path) -> set[str]:
    with path.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    return {c.compression for c in summary.chunk_indexes}


def bag_info(run_dir: Path) -> dict:
    return YAML(typ="safe").load((run_dir / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"]


def bag_files(run_dir: Path) -> list[str]:
    return sorted(p.name for p in run_dir.iterdir() if p.suffix in (".mcap", ".db3"))


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_merge_replaces_the_segments_by_one_verified_file(tmp_path: Path, compression: str
                                                         ) -> None:
    run_dir = make_run(tmp_path, compression)
    segments = bag_files(run_dir)
    assert len(segments) >= 5
    assert all(chunk_compressions(run_dir / s) == {"zstd" if compression == "zstd" else ""}
               for s in segments)
    before = contents(run_dir)
    info_before = bag_info(run_dir)
    result = merge_run(run_dir, fsync=False)
    assert result.state == "done" and result.segments == len(segments)
    info = bag_info(run_dir)  # rosbag2's metadata.yaml: one file, the same counts and times
    assert info["relative_file_paths"] == ["r1.mcap"] and len(info["files"]) == 1
    for key in ("starting_time", "duration", "message_count", "topics_with_message_count",
                "storage_identifier", "version"):
        assert info[key] == info_before[key], key
    assert info["files"][0]["message_count"] == info["message_count"] == 3 * N_BLOCKS
    assert info["files"][0]["starting_time"] == info["starting_time"]
    assert info["files"][0]["duration"] == info["duration"]
    assert result.messages == 3 * N_BLOCKS and result.compression == compression
    assert bag_files(run_dir) == ["r1.mcap"] and not (run_dir / MERGE_DIR).exists()
    assert chunk_compressions(run_dir / "r1.mcap") == {"zstd" if compression == "zstd" else ""}
    assert contents(run_dir) == before  # every message, same bytes, same receive times
    with open_run(run_dir) as run:
        counts = {t: i.msgcount for t, i in run.topics.items()}
        assert run.complete
    assert counts == {BLOCKS: N_BLOCKS, "/joint_states": 2 * N_BLOCKS, "/diagnostics": 0}
    meta = open_run(run_dir).run_metadata
    assert meta["segments"] == ["r1.mcap"] and meta["merge"]["state"] == "done"
    assert merge_run(run_dir).state == "already merged"


def test_sqlite3_runs_merge_and_zstd_is_refused_for_them(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="storage mcap"):
        SegmentedBagWriter(tmp_path / "x", run_typestore(), storage="sqlite3",
                           compression="zstd")
    run_dir = make_run(tmp_path, storage="sqlite3")
    before = contents(run_dir)
    assert merge_run(run_dir, fsync=False).state == "done"
    assert bag_files(run_dir) == ["r1.db3"] and contents(run_dir) == before


def test_a_merged_file_that_does_not_match_is_refused_and_the_segments_stay(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    run_dir = make_run(tmp_path)
    segments, metadata = bag_files(run_dir), (run_dir / "metadata.yaml").read_text()
    real_write = McapWriter.write
    written = Counter[str]()

    def lossy_write(self: McapWriter, connection, timestamp: int, data) -> None:
        written[connection.topic] += 1
        if written[connection.topic] != 50 or connection.topic != BLOCKS:  # loses one block
            real_write(self, connection, timestamp, data)

    monkeypatch.setattr(McapWriter, "write", lossy_write)
    with pytest.raises(MergeError, match=r"not verified, segments kept: /loadcell/blocks: merged "
                                         r"file holds 119 messages"):
        merge_run(run_dir, fsync=False)
    assert bag_files(run_dir) == segments and not (run_dir / MERGE_DIR).exists()
    assert (run_dir / "metadata.yaml").read_text() == metadata


def test_merge_refuses_a_run_still_recording_or_crashed(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    run_dir = make_run(tmp_path)
    (run_dir / ".partial").mkdir()
    assert main([str(run_dir)]) == 1
    assert "recover_bag first" in capsys.readouterr().err
    assert len(bag_files(run_dir)) >= 5


# A merge killed (os._exit: no clean-up runs) at one of its steps, in a child process.
CRASH = r"""
import os, sys
from pathlib import Path
from rosbags.rosbag2.storage_mcap import McapWriter
from superb_experiments.recording import merge

step = sys.argv[2]
if step == "writing":  # half the messages written to .merge/
    real_write, n = McapWriter.write, [0]
    def write(self, *args):
        n[0] += 1
        if n[0] == 200:
            self.bio.flush()
            os._exit(9)
        real_write(self, *args)
    McapWriter.write = write
else:  # the first atomic write of a fresh merge is the commit (metadata.yaml)
    real_wta = merge.write_text_atomic
    def wta(path, text, fsync=False):
        if step == "before_commit":  # the verified file is in the run folder, not listed
            os._exit(9)
        real_wta(path, text, fsync)
        os._exit(9)  # after_commit: metadata.yaml lists it; run.yaml, segments not done yet
    merge.write_text_atomic = wta
merge.merge_run(Path(sys.argv[1]), fsync=False)
"""


def crash_merge(run_dir: Path, step: str) -> None:
    proc = subprocess.run([sys.executable, "-c", CRASH, str(run_dir), step], check=False,
                          env=os.environ.copy(), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 9, proc.stderr


@pytest.mark.parametrize("step", ["writing", "before_commit", "after_commit"])
def test_a_merge_cut_short_loses_nothing_and_is_settled(tmp_path: Path, step: str) -> None:
    run_dir = make_run(tmp_path, "zstd")
    segments = bag_files(run_dir)
    before = contents(run_dir)
    crash_merge(run_dir, step)
    files = bag_files(run_dir)
    if step == "writing":
        assert files == segments and (run_dir / MERGE_DIR).is_dir()
    elif step == "before_commit":
        assert files == sorted([*segments, "r1.mcap"])
    else:
        assert files == sorted([*segments, "r1.mcap"])
        assert open_run(run_dir).run_metadata["segments"] == segments  # run.yaml not yet
    assert contents(run_dir) == before  # readable as is, everything in it, at every step

    if step == "after_commit":  # past the commit point: recover_bag finishes the merge
        rec = recover(run_dir)
        assert any("removed" in n and "leftover segment" in n for n in rec.merge), rec.merge
        assert rec.stop_reason == "completed" and rec.kept == ["r1.mcap"]
        assert bag_files(run_dir) == ["r1.mcap"]
        assert open_run(run_dir).run_metadata["merge"]["state"] == "done"
        assert merge_run(run_dir).state == "already merged"
    else:  # before it: merge_bag undoes the remains and merges again
        result = merge_run(run_dir, fsync=False)
        assert result.state == "done" and result.notes, result
        assert bag_files(run_dir) == ["r1.mcap"]
    assert not (run_dir / MERGE_DIR).exists()
    assert contents(run_dir) == before


def test_recover_bag_undoes_an_uncommitted_merge(tmp_path: Path) -> None:
    run_dir = make_run(tmp_path)
    segments = bag_files(run_dir)
    before = contents(run_dir)
    crash_merge(run_dir, "before_commit")
    rec = recover(run_dir)
    assert any("uncommitted merged file r1.mcap removed" in n for n in rec.merge), rec.merge
    assert bag_files(run_dir) == segments and rec.stop_reason == "completed"
    assert contents(run_dir) == before


def test_the_recorders_background_merges_run_in_order_and_report(tmp_path: Path) -> None:
    good = make_run(tmp_path / "a")
    bad = make_run(tmp_path / "b")
    (bad / ".partial").mkdir()  # refused by merge_bag: the failure is noted, segments kept
    logs: list[str] = []
    merges = BackgroundMerges(logs.append, logs.append)
    merges.submit(good, fsync=False, min_free_mb=0.0)
    merges.submit(bad, fsync=False, min_free_mb=0.0)
    assert merges.busy
    merges.finish(lambda: True)
    assert not merges.busy
    assert bag_files(good) == ["r1.mcap"]
    assert open_run(good).run_metadata["merge"]["state"] == "done"
    assert len(bag_files(bad)) >= 5
    assert open_run(bad).run_metadata["merge"]["state"] == "failed"
    assert logs[0].startswith(f"merged {good}") and "recover_bag first" in logs[1], logs
