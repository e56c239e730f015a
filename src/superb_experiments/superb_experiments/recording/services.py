"""``recorder/start`` and ``recorder/stop``: the recorder's services on a node of their own."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any, Protocol

from rclpy.node import Node

from superb_common import SpinThread, make_executor
from superb_msgs.srv import StartRecording, StopRecording


class RunControl(Protocol):
    """What the services need of the recorder node (``recording.node.Recorder`` meets it): an
    rclpy node (namespace, context, logger, parameters) that starts and stops runs."""

    context: Any

    def get_namespace(self) -> str: ...

    def get_logger(self) -> Any: ...

    def get_parameter(self, name: str) -> Any: ...

    def start(self, campaign: str, run_id: str, metadata_yaml: str,
              reason: str) -> tuple[bool, str, str]:
        """Open a run; (success, message, bag path)."""
        ...

    def request_stop(self, reason: str,
                     on_done: Callable[[tuple[bool, str, str, int]], None] | None = None,
                     max_drain_s: float | None = None) -> None:
        """Stop after the drain; ``on_done`` gets (success, message, bag path, messages)."""
        ...


class RecorderServices:
    """``recorder/start`` and ``recorder/stop`` on their own node, spun in their own thread.

    Each request is handed to the recorder's executor thread with ``post`` (the EventsExecutor's
    ``create_task``, which wakes its ``spin_once``) and the answer awaited here, so a stop can
    answer after the drain without blocking the subscriptions.
    """

    def __init__(self, recorder: RunControl, post: Callable[[Callable[[], None]], Any]) -> None:
        self.recorder = recorder
        self.post = post
        self.node = Node("recorder_services", namespace=recorder.get_namespace(),
                         context=recorder.context)
        self.node.create_service(StartRecording, "recorder/start", self._on_start)
        self.node.create_service(StopRecording, "recorder/stop", self._on_stop)
        executor = make_executor("single", context=recorder.context)
        executor.add_node(self.node)
        self.spinner = SpinThread(executor, "recorder_services")

    def start(self) -> None:
        self.spinner.start()

    def close(self) -> None:
        self.spinner.close()
        self.node.destroy_node()

    def _on_main_thread(self, job: Callable[[Callable[[Any], None]], None],
                        timeout: float) -> Any:
        """Run ``job(done)`` on the recorder's thread; the value passed to ``done``, or None."""
        ready = threading.Event()
        box: list[Any] = []

        def done(value: Any) -> None:
            box.append(value)
            ready.set()

        def run() -> None:
            try:
                job(done)
            except Exception as exc:  # never leave the caller hanging
                done(exc)

        self.post(run)
        if not ready.wait(timeout):
            return None
        return box[0]

    def _on_start(self, req: StartRecording.Request, res: StartRecording.Response
                  ) -> StartRecording.Response:
        rec = self.recorder
        out = self._on_main_thread(lambda done: done(rec.start(
            req.campaign, req.run_id, req.metadata_yaml, "service recorder/start")), 30.0)
        if out is None or isinstance(out, Exception):
            res.success, res.message = False, f"recorder did not start: {out or 'no answer'}"
        else:
            res.success, res.message, res.bag_path = out
        if not res.success:
            rec.get_logger().warn(f"start refused: {res.message}")
        return res

    def _on_stop(self, req: StopRecording.Request, res: StopRecording.Response
                 ) -> StopRecording.Response:
        rec = self.recorder
        timeout = float(rec.get_parameter("stop_drain_timeout").value) + 30.0
        out = self._on_main_thread(lambda done: rec.request_stop(req.reason, done), timeout)
        if out is None or isinstance(out, Exception):
            res.success, res.message = False, f"recorder did not stop: {out or 'no answer'}"
        else:
            res.success, res.message, res.bag_path, res.messages_written = out
        return res
