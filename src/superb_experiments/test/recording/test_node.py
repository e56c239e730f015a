"""The recorder over real DDS: nothing lost, types and metadata right, no overwrite, disk checks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from superb_experiments.recording.msgtypes import parse_topic_entry
from superb_experiments.recording.reader import open_run

from tests.harness.recorder_topics import (
    FakeRig,
    committed,
    recorder_clients,
    recorder_session,
    run_yaml,
    start_recorder,
    start_req,
    stop_req,
    wait_merged,
    wait_recorder_subscribed,
)

pytestmark = pytest.mark.topic
BLOCKS = "/loadcell/blocks"


def test_topic_entries_parse() -> None:
    assert parse_topic_entry("loadcell/blocks") == ("loadcell/blocks",
                                                    "superb_msgs/msg/LoadCellBlock")
    assert parse_topic_entry("/foo:std_msgs/msg/String") == ("foo", "std_msgs/msg/String")
    assert parse_topic_entry("unknown") == ("unknown", None)
    with pytest.raises(ValueError, match="pkg/msg/Type"):
        parse_topic_entry("foo:String")


def test_records_every_message_with_types_and_metadata(ros_graph, tmp_bags: Path) -> None:
    session = recorder_session(ros_graph, tmp_bags, "-p", "progress_period:=1.0", merge=True)
    rig, start, stop = session.rig, session.start, session.stop
    res = ros_graph.call(start, start_req("camp", "run1", "plan: {dof: 1, build: balanced}\n"))
    assert res.success, res.message
    run_dir = Path(res.bag_path)
    assert run_dir == tmp_bags / "camp" / "run1"
    rig.running = True
    ros_graph.wait_until(lambda: rig.sent >= 250, 30, "2.5 s of rig data published")
    rig.running = False
    sent = rig.sent
    # everything published has been committed in closed segments: then stop
    ros_graph.wait_until(lambda: committed(run_dir, BLOCKS) >= sent, 20, "all blocks committed")
    res = ros_graph.call(stop, stop_req("completed"))
    assert res.success, res.message
    assert res.messages_written >= sent * 3
    assert "merging into run1.mcap in the background" in res.message
    wait_merged(ros_graph, run_dir)  # a clean stop: one verified file replaces the segments
    assert sorted(p.name for p in run_dir.iterdir()) == ["metadata.yaml", "run.yaml",
                                                         "run1.mcap"]

    with open_run(run_dir, required_topics=[BLOCKS, "/joint_states", "/drive/state",
                                            "/experiment/metadata", "/diagnostics"]) as run:
        types = {c.topic: c.msgtype for c in run.connections}
        assert types[BLOCKS] == "superb_msgs/msg/LoadCellBlock"
        assert types["/joint_states"] == "sensor_msgs/msg/JointState"
        assert types["/drive/state"] == "superb_msgs/msg/DriveState"
        assert types["/experiment/metadata"] == "superb_msgs/msg/RunMetadata"
        # every definition embedded, custom ones with their dependencies
        block_conn = next(c for c in run.connections if c.topic == BLOCKS)
        assert "MSG: std_msgs/Header" in block_conn.msgdef.data
        drive_conn = next(c for c in run.connections if c.topic == "/drive/state")
        assert "MSG: superb_msgs/DriveAxisState" in drive_conn.msgdef.data
        blocks = [m for _, m in run.read(BLOCKS)]
        metas = [m for _, m in run.read("experiment/metadata")]
        drives = [m for _, m in run.read("drive/state")]
        assert run.complete
    assert len(blocks) == sent
    assert [b.first_sample_index for b in blocks] == [100 * i for i in range(sent)]
    assert np.array_equal(blocks[17].raw_counts, (np.arange(300, dtype=np.int32) * 7 + 17))
    assert blocks[5].header.frame_id == "loadcell_link"
    assert drives[1].axes[1].joint_name == "actuator_2"
    assert len(metas) == 2 and metas[0].stop_reason == "" and metas[-1].stop_reason == "completed"
    assert metas[-1].campaign == "camp" and metas[-1].run_id == "run1"
    assert "dof: 1" in metas[-1].metadata_yaml and "git_commit" in metas[-1].metadata_yaml
    meta = run_yaml(run_dir)
    assert meta["stop_reason"] == "completed"
    assert meta["message_counts"][BLOCKS] == sent
    assert meta["run"] == {"plan": {"dof": 1, "build": "balanced"}}
    assert meta["software_version"] and "git_commit" in meta
    assert meta["segments"] == ["run1.mcap"] and meta["merge"]["segments"] >= 5
    assert meta["merge"]["messages"] == res.messages_written
    assert not (run_dir / ".partial").exists()
    assert "loadcell/blocks" in session.process.log_text()  # progress lines name the topics

    # never overwrite: the same run again is refused and the bag is untouched
    before = sorted((p.name, p.stat().st_size) for p in run_dir.iterdir())
    res = ros_graph.call(start, start_req("camp", "run1"))
    assert not res.success and "exists" in res.message
    assert sorted((p.name, p.stat().st_size) for p in run_dir.iterdir()) == before
    # bad input is refused clearly
    res = ros_graph.call(start, start_req("camp", "../evil"))
    assert not res.success and "invalid run_id" in res.message
    res = ros_graph.call(start, start_req("camp", "run2", "a: [unclosed"))
    assert not res.success and "not valid YAML" in res.message
    res = ros_graph.call(stop, stop_req("again"))
    assert not res.success and "not recording" in res.message


def test_disk_space_checks(ros_graph, tmp_bags: Path) -> None:
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from superb_experiments.recording.msgtypes import METADATA_QOS

    from superb_msgs.msg import RunMetadata

    node = ros_graph.node
    announced: list[RunMetadata] = []
    node.create_subscription(RunMetadata, "experiment/metadata", announced.append, METADATA_QOS)
    session = recorder_session(ros_graph, tmp_bags, "-p", "min_free_mb:=1.0", merge=True)
    rig, start, stop = session.rig, session.start, session.stop
    res = ros_graph.call(start, start_req("camp", "early"))
    assert res.success, res.message
    run_dir = Path(res.bag_path)
    rig.running = True
    ros_graph.wait_until(lambda: committed(run_dir, BLOCKS) >= 50, 20, "some blocks committed")
    # the disk "fills up": the free-space threshold rises above what is free
    set_params = node.create_client(SetParameters, "recorder/set_parameters")
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=1e12)
    result = ros_graph.call(set_params, SetParameters.Request(
        parameters=[Parameter(name="min_free_mb", value=value)]))
    assert result.results[0].successful
    # the stop is announced on experiment/metadata only once bag and run.yaml are final
    ros_graph.wait_until(lambda: any(m.stop_reason.startswith("disk full") for m in announced),
                         20, "the recorder announcing its 'disk full' stop")
    assert str(run_yaml(run_dir).get("stop_reason", "")).startswith("disk full")
    rig.running = False
    res = ros_graph.call(stop, stop_req("late stop"))
    assert not res.success and "disk full" in res.message and res.bag_path == str(run_dir)
    # the earlier bag is intact and says why it ended
    with open_run(run_dir, required_topics=[BLOCKS]) as run:
        blocks = [m.first_sample_index for _, m in run.read(BLOCKS)]
        metas = [m for _, m in run.read("experiment/metadata")]
    assert blocks == [100 * i for i in range(len(blocks))] and len(blocks) >= 50
    assert metas[-1].stop_reason.startswith("disk full")
    assert "merge" not in run_yaml(run_dir)  # a fault: the run keeps its segments
    assert len(list(run_dir.glob("early_*.mcap"))) >= 2
    # and a new run is refused before it starts, creating nothing
    res = ros_graph.call(start, start_req("camp", "refused"))
    assert not res.success and "min_free_mb" in res.message
    assert not (tmp_bags / "camp" / "refused").exists()


def test_run_time_parameters_take_effect_at_the_next_run_read_only_ones_are_refused(
        ros_graph, tmp_bags: Path) -> None:
    from tests.harness.parameters import set_parameter

    start_recorder(ros_graph, tmp_bags)
    start, stop = recorder_clients(ros_graph.node)
    assert ros_graph.call(start, start_req("camp", "r")).success
    assert ros_graph.call(stop, stop_req("done")).success
    res = ros_graph.call(start, start_req("camp", "r"))
    assert not res.success and "exists" in res.message  # on_exists: refuse
    # refused with the reason: a bad choice, out of range, read-only (topics were once
    # accepted and never subscribed)
    for name, value, why in (("storage", "zip", "mcap, sqlite3"),
                             ("on_exists", "overwrite", "refuse, rename"),
                             ("stop_drain_timeout", 100.0, "out of range"),
                             ("topics", ["joint_states"], "read-only"),
                             ("segment_duration", 5.0, "read-only")):
        refused = set_parameter(ros_graph, "recorder", name, value)
        assert not refused.successful and why in refused.reason, (name, refused.reason)
    assert set_parameter(ros_graph, "recorder", "on_exists", "rename").successful
    assert set_parameter(ros_graph, "recorder", "storage", "sqlite3").successful
    refused = set_parameter(ros_graph, "recorder", "compression", "zstd")  # mcap chunks only
    assert not refused.successful and "storage mcap" in refused.reason, refused.reason
    res = ros_graph.call(start, start_req("camp", "r"))
    assert res.success, res.message
    assert Path(res.bag_path) == tmp_bags / "camp" / "r_2"
    assert ros_graph.call(stop, stop_req("done")).success
    meta = run_yaml(tmp_bags / "camp" / "r_2")
    assert meta["storage"] == "sqlite3"
    assert meta["recorder"]["on_exists"] == "rename"


def test_cli_mode_records_for_a_duration_and_renames_on_request(ros_graph, tmp_bags: Path
                                                                ) -> None:
    (tmp_bags / "cli" / "r").mkdir(parents=True)
    result = ros_graph.run(
        "superb_experiments", "recorder", "--campaign", "cli", "--run", "r", "--duration", "1",
        "--bags-root", str(tmp_bags), "--storage", "sqlite3", "--ros-args", "-p",
        "on_exists:=rename", timeout=60,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    run_dir = tmp_bags / "cli" / "r_2"
    assert "exists: recording as r_2" in result.stdout + result.stderr
    # merged (sqlite3 too) before the command returned, the segments gone
    assert sorted(p.name for p in run_dir.iterdir()) == ["metadata.yaml", "r_2.db3", "run.yaml"]
    assert run_yaml(run_dir)["merge"]["state"] == "done"
    with open_run(run_dir, required_topics=["experiment/metadata"]) as run:
        metas = [m for _, m in run.read("experiment/metadata")]
    assert metas[-1].stop_reason == "completed: duration elapsed"
    assert metas[-1].start_reason.startswith("cli")


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_signal_closes_the_bag_cleanly(ros_graph, tmp_bags: Path, sig: str) -> None:
    import signal

    node = ros_graph.node
    rig = FakeRig(node)
    rec = ros_graph.start("superb_experiments", "recorder", "--campaign", "sig", "--run", sig,
                          "--bags-root", str(tmp_bags))
    wait_recorder_subscribed(ros_graph, rig)
    run_dir = tmp_bags / "sig" / sig
    rig.running = True
    ros_graph.wait_until(lambda: committed(run_dir, BLOCKS) >= 30, 30, "blocks committed")
    rec.expected_exit = True
    rec.send_signal(getattr(signal, sig))
    assert rec.wait(20) == 0
    rig.running = False
    with open_run(run_dir, required_topics=[BLOCKS]) as run:
        blocks = [m.first_sample_index for _, m in run.read(BLOCKS)]
        metas = [m for _, m in run.read("experiment/metadata")]
        assert run.complete
    assert metas[-1].stop_reason == f"interrupted: {sig}"
    assert blocks == list(range(blocks[0], blocks[0] + 100 * len(blocks), 100))
    assert len(blocks) >= 30 and not (run_dir / ".partial").exists()
    # an interrupted recording stopped cleanly: merged before the recorder exited
    assert [p.name for p in run_dir.glob("*.mcap")] == [f"{sig}.mcap"]
