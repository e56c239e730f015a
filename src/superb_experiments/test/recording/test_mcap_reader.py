"""An independent reader: Foxglove's `mcap` + `mcap-ros2-support` decode a recorded run.

docs/recording.md says every segment is a complete, self-describing mcap file (schemas with the
dependent definitions, encoding ros2msg) that reads without our packages. Here a run recorded by
the real recorder over DDS is read with those libraries only, from the embedded schemas: every
message of every segment decodes, the counts per topic equal metadata.yaml's, and the values
equal rosbags' reading.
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
    FakeRig,
    committed,
    recorder_clients,
    start_req,
    stop_req,
    wait_recorder_subscribed,
)

BLOCKS = "/loadcell/blocks"


def decode_run(run_dir: Path) -> tuple[Counter[str], dict[str, list[Any]]]:
    """Every message of every segment file of the run, decoded by mcap_ros2 (counts, messages)."""
    counts: Counter[str] = Counter()
    msgs: dict[str, list[Any]] = {}
    for seg in sorted(run_dir.glob("*.mcap")):
        with seg.open("rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            assert summary is not None, f"{seg.name}: no summary section"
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


@pytest.mark.topic
def test_foxglove_mcap_decodes_every_message_of_a_recorded_run(ros_graph, tmp_bags: Path
                                                               ) -> None:
    ros_graph.start("superb_experiments", "recorder",
                    ros_args=["-p", f"bags_root:={tmp_bags}", "-p", "segment_duration:=0.5"])
    node = ros_graph.node
    rig = FakeRig(node)
    start, stop = recorder_clients(node)
    wait_recorder_subscribed(ros_graph, rig)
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
    assert len(list(run_dir.glob("*.mcap"))) >= 3  # several segments, each read on its own

    counts, msgs = decode_run(run_dir)
    listed = metadata_counts(run_dir)  # also the subscribed topics nobody published on (0)
    assert dict(counts) == {t: n for t, n in listed.items() if n}
    assert counts[BLOCKS] == sent
    for topic in ("/joint_states", "/drive/state", "/loadcell/wrench", "/diagnostics",
                  "/experiment/metadata"):
        assert counts[topic] > 0, topic

    # the values too, against rosbags (custom, nested and standard types)
    blocks = msgs[BLOCKS]
    assert [b.first_sample_index for b in blocks] == [100 * i for i in range(sent)]
    with open_run(run_dir) as run:
        ref_blocks = [m for _t, m in run.read(BLOCKS)]
        ref_meta = [m for _t, m in run.read("experiment/metadata")]
    for ours, ref in zip(blocks, ref_blocks, strict=True):
        assert ours.header.frame_id == ref.header.frame_id == "loadcell_link"
        assert (ours.header.stamp.sec, ours.header.stamp.nanosec) == \
            (ref.header.stamp.sec, ref.header.stamp.nanosec)
        assert np.array_equal(np.asarray(ours.fx, np.float32), ref.fx)
        assert np.array_equal(np.asarray(ours.raw_counts, np.int32), ref.raw_counts)
    drive = msgs["/drive/state"][0]
    assert [a.joint_name for a in drive.axes] == ["actuator_1", "actuator_2"]
    metas = msgs["/experiment/metadata"]
    assert [m.stop_reason for m in metas] == [m.stop_reason for m in ref_meta]
    assert metas[-1].stop_reason == "completed" and "dof: 2" in metas[-1].metadata_yaml
