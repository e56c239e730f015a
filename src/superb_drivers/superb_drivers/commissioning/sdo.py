"""SDO access of the commissioning checks: one transfer, retried once after a lost frame, and
every failure (abort, no answer, object not in the EDS) raised as :class:`SdoFailure` naming
the node and the object.
"""

from __future__ import annotations

import contextlib
import queue
import struct
import time
from collections.abc import Callable
from typing import TypeVar

import canopen

__all__ = ["SdoFailure", "object_name", "sdo_read", "sdo_read_u32", "sdo_write"]

T = TypeVar("T")


class SdoFailure(RuntimeError):
    """An SDO transfer that failed (abort, no answer, object not in the EDS), with its cause."""


def _drain(node: canopen.RemoteNode) -> None:
    """Drop SDO responses that came late, so that a retry reads its own."""
    time.sleep(0.05)
    with contextlib.suppress(queue.Empty):
        while True:
            node.sdo.responses.get_nowait()


def _transfer(what: str, node: canopen.RemoteNode, fn: Callable[[], T]) -> T:
    """Run one SDO transfer, once more after a lost frame; SdoFailure names the object."""
    try:
        try:
            return fn()
        except canopen.SdoCommunicationError:
            _drain(node)
            return fn()
    except canopen.SdoAbortedError as exc:
        raise SdoFailure(f"node {node.id}: SDO {what} aborted: {exc}") from exc
    except canopen.SdoCommunicationError as exc:
        raise SdoFailure(f"node {node.id}: no SDO response to {what} ({exc})") from exc
    except KeyError as exc:
        raise SdoFailure(f"node {node.id}: {what} is not in the EDS") from exc


def object_name(index: int, sub: int | None) -> str:
    """An object's name in a message: ``0xIIII`` or ``0xIIII:s``."""
    return f"0x{index:04X}" + ("" if sub is None else f":{sub}")


def sdo_read(node: canopen.RemoteNode, index: int, sub: int | None = None) -> int | float:
    """Read a number through the EDS's data type."""
    def fn() -> int | float:
        value = (node.sdo[index] if sub is None else node.sdo[index][sub]).raw
        if not isinstance(value, int | float):
            raise SdoFailure(f"node {node.id}: {object_name(index, sub)} is not a number "
                             f"({value!r})")
        return value
    return _transfer(f"read {object_name(index, sub)}", node, fn)


def sdo_write(node: canopen.RemoteNode, index: int, sub: int | None, value: int | float) -> None:
    """Write a number through the EDS's data type."""
    def fn() -> None:
        (node.sdo[index] if sub is None else node.sdo[index][sub]).raw = value
    _transfer(f"write {object_name(index, sub)} = {value}", node, fn)


def sdo_read_u32(node: canopen.RemoteNode, index: int, sub: int = 0) -> int:
    """Read an UNSIGNED32 without the EDS (for the objects that check the EDS itself)."""
    def fn() -> int:
        data = node.sdo.upload(index, sub)
        return int(struct.unpack("<I", data[:4].ljust(4, b"\0"))[0])
    return _transfer(f"read {object_name(index, sub)}", node, fn)
