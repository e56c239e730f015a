"""``live_view``: the rig's topics served live to the Foxglove app over the Foxglove WebSocket
protocol (``foxglove-sdk``'s server, subprotocol ``foxglove.sdk.v1``).

Every configured topic is advertised as a channel named by its fully qualified ROS name, with
message encoding ``cdr`` and its ROS 2 message definition (``ros2msg``) as schema, as a rosbag2
MCAP stores it: the app decodes the live stream as it decodes a recorded bag, and one layout
(docs/foxglove/) serves both. A topic is subscribed (rclpy, ``raw=True``) only while at least
one client is subscribed to its channel, and its serialized messages are forwarded untouched,
stamped with their reception time (DDS, system clock). The 10 kHz load-cell blocks are also
offered reduced for display: ``loadcell/display/min``, ``/max`` and ``/mean``
(geometry_msgs/WrenchStamped: Fx, Fy in force.x, force.y, Mz in torque.z) per window of
``1 / display_rate`` s of samples, stamped with its first sample (:mod:`.reduce`), and
``loadcell/display/status`` (superb_msgs/LoadCellDisplayStatus: the window's tare state) with
each window, so that a layout needs no full-rate topic; the full rate stays in the bag. The
blocks are read in place and the display messages packed (:mod:`.cdr`): no generic
(de)serializer on that path.

Read-only: the server advertises no capability (no clientPublish, services, parameters), so a
client cannot publish, call a service or set a parameter; the server answers such a request with
an error status and nothing reaches the ROS graph. Bound to 127.0.0.1 unless ``address`` says
otherwise (docs/lab-network.md). Every parameter is read-only: what the server is made of at
start-up.

Batches: a callback per message would wake this process and the server's threads once per
message (about 0.2 ms of CPU each on the 2-core machine, 0.05 core for joint_states alone), and
on that machine a wake-up costs about 0.15 ms whatever it does (cold caches: seven empty takes
cost 12 us in a loop, 0.18 ms after a 10 ms sleep). So the subscriptions live on a second node,
``<name>_reader``, that no executor spins: every ``send_period`` s (0.1) one thread of ours
takes what each subscription holds (``take_message``, the executor's own call) and hands it to
the server in one go: one wake-up per batch (an executor's timer costs two: its timer thread,
then the spinning one). The display lags by at most ``send_period``; a subscription holds up to
HISTORY_DEPTH messages between two takes.

Threads: the SDK calls the subscribe/unsubscribe listener from its own thread; the listener
only records who listens and wakes the take thread (``live_view-take``), which owns the ROS side
of it: it makes and destroys the reader's subscriptions and takes from them; it sleeps without
a timeout while nothing is subscribed. The executor spins the node itself (its parameter
services) and nothing else.
"""

from __future__ import annotations

import argparse
import sys
import threading
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import foxglove
from foxglove import Channel, Schema
from foxglove.websocket import ChannelView, Client, ServerListener
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from superb_common import NodeParameters, NodeRunner, Param, ParameterError, parse_node_args
from superb_experiments.live_view.cdr import read_block, span_cdrs
from superb_experiments.live_view.reduce import WrenchReducer
from superb_experiments.live_view.schemas import (
    BLOCK_TYPE,
    STATUS_TYPE,
    WRENCH_TYPE,
    UnknownTypeError,
    ros2msg,
)
from superb_experiments.recording.msgtypes import KNOWN_TYPES, import_msg_type, parse_topic_entry
from superb_experiments.recording.reader import run_typestore

DEFAULT_TOPICS = list(KNOWN_TYPES)
#: streams whose lost message is only a gap in a plot (best effort is cheaper to receive); the
#: load-cell blocks stay reliable: a display window must hold every sample of its span
BEST_EFFORT = ["joint_states", "drive/setpoints", "loadcell/wrench", "end_effector_state"]
BLOCKS_TOPIC = "loadcell/blocks"
DISPLAY_KINDS = ("min", "max", "mean")
#: the display channels (loadcell/display/<kind>) and their types
DISPLAY_TYPES = {**{kind: WRENCH_TYPE for kind in DISPLAY_KINDS}, "status": STATUS_TYPE}
#: messages a subscription holds between two takes (0.5 s of drive/setpoints at 1 kHz)
HISTORY_DEPTH = 500
#: s the take thread may take to finish when the node closes
JOIN_TIMEOUT = 5.0


