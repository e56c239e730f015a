"""Replay a run bag: ``replay BAG [--rate R] [--clock] [--topics T ...]``.

Publishes every message of the bag, serialized as recorded (no deserialization), on its topic
with the bag's timing scaled by ``--rate``, with the QoS its publishers offered when it was
recorded (latched topics stay latched). ``--clock`` also publishes ``/clock``
(rosgraph_msgs/Clock) at the bag's time, for nodes run with ``use_sim_time``. Shows progress and
exits at the end of the bag.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from builtin_interfaces.msg import Time
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from rosbags.interfaces import Connection, ConnectionExtRosbag2, QosDurability, QosReliability
from rosgraph_msgs.msg import Clock

from superb_common import NodeRunner
from superb_experiments.recording.msgtypes import import_msg_type
from superb_experiments.recording.reader import BagError, RunReader, open_run

CLOCK_PERIOD = 0.01  # s of wall time between /clock messages while waiting


def replay_qos(conn: Connection) -> QoSProfile:
    """The QoS to publish ``conn`` with: as offered when recorded, deep enough not to drop."""
    offered = conn.ext.offered_qos_profiles if isinstance(conn.ext, ConnectionExtRosbag2) else []
    reliable = not offered or all(q.reliability != QosReliability.BEST_EFFORT for q in offered)
    latched = bool(offered) and all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(
        depth=max([1000] + [q.depth for q in offered]) if not latched else 10,
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


class Replayer(Node):
    """Publishers for a bag's topics (and /clock)."""

    def __init__(self, run: RunReader, topics: Sequence[str] | None, clock: bool) -> None:
        super().__init__("replay")
        wanted = None if not topics else {t if t.startswith("/") else "/" + t for t in topics}
        self.connections = [c for c in run.connections if wanted is None or c.topic in wanted]
        if wanted is not None and (missing := wanted - {c.topic for c in self.connections}):
            raise BagError(f"{run.path}: missing topic(s) {sorted(missing)}")
        self.pubs: dict[int, Any] = {}
        by_topic: dict[str, Any] = {}
        self.latched: set[str] = set()
        for conn in self.connections:
            if conn.topic not in by_topic:
                qos = replay_qos(conn)
                by_topic[conn.topic] = self.create_publisher(
                    import_msg_type(conn.msgtype), conn.topic, qos
                )
                if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL:
                    self.latched.add(conn.topic)
            self.pubs[conn.id] = by_topic[conn.topic]
        self.topic_pubs = by_topic
        self.clock_pub = self.create_publisher(Clock, "/clock", 10) if clock else None

    def publish_clock(self, t_ns: int) -> None:
        if self.clock_pub is not None:
            self.clock_pub.publish(Clock(clock=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)))

    def wait_for_subscribers(self, timeout: float) -> list[str]:
        """Wait (bounded) until every topic has a subscriber; returns the topics without one.

        Latched (transient-local) topics are not waited for: late subscribers get them anyway.
        With ``--clock``, ``/clock`` is waited for too.
        """
        deadline = time.monotonic() + timeout
        while True:
            pubs = dict(self.topic_pubs)
            if self.clock_pub is not None:
                pubs["/clock"] = self.clock_pub
            lonely = [t for t, p in pubs.items()
                      if p.get_subscription_count() == 0 and t not in self.latched]
            if not lonely or time.monotonic() >= deadline:
                return lonely
            time.sleep(0.05)

    def play(self, run: RunReader, rate: float, progress: bool,
             stop: Callable[[], bool] = lambda: False) -> int:
        """Publish the bag in real time / ``rate`` until its end or ``stop()``; returns the
        number of messages published."""
        t_first = run.start_time
        duration = max(0, run.end_time - run.start_time) / 1e9
        wall0: float | None = None
        count = 0
        next_report = 0.0
        last_clock = -1.0
        for conn, t_ns, raw in run.messages(self.connections):
            if stop():
                break
            if wall0 is None:  # the clock starts with the first message in hand, not before
                # opening the bag's segments: a slow open does not compress the first part
                wall0 = time.monotonic() - (t_ns - t_first) / 1e9 / rate
                next_report = wall0 + 1.0
            target = wall0 + (t_ns - t_first) / 1e9 / rate
            while (now := time.monotonic()) < target and not stop():
                if self.clock_pub is not None:
                    bag_now = t_first + int((now - wall0) * rate * 1e9)
                    self.publish_clock(min(bag_now, t_ns))
                    last_clock = now
                time.sleep(min(target - now, CLOCK_PERIOD))
            if self.clock_pub is not None and time.monotonic() - last_clock >= CLOCK_PERIOD:
                self.publish_clock(t_ns)
                last_clock = time.monotonic()
            self.pubs[conn.id].publish(bytes(raw))
            count += 1
            if progress and time.monotonic() >= next_report:
                next_report += 1.0
                print(f"replay {(t_ns - t_first) / 1e9:7.1f} / {duration:.1f} s  {count} msgs",
                      file=sys.stderr, flush=True)
        for pub in self.topic_pubs.values():
            pub.wait_for_all_acked(Duration(seconds=2))
        return count


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog="replay", description="Publish a recorded run bag back on its topics (raw bytes, "
        "original timing). See docs/recording.md.")
    parser.add_argument("bag", type=Path, help="run folder bags/<campaign>/<run_id>")
    parser.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1.0)")
    parser.add_argument("--clock", action="store_true", help="also publish /clock (sim time)")
    parser.add_argument("--topics", nargs="+", help="replay only these topics")
    parser.add_argument("--wait-subscribers", type=float, default=0.0, metavar="S",
                        help="wait up to S s for a subscriber on every topic before starting")
    parser.add_argument("--quiet", action="store_true", help="no progress display")
    args = parser.parse_args(remove_ros_args(argv)[1:])
    if not args.rate > 0:
        parser.error("--rate must be > 0")
    try:
        run = open_run(args.bag)
    except BagError as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 1
    try:
        with NodeRunner(argv) as runner:
            node = runner.add(Replayer(run, args.topics, args.clock))
            if args.wait_subscribers > 0:
                lonely = node.wait_for_subscribers(args.wait_subscribers)
                if lonely:
                    node.get_logger().warn(f"no subscriber on {lonely}; replaying anyway")
            count = node.play(run, args.rate, not args.quiet, stop=runner.stop.is_set)
            if runner.stop.is_set():
                return 130
            node.get_logger().info(f"replayed {count} messages from {args.bag}")
            return 0
        return 130  # (KeyboardInterrupt: a second Ctrl-C)
    except BagError as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 1
    finally:
        run.close()


if __name__ == "__main__":
    sys.exit(main())
