"""A subscription taken in batches by a thread of its own, not message by message by the executor.

rclpy's EventsExecutor wakes its thread for every message of every subscription it serves:
for kinematics_node's 250 Hz ``joint_states`` that wake-up (the executor's event, its turn,
the callback's dispatch) cost more than the forward kinematics and the publish together
(docs/architecture.md, "The data path": 0.07-0.1 core of 0.11). :class:`SubscriptionDrain`
creates the subscription on the node, as any other (the graph sees it), but keeps it from the
executors (it is not in the node's list of subscriptions that executors read) and takes every
waiting message every ``period`` s in its own thread, calling the callback for each in order.
The DDS history (``depth``) must hold a period's messages: a message it has dropped is lost as
it would be for a slow executor.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from rclpy.qos import QoSProfile

__all__ = ["SubscriptionDrain"]


class SubscriptionDrain:
    """``callback(msg)`` for every message on ``topic`` (``msg_type``), taken every ``period`` s
    by a thread of its own from a subscription of ``node`` that no executor serves; start with
    :meth:`start`, end with :meth:`close` (before the node is destroyed)."""

    def __init__(self, node: Node, msg_type: Any, topic: str, callback: Callable[[Any], None],
                 period: float, depth: int = 100) -> None:
        if not period > 0:
            raise ValueError(f"period must be > 0 s, not {period!r}")
        self.period = period
        self.msg_type = msg_type
        self.callback = callback
        self.subscription = node.create_subscription(msg_type, topic, callback,
                                                     QoSProfile(depth=depth))
        # kept from the executors, which read the node's list (rclpy has no public way)
        node._subscriptions.remove(self.subscription)
        self._context = node.context
        self._logger = node.get_logger()
        self._closed = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"drain {topic}", daemon=True)
        self.taken = 0  # messages taken so far

    def start(self) -> SubscriptionDrain:
        self._thread.start()
        return self

    def take_all(self) -> int:
        """Take every message waiting now and call the callback for each; how many."""
        n = 0
        sub = self.subscription
        with sub.handle:
            while True:
                taken = sub.handle.take_message(self.msg_type, False)
                if taken is None:
                    break
                n += 1
                self.callback(taken[0])
        self.taken += n
        return n

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            try:
                self.take_all()
            except Exception as exc:
                if self._stop.is_set() or not self._context.ok():
                    return  # shutting down: the context or the subscription is gone
                self._logger.error(f"taking from {self.subscription.topic_name}: {exc!r}")

    def close(self) -> None:
        """Stop the thread (after its current turn), destroy the subscription. Idempotent."""
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        if not self._closed:
            self._closed = True
            self.subscription.destroy()
