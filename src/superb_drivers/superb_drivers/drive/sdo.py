"""SDO access of the drive master: one transfer at a time, one retry, errors as DriveError.

The master's threads (start-up, the ROS services' commands, the quick-stop worker) share one
:class:`SdoAccess`, which serialises them: canopen's SDO client handles one transfer per node,
and the drives' SDO servers answer one request at a time.
"""

from __future__ import annotations

import contextlib
import queue
import threading
import time
from collections.abc import Iterator

import canopen

from superb_drivers.drive.state import DriveError


def _drain(node: canopen.RemoteNode) -> None:
    """Drop SDO responses that arrived late (after a timeout), so a retry reads its own."""
    time.sleep(0.05)
    with contextlib.suppress(queue.Empty):
        while True:
            node.sdo.responses.get_nowait()


class SdoAccess:
    """Serialised SDO reads and writes (``lock`` is held across each one, retry included)."""

    def __init__(self) -> None:
        self.lock = threading.RLock()

    def write(self, node: canopen.RemoteNode, index: int, sub: int | None,
              value: int | float) -> None:
        with self.lock:
            try:
                var = node.sdo[index] if sub is None else node.sdo[index][sub]
                try:
                    var.raw = value
                except canopen.SdoCommunicationError:
                    _drain(node)
                    var.raw = value  # one retry: a lost frame is not yet a dead drive
            except canopen.SdoAbortedError as exc:
                raise DriveError(f"node {node.id}: SDO write 0x{index:04X}"
                                 f"{'' if sub is None else f':{sub}'} aborted: {exc}") from exc
            except canopen.SdoCommunicationError as exc:
                raise DriveError(f"node {node.id}: no SDO response ({exc})") from exc

    def read(self, node: canopen.RemoteNode, index: int, sub: int | None = None) -> int | float:
        with self.lock:
            try:
                var = node.sdo[index] if sub is None else node.sdo[index][sub]
                try:
                    return var.raw
                except canopen.SdoCommunicationError:
                    _drain(node)
                    return var.raw  # one retry
            except canopen.SdoAbortedError as exc:
                raise DriveError(f"node {node.id}: SDO read 0x{index:04X} aborted: {exc}") \
                    from exc
            except canopen.SdoCommunicationError as exc:
                raise DriveError(f"node {node.id}: no SDO response ({exc})") from exc

    @contextlib.contextmanager
    def pdo_mapping(self, node: canopen.RemoteNode) -> Iterator[None]:
        """Hold the lock while canopen's PDO API writes a mapping; its errors as DriveError."""
        with self.lock:
            try:
                yield
            except canopen.SdoAbortedError as exc:
                raise DriveError(f"node {node.id}: PDO mapping refused: {exc}") from exc
            except canopen.SdoCommunicationError as exc:
                raise DriveError(f"node {node.id}: no SDO response ({exc})") from exc
