"""loadcell_node's ``loadcell/tare`` service and the motion check it relies on.

A tare is refused unless the node is active, the DAQ link is up and ``drive/state`` is fresh
(younger than ``drive_state_timeout`` s); it is taken with the rig counted as moving when a
joint's velocity exceeds ``motion_velocity`` rad/s (the pipeline's tare then reports it).
:class:`TareService` is a mixin of :class:`superb_drivers.loadcell_node.node.LoadCellNode`.
"""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING, Any

from superb_drivers.loadcell.pipeline import LoadCellPipeline
from superb_msgs.msg import DriveState
from superb_msgs.srv import Tare

__all__ = ["TareService"]


class TareService:
    """The tare service callbacks of loadcell_node (mixed into the node class)."""

    pipeline: LoadCellPipeline | None
    tare_duration: float  # s, when the request gives none
    motion_timeout: float  # s, drive/state older than this: the check is blind
    motion_velocity: float  # rad/s, above this the rig counts as moving
    _lock: threading.Lock
    _link_up: bool
    _last_motion: tuple[float, float] | None  # (monotonic s, max |velocity| rad/s)
    _last_tare_message: str

    if TYPE_CHECKING:  # provided by the node (ManagedDriver, rclpy Node), not defined here
        def refusal(self) -> str | None: ...
        def get_logger(self) -> Any: ...

    def _on_drive_state(self, msg: DriveState) -> None:
        v = max((abs(a.velocity) for a in msg.axes), default=0.0)
        self._last_motion = (time.monotonic(), v)

    def _motion_refusal(self) -> tuple[str, str]:
        """(why the motion check refuses a tare outright, why the rig counts as moving): the
        first when drive/state is missing or older than drive_state_timeout (the check cannot
        see the rig, which is not the same as "not moving"), the second when it shows motion."""
        if self._last_motion is None:
            return ("refused: no drive/state received: the motion check cannot see whether the "
                    "rig moves (is drive_node running?)", "")
        t, v = self._last_motion
        age = time.monotonic() - t
        if age > self.motion_timeout:
            return (f"refused: drive/state is stale ({age:.2f} s old, drive_state_timeout "
                    f"{self.motion_timeout:g} s): the motion check cannot see whether the rig "
                    "moves", "")
        if v > self.motion_velocity:
            return "", f"joint velocity {v:.3f} rad/s > {self.motion_velocity} rad/s"
        return "", ""

    def _on_tare(self, request: Tare.Request, response: Tare.Response) -> Tare.Response:
        duration = request.duration if request.duration > 0.0 else self.tare_duration
        pipeline = self.pipeline
        blind, why = self._motion_refusal()
        refusal = ("refused: the DAQ link is down" if not self._link_up else blind)
        refusal = self.refusal() or refusal
        if refusal or pipeline is None:
            refusal = refusal or "refused: not configured"
            response.success = False
            response.message = refusal
            response.offsets = ([float(v) for v in pipeline.tare.offsets]
                                if pipeline is not None else [])
            response.samples_used = 0
            self._last_tare_message = refusal
            self.get_logger().warning(f"tare {refusal}")
            return response
        with self._lock:
            r = pipeline.tare.tare(duration, moving=bool(why), why_moving=why)
        response.success = r.success
        response.message = r.message
        response.offsets = [float(v) for v in r.offsets]
        response.samples_used = int(r.samples_used)
        self._last_tare_message = r.message
        if r.success:
            self.get_logger().info(f"tare: {r.message}")
        else:
            self.get_logger().warning(f"tare: {r.message}")
        return response