def parameter_table() -> dict[str, Param]:
    """The live view's parameters, all read-only (docs/operating.md, docs/lab-network.md)."""
    return {
        "address": Param("127.0.0.1", "address the WebSocket server binds to: 127.0.0.1 = this "
                         "machine only; the rig PC's lab address (or 0.0.0.0) lets the lab "
                         "network connect (docs/lab-network.md)", read_only=True),
        "port": Param(8765, "TCP port of the WebSocket server (0: any free port, logged)",
                      (0, 65535), read_only=True),
        "topics": Param(DEFAULT_TOPICS, "topics offered to clients: name or name:pkg/msg/Type",
                        read_only=True),
        "best_effort": Param(BEST_EFFORT, "topics subscribed best effort (cheaper; a message "
                             "lost is a gap in a plot); the others reliable", read_only=True),
        "display_rate": Param(50.0, "Hz, windows of the reduced load-cell stream "
                              "(loadcell/display/min|max|mean|status)", (1.0, 1000.0),
                              read_only=True),
        "message_backlog": Param(1024, "messages queued per client; a slow client loses the "
                                 "oldest, the rig never waits for it", (16, 1000000),
                                 read_only=True),
        "send_period": Param(0.1, "s between two takes of what the subscriptions received, "
                             "sent to the clients in one batch (the display lags by at most "
                             "this; each take wakes the process: shorter costs more CPU)",
                             (0.001, 1.0), read_only=True),
    }


class ServeError(RuntimeError):
    """The WebSocket server could not start (address not local, port taken)."""


@dataclass
class Source:
    """One ROS topic the live view may subscribe to: forwarded as is on ``channel`` (None: only
    reduced for display) and/or reduced (the load-cell blocks)."""

    name: str
    msgtype: str
    channel: Channel | None
    sub: Any = None
    forward: bool = False
    reduce: bool = False


@dataclass
class Listeners:
    """Who listens to which channel (channel id -> client ids); written by the SDK's thread."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    by_channel: dict[int, set[int]] = field(default_factory=dict)

    def change(self, channel_id: int, client_id: int, listening: bool) -> None:
        with self.lock:
            clients = self.by_channel.setdefault(channel_id, set())
            if listening:
                clients.add(client_id)
            else:
                clients.discard(client_id)

    def wanted(self) -> set[int]:
        with self.lock:
            return {cid for cid, clients in self.by_channel.items() if clients}


class _Listener(ServerListener):
    """The SDK's callbacks: record the (un)subscription, schedule the ROS side."""

    def __init__(self, listeners: Listeners, changed: Callable[[], None]) -> None:
        self.listeners = listeners
        self.changed = changed

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.listeners.change(channel.id, client.id, True)
        self.changed()

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        self.listeners.change(channel.id, client.id, False)
        self.changed()


