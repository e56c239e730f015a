"""What drive_node and its cyclic process say to each other (no ROS): picklable records.

The channel is a ``multiprocessing.connection.Connection`` over a socket pair (length-prefixed
pickles). drive_node sends :class:`Request`; the cyclic process answers each with a
:class:`Reply` and, on its own, sends a :class:`Report` every ``report_period`` (the batches of
feedback and setpoints since the last one, the state, the running profile) and :class:`Event`
(a safety stop's message, as ``DriveMaster(on_event=)``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from superb_drivers.drive.config import MasterConfig
from superb_drivers.drive.state import FeedbackSample, Snapshot

STATS_TAIL = 1000  # cycles of SYNC statistics in a report
STATS_EVERY_S = 1.0


@dataclass(frozen=True)
class BusSpec:
    """How the cyclic process opens its bus (``drive.bus.make_bus`` arguments)."""

    interface: str
    channel: str
    bitrate: int = 1_000_000
    rx_depth: int | None = None
    connect_timeout: float = 5.0


@dataclass(frozen=True)
class Start:
    """The first message: what the process builds its master from."""

    config: MasterConfig
    bus: BusSpec
    report_period: float = 0.005


@dataclass(frozen=True)
class Request:
    """Call ``DriveMaster.<method>(*args)`` (or one of the process' own methods)."""

    id: int
    method: str
    args: tuple[Any, ...] = ()


@dataclass(frozen=True)
class Reply:
    """The answer to request ``id``: ``value``, or ``error`` (the exception raised)."""

    id: int
    value: Any = None
    error: BaseException | None = None
    snapshot: Snapshot | None = None  # the state right after the request


@dataclass(frozen=True)
class RunStatus:
    """A profile run as the action reports it (``profile.ProfileRun``'s public fields)."""

    run_id: int
    progress: float
    tracking_error: float
    max_tracking_error: float
    samples_sent: int
    done: bool
    success: bool
    message: str
    errors: tuple[float, ...] = ()  # rad, every cycle's: only in the report that says done


@dataclass
class Report:
    """What happened since the last report."""

    snapshot: Snapshot | None
    feedback: list[FeedbackSample] = field(default_factory=list)
    setpoints: list[tuple[float, list[float], list[float]]] = field(default_factory=list)
    record: list[tuple[float, ...]] = field(default_factory=list)
    runs: list[RunStatus] = field(default_factory=list)
    configured: bool = False
    active: bool = False
    realtime: str = ""  # make_realtime's summary
    #: about once a second: the last STATS_TAIL SYNC periods and lateness (s), for the node's
    #: diagnostics without a request (a request waited on a starved reader held up drive/state)
    periods: list[float] | None = None
    lateness: list[float] | None = None


@dataclass(frozen=True)
class Event:
    """A message of the master's supervision (a safety stop and its reason), with the state when
    it was said (what the node's reaction reads: the report before it may not show it yet)."""

    message: str
    snapshot: Snapshot | None = None
