"""recording.reader: run bags read with rosbags only (multi-segment bags, clear errors)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from superb_experiments.recording.reader import (
    BagError,
    custom_types,
    find_msg_dirs,
    open_run,
    run_typestore,
)
from superb_experiments.recording.writer import SegmentedBagWriter

BLOCK = "superb_msgs/msg/LoadCellBlock"
JOINTS = "sensor_msgs/msg/JointState"


def make_block(index: int, n: int = 100) -> object:
    ts = run_typestore()
    header = ts.types["std_msgs/msg/Header"](
        stamp=ts.types["builtin_interfaces/msg/Time"](
            sec=index // 100, nanosec=index % 100 * 10**7
        ),
        frame_id="loadcell_link",
    )
    return ts.types[BLOCK](
        header=header, first_sample_index=index * n, sample_rate=1e4, sample_count=n,
        gap_before=0, tared=True, raw_counts=np.arange(3 * n, dtype=np.int32) + index,
        cell_forces=np.full(3 * n, index, np.float32), fx=np.full(n, 1.5, np.float32),
        fy=np.full(n, -2.0, np.float32), mz=np.linspace(0, 1, n, dtype=np.float32),
        saturation=np.zeros(n, np.uint8),
    )


def write_run(run_dir: Path, blocks: int = 30, segment_every: int = 7) -> None:
    """A multi-segment run: ``blocks`` LoadCellBlocks plus one JointState per block."""
    ts = run_typestore()
    now = [0.0]
    writer = SegmentedBagWriter(run_dir, ts, segment_duration=1.0, clock=lambda: now[0],
                                fsync=False)
    writer.open()
    writer.add_topic("/loadcell/blocks", BLOCK)
    writer.add_topic("/joint_states", JOINTS)
    js = ts.types[JOINTS]
    for i in range(blocks):
        t_ns = 10**9 + i * 10**7
        writer.write("/loadcell/blocks", t_ns, ts.serialize_cdr(make_block(i), BLOCK))
        joint = js(header=make_block(i).header, name=["actuator_1", "actuator_2"],
                   position=np.array([0.1 * i, 0.2]), velocity=np.zeros(2), effort=np.zeros(2))
        writer.write("/joint_states", t_ns + 1, ts.serialize_cdr(joint, JOINTS))
        if (i + 1) % segment_every == 0:
            now[0] += 1.0
    writer.close()


def test_custom_types_found() -> None:
    assert find_msg_dirs("superb_msgs"), "superb_msgs .msg files not found"
    types = custom_types()
    assert BLOCK in types and "superb_msgs/msg/RunMetadata" in types


def test_multi_segment_round_trip(tmp_path: Path) -> None:
    run_dir = tmp_path / "camp" / "run1"
    write_run(run_dir)
    segments = sorted(p.name for p in run_dir.glob("*.mcap"))
    assert len(segments) >= 4, segments
    with open_run(run_dir, required_topics=["loadcell/blocks", "/joint_states"]) as run:
        blocks = [m for _, m in run.read("loadcell/blocks")]
        joints = [m for _, m in run.read("joint_states")]
        assert run.topics["/loadcell/blocks"].msgcount == 30
    assert [b.first_sample_index for b in blocks] == [i * 100 for i in range(30)]
    assert np.array_equal(blocks[7].raw_counts, np.arange(300, dtype=np.int32) + 7)
    assert np.allclose(blocks[3].mz, np.linspace(0, 1, 100))
    assert [j.position[0] for j in joints] == pytest.approx([0.1 * i for i in range(30)])
    assert list(joints[0].name) == ["actuator_1", "actuator_2"]


def test_missing_path_and_not_a_bag(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="no such file"):
        open_run(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match="not a rosbag2 bag"):
        open_run(tmp_path / "empty")


def test_missing_topic_named(tmp_path: Path) -> None:
    write_run(tmp_path / "r")
    with pytest.raises(BagError, match=r"missing topic /drive/state.*loadcell/blocks"):
        open_run(tmp_path / "r", required_topics=["drive/state"])


def test_incomplete_bag_points_to_recovery(tmp_path: Path) -> None:
    write_run(tmp_path / "r")
    (tmp_path / "r" / "metadata.yaml").unlink()
    with pytest.raises(BagError, match="recover_bag") as info:
        open_run(tmp_path / "r")
    assert str(tmp_path / "r") in str(info.value)


def test_truncated_segment_is_reported(tmp_path: Path) -> None:
    write_run(tmp_path / "r")
    victim = sorted((tmp_path / "r").glob("*.mcap"))[1]
    os.truncate(victim, victim.stat().st_size // 2)
    with pytest.raises(BagError, match=str(tmp_path / "r")), open_run(tmp_path / "r") as run:
        for _ in run.read("loadcell/blocks"):
            pass


def test_missing_segment_file_is_reported(tmp_path: Path) -> None:
    write_run(tmp_path / "r")
    sorted((tmp_path / "r").glob("*.mcap"))[0].unlink()
    with pytest.raises(BagError, match="missing"):
        open_run(tmp_path / "r")
