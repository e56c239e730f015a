"""The recorder's run decisions without ROS: start refusals and renames, the drain's topics, the
stop's report, the metadata document, the command line's stops."""

from __future__ import annotations

import errno
import struct
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
from superb_experiments.recording.parameters import parameter_overrides, parse_args
from superb_experiments.recording.run import (
    RECORDED_PARAMETERS,
    SIGNAL_DRAIN_MAX_S,
    CliStop,
    Recording,
    StartPlan,
    disk_full,
    drain_timeout,
    metadata_doc,
    not_recording,
    plan_drain,
    plan_start,
    progress_line,
    run_yaml_doc,
    stop_message,
    stop_reason_for,
)

S = 1_000_000_000  # ns


def stamped(ns: int) -> bytes:
    """CDR bytes (little endian) of a message starting with a header stamped ``ns``."""
    return b"\x00\x01\x00\x00" + struct.pack("<iI", ns // S, ns % S)


def fake_writer(**topics: tuple[int, int]) -> Any:
    """What the run functions read of a SegmentedBagWriter: topic -> (count, bytes)."""
    specs = {t: SimpleNamespace(count=c, nbytes=b) for t, (c, b) in topics.items()}
    return SimpleNamespace(topics=specs, committed_count=sum(c for c, _ in topics.values()),
                           byte_count=sum(b for _, b in topics.values()),
                           segments=[Path("r_00000.mcap"), Path("r_00001.mcap")],
                           storage="mcap", compression="none")


def recording(**topics: tuple[int, int]) -> Recording:
    return Recording("camp", "r", Path("/bags/camp/r"), fake_writer(**topics),
                     SimpleNamespace(stop_reason=""), "test", 1_700_000_000.0, 100.0,
                     user_meta={"plan": 1})


def test_start_refuses_bad_names_yaml_and_low_disk_before_creating_anything(
        tmp_path: Path) -> None:
    ok = plan_start("camp", "r1", "a: 1\n", tmp_path, 1000.0, 500.0, "refuse")
    assert ok == StartPlan(tmp_path / "camp" / "r1", "", {"a": 1})
    assert plan_start("camp", "r1", "  ", tmp_path, 1000.0, 500.0, "refuse").user_meta == {}
    assert "invalid run_id '../evil'" in str(plan_start("camp", "../evil", "", tmp_path, 1e3,
                                                        500.0, "refuse"))
    assert "invalid campaign ''" in str(plan_start("", "r", "", tmp_path, 1e3, 500.0, "refuse"))
    assert "not valid YAML" in str(plan_start("c", "r", "a: [", tmp_path, 1e3, 500.0, "refuse"))
    low = plan_start("c", "r", "", tmp_path, 499.0, 500.0, "refuse")
    assert isinstance(low, str) and "499 MB free" in low and "min_free_mb=500" in low
    assert not any(tmp_path.iterdir())


def test_start_renames_to_the_first_free_suffix_only_when_asked(tmp_path: Path) -> None:
    for name in ("r", "r_2", "r_3"):
        (tmp_path / "c" / name).mkdir(parents=True)
    plan = plan_start("c", "r", "", tmp_path, 1e3, 0.0, "rename")
    assert isinstance(plan, StartPlan)
    assert plan.run_dir == tmp_path / "c" / "r_4" and "recording as r_4" in plan.note
    # refuse: the existing folder is the writer's to refuse, the name is kept
    plan = plan_start("c", "r", "", tmp_path, 1e3, 0.0, "refuse")
    assert isinstance(plan, StartPlan) and plan.run_dir == tmp_path / "c" / "r"


def test_drain_waits_only_for_live_topics_dated_the_right_way() -> None:
    stop = 50 * S
    last_rx = {
        "/stamped": (stop - S // 10, stamped(stop - S // 10)),     # header on our clock
        "/device_clock": (stop - S // 10, stamped(3 * S)),         # header on another clock
        "/plain": (stop - S // 10, b"\x00\x01\x00\x00"),
        "/silent": (stop - 5 * S, stamped(stop - 5 * S)),
        "/excluded": (stop, stamped(stop)),
        "/gone": (stop, stamped(stop)),
    }
    topics = [*last_rx, "/never"]
    drain = plan_drain(stop, 2.0, topics, last_rx, {"/excluded"},
                       lambda t: 0 if t == "/gone" else 1,
                       {"/stamped": True, "/device_clock": True, "/silent": True},
                       clock=lambda: 0.0)
    assert sorted(drain.waiting) == ["/device_clock", "/plain", "/stamped"]
    assert drain.waiting["/stamped"].by_stamp
    assert not drain.waiting["/device_clock"].by_stamp and not drain.waiting["/plain"].by_stamp
    assert drain.skipped == {"/excluded": "excluded (stop_drain_exclude)",
                             "/gone": "no publisher", "/never": "no message during the run",
                             "/silent": "silent for 5.0 s"}


def test_drain_timeout_is_the_parameter_capped_by_a_signal() -> None:
    assert drain_timeout(2.0, None) == 2.0
    assert drain_timeout(2.0, SIGNAL_DRAIN_MAX_S) == SIGNAL_DRAIN_MAX_S
    assert drain_timeout(0.5, SIGNAL_DRAIN_MAX_S) == 0.5


def test_stop_reasons_and_answers() -> None:
    assert stop_reason_for(OSError(errno.ENOSPC, "No space")).startswith("disk full: ")
    assert stop_reason_for(OSError(errno.EIO, "I/O")).startswith("aborted: write error: ")
    assert disk_full(600.0, 500.0) is None
    assert disk_full(12.0, 500.0) == "disk full: 12 MB free, below min_free_mb=500"
    assert not_recording(None) == (False, "not recording", "", 0)
    last = {"stop_reason": "disk full: x", "bag_path": "/b/c/r", "messages": 7}
    assert not_recording(last) == (False, "not recording; last run stopped: disk full: x",
                                   "/b/c/r", 7)


def test_stop_message_reports_counts_merge_and_drain() -> None:
    rec = recording(**{"/a": (3, 2_000_000), "/b": (4, 1_500_000)})
    assert stop_message(rec, "done", None) == ("stopped (done): 7 messages, 3.5 MB in 2 "
                                               "segments at /bags/camp/r")
    rec.drain_report = {"duration_s": 0.1234, "timed_out": ["/b"]}
    message = stop_message(rec, "done", "r.mcap")
    assert message.endswith("; merging into r.mcap in the background; drained 0.123 s (timed "
                            "out waiting for /b)")


def test_end_drain_keeps_the_report_once() -> None:
    from superb_experiments.recording.drain import StopDrain

    rec = recording()
    assert rec.end_drain() == {}
    rec.drain = StopDrain(0, 1.0, clock=lambda: 5.0)
    rec.drain.wait_for("/a", by_stamp=False)
    report = rec.end_drain()
    assert rec.drain is None and report["timed_out"] == ["/a"] and rec.drain_report is report


def test_metadata_document_and_run_yaml() -> None:
    rec = recording(**{"/a": (3, 10)})
    params: dict[str, Any] = {name: 0 for name in RECORDED_PARAMETERS}
    params.update(topics=("a", "b"), stop_drain_exclude=("x",))
    doc = metadata_doc(rec, params, "1.2", "abc", 1_700_000_060.0, 160.5)
    assert doc["campaign"] == "camp" and doc["run"] == {"plan": 1}
    assert doc["recorder"]["topics"] == ["a", "b"] and list(doc["recorder"]) == list(
        RECORDED_PARAMETERS)
    assert doc["start_time"].startswith("2023-11-14T22:13:20") and "stop_time" not in doc
    stopped = metadata_doc(rec, params, "1.2", "abc", 1_700_000_060.0, 160.5, stopped=True)
    assert stopped["duration_s"] == 60.5 and stopped["message_counts"] == {"/a": 3}
    assert stopped["stop_time"].startswith("2023-11-14T22:14:20")
    yaml_doc = run_yaml_doc(rec, stopped, merge_pending=True)
    assert yaml_doc["segments"] == ["r_00000.mcap", "r_00001.mcap"]
    assert yaml_doc["merge"] == {"state": "pending"} and "merge" not in stopped
    assert "merge" not in run_yaml_doc(rec, stopped, merge_pending=False)


def test_progress_line_counts_since_the_last_line() -> None:
    rec = recording(**{"/b": (10, 2_000_000), "/a": (4, 0)})
    assert progress_line(rec, 5.2) == ("camp/r 5 s, 2 segments: /a 4 (+4, 0.0 MB); /b 10 "
                                       "(+10, 2.0 MB)")
    rec.writer.topics["/b"].count = 25
    assert "/b 25 (+15," in progress_line(rec, 10.0)


def test_cli_stops_first_signal_drains_second_closes_duration_drains_fully() -> None:
    now = [0.0]
    stop = CliStop(clock=lambda: now[0])
    stop.started(2.0)
    assert stop.decide([], recording=True, draining=False) is None
    first = stop.decide(["SIGINT"], recording=True, draining=False)
    assert first is not None and not first.at_once
    assert first.reason == "interrupted: SIGINT" and first.max_drain_s == SIGNAL_DRAIN_MAX_S
    assert stop.decide(["SIGINT"], recording=True, draining=True) is None  # already acted on
    second = stop.decide(["SIGINT", "SIGTERM"], recording=True, draining=True)
    assert second is not None and second.at_once and second.reason == "interrupted: SIGINT"

    timed = CliStop(clock=lambda: now[0])
    timed.started(2.0)
    now[0] = 1.9
    assert timed.decide([], recording=True, draining=False) is None
    now[0] = 2.0
    elapsed = timed.decide([], recording=True, draining=False)
    assert elapsed is not None and elapsed.reason == "completed: duration elapsed"
    assert elapsed.max_drain_s is None and not elapsed.at_once
    assert timed.decide([], recording=True, draining=False) is None  # once
    # a signal while the duration's drain runs closes at once
    closing = timed.decide(["SIGTERM"], recording=True, draining=True)
    assert closing is not None and closing.at_once
    untimed = CliStop(clock=lambda: now[0])
    untimed.started(0.0)
    now[0] = 1e9
    assert untimed.decide([], recording=True, draining=False) is None


def test_command_line_options_become_parameter_overrides() -> None:
    args = parse_args(["--campaign", "c", "--run", "r", "--bags-root", "/b", "--topics", "a",
                       "b:std_msgs/msg/String"])
    assert parameter_overrides(args) == ["-p", "bags_root:=/b", "-p",
                                         "topics:=['a','b:std_msgs/msg/String']"]
    assert parameter_overrides(parse_args([])) == []
    with pytest.raises(SystemExit):
        parse_args(["--campaign", "c"])
