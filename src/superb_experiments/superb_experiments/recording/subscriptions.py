"""The recorder's raw subscriptions: which configured topics are subscribed, with which QoS.

A topic is subscribed once its type is known (configured, or seen on the graph); reliability
and durability follow its publishers: reliable unless a publisher is best effort (re-subscribed
when one appears), transient-local when every publisher is latched (docs/recording.md).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos
from rosbags.typesys.store import Typestore

from superb_experiments.recording.drain import message_has_header
from superb_experiments.recording.msgtypes import import_msg_type, to_bag_qos

__all__ = ["RawSubscriptions"]

#: (fully qualified topic, message type, serialized CDR bytes) of every message received
OnMessage = Callable[[str, str, bytes], None]


class RawSubscriptions:
    """Raw (``raw=True``, never deserialized) subscriptions of ``node`` to ``topics``
    ((name, type or None) pairs), each with a KEEP_LAST queue of ``queue_depth`` messages,
    delivering to ``on_message``. Call :meth:`discover` periodically (every second)."""

    def __init__(self, node: Node, topics: Iterable[tuple[str, str | None]], queue_depth: int,
                 typestore: Typestore, on_message: OnMessage) -> None:
        self.node = node
        self.queue_depth = queue_depth
        self.typestore = typestore
        self.on_message = on_message
        self.pending: dict[str, str | None] = dict(topics)  # name -> type, not yet subscribed
        self.subs: dict[str, Any] = {}
        self.types: dict[str, str] = {}  # name -> type, subscribed
        self.reliability: dict[str, ReliabilityPolicy] = {}
        self.has_header: dict[str, bool] = {}  # by fully qualified topic
        self._ticks = 0

    def fq(self, name: str) -> str:
        """The fully qualified topic name (the node's namespace applied)."""
        return self.node.resolve_topic_name(name)

    def publisher_qos(self, name: str) -> list[QoSProfile]:
        """The QoS its publishers offer on topic ``name`` now."""
        return [i.qos_profile for i in self.node.get_publishers_info_by_topic(self.fq(name))]

    def offered(self, name: str) -> list[Qos]:
        """:meth:`publisher_qos` as the bag stores it (offered_qos_profiles)."""
        return [to_bag_qos(q) for q in self.publisher_qos(name)]

    def discover(self) -> None:
        """Subscribe to the pending topics whose type is known now; every third call, re-subscribe
        best effort where a best-effort publisher appeared."""
        graph_types: dict[str, list[str]] | None = None
        for name, configured in list(self.pending.items()):
            msgtype = configured
            if msgtype is None:
                if graph_types is None:
                    graph_types = dict(self.node.get_topic_names_and_types())
                found = graph_types.get(self.fq(name))
                if not found:
                    continue
                msgtype = found[0]
            self._subscribe(name, msgtype)
            del self.pending[name]
        self._ticks += 1
        if self._ticks % 3:
            return  # the reliability check below every third call is enough
        for name in list(self.subs):
            offered = self.publisher_qos(name)
            if (
                self.reliability[name] == ReliabilityPolicy.RELIABLE
                and any(q.reliability == ReliabilityPolicy.BEST_EFFORT for q in offered)
            ):
                self.node.get_logger().warn(f"{name}: a publisher is best-effort; resubscribing "
                                            f"so")
                self.node.destroy_subscription(self.subs.pop(name))
                self._subscribe(name, self.types[name], ReliabilityPolicy.BEST_EFFORT)

    def _subscribe(self, name: str, msgtype: str,
                   reliability: ReliabilityPolicy | None = None) -> None:
        try:
            msg_class = import_msg_type(msgtype)
        except (ImportError, AttributeError, ValueError) as exc:
            self.node.get_logger().error(f"cannot record {name}: type {msgtype} not importable: "
                                         f"{exc}")
            return
        offered = self.publisher_qos(name)
        if reliability is None:
            best_effort = any(q.reliability == ReliabilityPolicy.BEST_EFFORT for q in offered)
            reliability = ReliabilityPolicy.BEST_EFFORT if best_effort else \
                ReliabilityPolicy.RELIABLE
        latched = bool(offered) and all(
            q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered
        )
        qos = QoSProfile(
            depth=self.queue_depth,
            history=HistoryPolicy.KEEP_LAST,
            reliability=reliability,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        topic = self.fq(name)
        self.has_header[topic] = message_has_header(self.typestore, msgtype)

        def on_raw(data: bytes, t: str = topic, m: str = msgtype) -> None:
            self.on_message(t, m, data)

        self.subs[name] = self.node.create_subscription(msg_class, name, on_raw, qos, raw=True)
        self.types[name] = msgtype
        self.reliability[name] = reliability
