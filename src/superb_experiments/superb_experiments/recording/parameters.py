"""The recorder's parameters (their table and the check of a change) and its command line.

Read-only parameters are what the subscriptions and timers are made of at start-up; the others
are read where they are used: the next run, the next stop, the next disk check
(docs/recording.md).
"""

from __future__ import annotations

import argparse
from collections.abc import Collection, Mapping, Sequence
from pathlib import Path
from typing import Any

from superb_common import Param
from superb_experiments.recording.layout import COMPRESSIONS, check_compression
from superb_experiments.recording.msgtypes import KNOWN_TYPES, parse_topic_entry

__all__ = ["DEFAULT_DRAIN_EXCLUDE", "DEFAULT_TOPICS", "check_parameters", "parameter_overrides",
           "parameter_table", "parse_args"]

DEFAULT_TOPICS = list(KNOWN_TYPES)
#: Published on events, not streamed: a stop cannot wait for their next message
#: (the sequencer, which calls recorder/stop, publishes experiment/status itself).
DEFAULT_DRAIN_EXCLUDE = ["experiment/status", "diagnostics"]


def parameter_table(root: Path) -> dict[str, Param]:
    """The recorder's parameters. Read-only: what its subscriptions and timers are made of at
    start-up; the others are read where they are used (docs/recording.md)."""
    return {
        "topics": Param(DEFAULT_TOPICS, "topics to record: name or name:pkg/msg/Type",
                        read_only=True),
        "bags_root": Param(str(root / "bags"), "folder holding <campaign>/<run_id>/ (from the "
                           "next run)"),
        "storage": Param("mcap", "rosbag2 storage of the segments (from the next run)",
                         choices=("mcap", "sqlite3")),
        "compression": Param("none", "zstd: compress every mcap chunk (storage mcap only; from "
                             "the next run)", choices=tuple(COMPRESSIONS)),
        "merge_at_stop": Param(True, "after a clean stop, merge the run's segments into one "
                               "verified <run_id>.mcap in the background (from the next stop)"),
        "segment_duration": Param(0.5, "s, length of a segment file = worst-case data lost on "
                                  "SIGKILL", (0.05, 60.0), read_only=True),
        "min_free_mb": Param(500.0, "MB; refuse to start below this free space, stop with "
                             "'disk full' during", (0.0, 1e12)),
        "queue_depth": Param(2000, "subscription history depth (messages) per topic",
                             (1, 100000), read_only=True),
        "progress_period": Param(5.0, "s between progress log lines (0 = off)", (0.0, 3600.0),
                                 read_only=True),
        "fsync": Param(True, "fsync each segment when it is closed (power-loss safety; from "
                       "the next run)"),
        "on_exists": Param("refuse", "when the run folder exists: refuse, or rename (append "
                           "_2, _3, ...)", choices=("refuse", "rename")),
        "stop_drain_timeout": Param(2.0, "s; at a stop, keep recording until every live topic "
                                    "delivered a message stamped at or after the stop time, at "
                                    "most this long (0 = close at once)", (0.0, 60.0)),
        "stop_drain_exclude": Param(DEFAULT_DRAIN_EXCLUDE, "topics a stop does not wait for "
                                    "(published on events or rarely)"),
    }


def check_parameters(values: Mapping[str, Any], changed: Collection[str]) -> str | None:
    """The reason to refuse the parameter ``values`` (all of them, ``changed`` the names set
    now), or None. Ranges and choices are checked by ``Param``; this checks what crosses
    parameters. Every run-time parameter is read where it is used, so an accepted change needs
    nothing applied."""
    if not str(values["bags_root"]).strip():
        return "bags_root must name a folder"
    problem = check_compression(str(values["storage"]), str(values["compression"]))
    if problem:
        return problem
    for topic in values["stop_drain_exclude"]:
        if not str(topic).strip():
            return "stop_drain_exclude: empty topic name"
    if "topics" in changed:  # (read-only: only the start-up value comes here)
        try:
            [parse_topic_entry(e) for e in values["topics"]]
        except ValueError as exc:
            return str(exc)
    return None


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    """The recorder's command line (ROS arguments removed); exits 2 on bad usage."""
    parser = argparse.ArgumentParser(
        prog="recorder",
        description="Record the rig's topics to crash-safe rosbag2 bags (docs/recording.md). "
        "Without --campaign: wait for recorder/start and recorder/stop service calls.",
    )
    parser.add_argument("--campaign", help="record one run now into <bags_root>/CAMPAIGN/RUN/")
    parser.add_argument("--run", help="run id (with --campaign)")
    parser.add_argument("--duration", type=float, default=0.0,
                        help="s; stop after this long (default: until SIGINT/SIGTERM)")
    parser.add_argument("--metadata-yaml", default="", help="YAML text stored as run metadata")
    parser.add_argument("--bags-root", help="override the bags_root parameter")
    parser.add_argument("--storage", choices=["mcap", "sqlite3"], help="override storage")
    parser.add_argument("--compression", choices=sorted(COMPRESSIONS),
                        help="override compression (zstd: mcap chunks)")
    parser.add_argument("--topics", nargs="+", help="override the topics parameter")
    args = parser.parse_args(list(argv))
    if bool(args.campaign) != bool(args.run):
        parser.error("--campaign and --run go together")
    if args.duration < 0:
        parser.error("--duration must be >= 0")
    return args


def parameter_overrides(args: argparse.Namespace) -> list[str]:
    """The ``-p name:=value`` ROS arguments that :func:`parse_args`'s options stand for."""
    overrides = []
    if args.bags_root:
        overrides += ["-p", f"bags_root:={args.bags_root}"]
    if args.storage:
        overrides += ["-p", f"storage:={args.storage}"]
    if args.compression:
        overrides += ["-p", f"compression:={args.compression}"]
    if args.topics:
        overrides += ["-p", "topics:=[" + ",".join(f"'{t}'" for t in args.topics) + "]"]
    return overrides