class LiveView(Node):
    """The channels and their subscriptions; :meth:`serve` starts the WebSocket server."""

    def __init__(self) -> None:
        super().__init__("live_view")
        self.params = NodeParameters(self)
        values = self.params.declare_all(parameter_table())
        self.typestore: Any = run_typestore()
        self.fg = foxglove.Context()  # ours only: the server is the channels' one sink
        self.sources: dict[str, Source] = {}
        for entry in values["topics"]:
            try:
                name, msgtype = parse_topic_entry(entry)
            except ValueError as exc:
                raise ParameterError(f"topics: {exc}") from exc
            if msgtype is None:
                raise ParameterError(f"topics: the type of {name!r} is not known: give it as "
                                     f"'{name}:pkg/msg/Type'")
            fq = self.resolve_topic_name(name)
            self.sources[fq] = Source(fq, msgtype, self._channel(fq, msgtype))
        self.blocks_name = self.resolve_topic_name(BLOCKS_TOPIC)
        if self.blocks_name not in self.sources:
            self.sources[self.blocks_name] = Source(self.blocks_name, BLOCK_TYPE, None)
        self.display = {kind: self._channel(self.resolve_topic_name(f"loadcell/display/{kind}"),
                                            msgtype) for kind, msgtype in DISPLAY_TYPES.items()}
        self.best_effort = {self.resolve_topic_name(t.lstrip("/"))
                            for t in values["best_effort"] if t.strip()}
        self.display_rate = float(values["display_rate"])
        self.reducer = WrenchReducer(self.display_rate)
        self.listeners = Listeners()
        # the subscriptions' node: never spun, its messages are taken by the take thread
        self.reader = Node(f"{self.get_name()}_reader", namespace=self.get_namespace(),
                           context=self.context, start_parameter_services=False,
                           enable_rosout=False)
        self.send_period = float(values["send_period"])
        self._changed = threading.Event()  # who listens changed, or the node closes
        self._closing = False
        self._worker = threading.Thread(target=self._run, name="live_view-take", daemon=True)
        self.server: Any = None
        self.forwarded = 0  # messages forwarded as is, since start
        self.spans = 0  # display windows published, since start

    def _channel(self, topic: str, msgtype: str) -> Channel:
        schema = Schema(name=msgtype, encoding="ros2msg",
                        data=ros2msg(self.typestore, msgtype).encode())
        return Channel(topic, schema=schema, message_encoding="cdr", context=self.fg)

    # --- the server ------------------------------------------------------------------------------
    def serve(self) -> int:
        """Start the WebSocket server and the take thread. Returns the port it listens on
        (ServeError: it could not start)."""
        address = str(self.params.value("address"))
        port = int(self.params.value("port"))
        listener = _Listener(self.listeners, self._changed.set)
        try:
            self.server = foxglove.start_server(
                name="superb live_view", host=address, port=port, capabilities=[],
                server_listener=listener, context=self.fg,
                message_backlog_size=int(self.params.value("message_backlog")))
        except Exception as exc:  # the SDK raises its own error types (bind, address)
            raise ServeError(f"cannot serve on {address}:{port}: {exc}") from exc
        bound = int(self.server.port)
        self._worker.start()
        self.get_logger().info(
            f"serving {len(self._forwarded_names())} topics and "
            "loadcell/display/min|max|mean|status "
            f"({self.display_rate:g} Hz) on "
            f"ws://{address}:{bound} (Foxglove WebSocket, read-only); subscribing to a topic "
            "only while a client listens")
        return bound

    def _forwarded_names(self) -> set[str]:
        return {s.name for s in self.sources.values() if s.channel is not None}

    def close(self) -> None:
        """Stop the server (clients are disconnected) and the take thread, drop the
        subscriptions."""
        if self.server is not None:
            self.server.stop()
            self.server = None
        self._closing = True
        self._changed.set()
        if self._worker.is_alive():
            self._worker.join(JOIN_TIMEOUT)
        for src in self.sources.values():
            if src.sub is not None:
                self.reader.destroy_subscription(src.sub)
                src.sub = None
        self.reader.destroy_node()

    # --- the take thread: subscriptions while someone listens, batches ---------------------------
    def _run(self) -> None:
        """Every ``send_period`` s while subscribed (at once when who listens changed): the
        subscriptions brought up to date, then what they hold taken and sent. An error is
        logged, not fatal: the graph does not depend on the live view."""
        subscribed = False
        while True:
            self._changed.wait(self.send_period if subscribed else None)
            if self._closing:
                return
            try:
                if self._changed.is_set():
                    self._changed.clear()
                    self._reconcile()
                self._take()
            except Exception:  # logged; the next batch tries again
                self.get_logger().error(f"live view batch failed:\n{traceback.format_exc()}",
                                        throttle_duration_sec=10.0)
            subscribed = any(src.sub is not None for src in self.sources.values())

    def _reconcile(self) -> None:
        """Subscribe to the topics someone listens to, unsubscribe from the others."""
        wanted = self.listeners.wanted()
        display = any(ch.id() in wanted for ch in self.display.values())
        for src in self.sources.values():
            forward = src.channel is not None and src.channel.id() in wanted
            reduce = display and src.name == self.blocks_name
            if reduce and not src.reduce:
                self.reducer = WrenchReducer(self.display_rate)  # no window across a pause
            src.forward, src.reduce = forward, reduce
            if (forward or reduce) and src.sub is None:
                src.sub = self.reader.create_subscription(
                    import_msg_type(src.msgtype), src.name, _never_called, self._qos(src.name),
                    raw=True)
                self.get_logger().info(f"a client listens: subscribed to {src.name}")
            elif not (forward or reduce) and src.sub is not None:
                self.reader.destroy_subscription(src.sub)
                src.sub = None
                self.get_logger().info(f"no client listens: unsubscribed from {src.name}")

    def _qos(self, topic: str) -> QoSProfile:
        """Best effort for the ``best_effort`` topics or when a publisher is, else reliable;
        latched when every publisher is (experiment/metadata): a client then gets the last
        message at once."""
        offered = [i.qos_profile for i in self.reader.get_publishers_info_by_topic(topic)]
        best_effort = topic in self.best_effort or any(
            q.reliability == ReliabilityPolicy.BEST_EFFORT for q in offered)
        latched = bool(offered) and all(
            q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
        return QoSProfile(
            depth=HISTORY_DEPTH, history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.BEST_EFFORT if best_effort
            else ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
            else DurabilityPolicy.VOLATILE)

    def _take(self) -> None:
        """Everything the subscriptions hold, to the server, oldest first per topic."""
        for src in self.sources.values():
            sub = src.sub
            if sub is None:
                continue
            for _ in range(HISTORY_DEPTH):
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, True)
                if taken is None:
                    break
                data, info = taken
                self._on_message(src, data, int(info["received_timestamp"]))

    def _on_message(self, src: Source, data: bytes, received_ns: int) -> None:
        if src.forward and src.channel is not None:
            src.channel.log(data, log_time=received_ns)
            self.forwarded += 1
        if src.reduce:
            self._reduce(data, received_ns)

    def _reduce(self, data: bytes, now: int) -> None:
        try:
            block = read_block(data)
            spans = self.reducer.add(block.first_index, block.stamp_ns, block.sample_rate,
                                     block.values, block.tared)
        except ValueError as exc:  # (CdrError too) a block not displayed, not a stop
            self.get_logger().warning(f"a load-cell block not displayed: {exc}",
                                      throttle_duration_sec=10.0)
            return
        for span in spans:
            for kind, cdr in span_cdrs(span, block.frame_id).items():
                self.display[kind].log(cdr, log_time=now)
            self.spans += 1


def _never_called(_data: bytes) -> None:
    """The reader's subscriptions are taken from, not spun: their callback never runs."""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="live_view",
        description="Serve the rig's topics to the Foxglove app over the Foxglove WebSocket "
        "protocol (read-only; a topic is subscribed only while a client listens), plus the "
        "load cells reduced for display (loadcell/display/min|max|mean, and status: the "
        "tare state). ROS parameters: "
        "address (default 127.0.0.1), port (8765), topics, display_rate (50 Hz), "
        "message_backlog, send_period (0.1 s), best_effort (pass them as --ros-args -p "
        "name:=value). See docs/operating.md.")
    argv_full, _ = parse_node_args(parser, argv)
    with NodeRunner(argv_full) as runner:
        try:
            node = runner.add(LiveView())
            runner.at_stop(node.close)
            node.serve()
        except (ParameterError, ParameterException, UnknownTypeError, ServeError) as exc:
            print(f"live_view: refused to start: {exc}", file=sys.stderr)
            return 2
        runner.spin()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
