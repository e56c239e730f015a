"""An independent reader: Foxglove's `mcap` + `mcap-ros2-support` decode a recorded run.

docs/recording.md says every bag file of a run (each segment, or the merged file of a clean
stop) is a complete, self-describing mcap file (schemas with the dependent definitions, encoding
ros2msg) that reads without our packages, compressed or not. Here runs recorded by the real
recorder over DDS (segments; zstd-compressed segments; compressed and merged) are read with those
libraries only, from the embedded schemas: every message of every file decodes, the counts per
topic equal metadata.yaml's, the load-cell blocks are those published, and the values equal
rosbags' reading.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from ruamel.yaml import YAML
from superb_experiments.recording.reader import open_run

from tests.harness.recorder_topics import (
    BLOCK_SAMPLES,
    committed,
    recorder_session,
    start_req,
    stop_req,
    wait_merged,
)

BLOCKS = "/loadcell/blocks"


def decode_run(run_dir: Path, compression: str = ""
               ) -> tuple[Counter[str], dict[str, list[Any]]]:
    """Every message of every mcap file of the run, decoded by mcap_ros2 (counts, messages);
    every chunk of every file compressed as ``compression`` says ("" = none)."""
    counts: Counter[str] = Counter()
    msgs: dict[str, list[Any]] = {}
    for seg in sorted(run_dir.glob("*.mcap")):
        with seg.open("rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            assert summary is not None, f"{seg.name}: no summary section"
            assert summary.chunk_indexes
            assert {c.compression for c in summary.chunk_indexes} == {compression}, seg.name
            for schema, channel, _message, decoded in reader.iter_decoded_messages():
                assert schema is not None and schema.encoding == "ros2msg"
                assert channel.message_encoding == "cdr"
                counts[channel.topic] += 1
                msgs.setdefault(channel.topic, []).append(decoded)
            stats = summary.statistics
            assert stats is not None
            assert stats.message_count == sum(stats.channel_message_counts.values())
    return counts, msgs


def metadata_counts(run_dir: Path) -> dict[str, int]:
    info = YAML(typ="safe").load((run_dir / "metadata.yaml").read_text())
    info = info["rosbag2_bagfile_information"]
    out = {e["topic_metadata"]["name"]: int(e["message_count"])
           for e in info["topics_with_message_count"]}
    assert sum(out.values()) == info["message_count"]
    return out


LAYOUTS = {  # name: (recorder parameters, merged at the stop, chunk compression)
    "segments": (["-p", "compression:=none"], False, ""),
    "compressed": (["-p", "compression:=zstd"], False, "zstd"),
    "compressed_merged": (["-p", "compression:=zstd"], True, "zstd"),
}


@pytest.mark.topic
@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_foxglove_mcap_decodes_every_message_of_a_recorded_run(ros_graph, tmp_bags: Path,
                                                               layout: str) -> None:
    params, merge, compression = LAYOUTS[layout]
    session = recorder_session(ros_graph, tmp_bags, "-p", "segment_duration:=0.5", *params,
                               merge=merge)
    rig, start, stop = session.rig, session.start, session.stop
    res = ros_graph.call(start, start_req("indep", "run1", "plan: {dof: 2}\n"))
    assert res.success, res.message
    run_dir = Path(res.bag_path)
    rig.running = True
    ros_graph.wait_until(lambda: rig.sent >= 150, 30, "1.5 s of rig data published")
    rig.running = False
    sent = rig.sent
    ros_graph.wait_until(lambda: committed(run_dir, BLOCKS) >= sent, 20, "all blocks committed")
    res = ros_graph.call(stop, stop_req("completed"))
    assert res.success, res.message
    if merge:
        wait_merged(ros_graph, run_dir)
        assert [p.name for p in run_dir.glob("*.mcap")] == ["run1.mcap"]
    else:
        assert len(list(run_dir.glob("*.mcap"))) >= 3  # several segments, each read on its own

    counts, msgs = decode_run(run_dir, compression)
    listed = metadata_counts(run_dir)  # also the subscribed topics nobody published on (0)
    assert dict(counts) == {t: n for t, n in listed.items() if n}
    assert counts[BLOCKS] == sent
    for topic in ("/joint_states", "/drive/state", "/loadcell/wrench", "/diagnostics",
                  "/experiment/metadata"):
        assert counts[topic] > 0, topic

    # the blocks are those published (FakeRig.tick's content) ...
    blocks = msgs[BLOCKS]
    n = BLOCK_SAMPLES
    assert [b.first_sample_index for b in blocks] == [n * i for i in range(sent)]
    for i in (0, sent // 2, sent - 1):
        assert np.array_equal(np.asarray(blocks[i].raw_counts, np.int32),
                              (np.arange(3 * n, dtype=np.int32) * 7 + i) % 8_000_000)
        assert np.array_equal(np.asarray(blocks[i].fx, np.float32),
                              np.sin(np.arange(n, dtype=np.float32) + i).astype(np.float32))
    # ... and equal rosbags' reading (custom, nested and standard types)
    with open_run(run_dir) as run:
        assert {t: i.msgcount for t, i in run.topics.items()} == listed
        ref_blocks = [m for _t, m in run.read(BLOCKS)]
        ref_meta = [m for _t, m in run.read("experiment/metadata")]
        ref_joints = [m for _t, m in run.read("joint_states")]
    assert len(ref_joints) == counts["/joint_states"]
    for ours, ref in zip(blocks, ref_blocks, strict=True):
        assert ours.header.frame_id == ref.header.frame_id == "loadcell_link"
        assert (ours.header.stamp.sec, ours.header.stamp.nanosec) == \
            (ref.header.stamp.sec, ref.header.stamp.nanosec)
        assert np.array_equal(np.asarray(ours.fx, np.float32), ref.fx)
        assert np.array_equal(np.asarray(ours.raw_counts, np.int32), ref.raw_counts)
    for ours, ref in zip(msgs["/joint_states"], ref_joints, strict=True):
        assert list(ours.position) == list(ref.position)
    drive = msgs["/drive/state"][0]
    assert [a.joint_name for a in drive.axes] == ["actuator_1", "actuator_2"]
    metas = msgs["/experiment/metadata"]
    assert [m.stop_reason for m in metas] == [m.stop_reason for m in ref_meta]
    assert metas[-1].stop_reason == "completed" and "dof: 2" in metas[-1].metadata_yaml
