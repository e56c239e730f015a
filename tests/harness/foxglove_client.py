"""A client of the Foxglove WebSocket protocol (subprotocol ``foxglove.sdk.v1``), as the
Foxglove app speaks it, for the live view's tests and its benchmark: the server's info and
advertised channels, subscriptions, message data decoded with the Foxglove MCAP ROS 2 decoder
(``mcap_ros2``) from each channel's advertised schema, client advertisements; and the topics the
shipped layout (docs/foxglove/superb_live.json) reads.

Blocking (``websockets.sync``); every receive is bounded by a timeout.
"""

from __future__ import annotations

import itertools
import json
import re
import struct
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 0x01  # binary opcode: subscription id u32, log time u64, payload


@dataclass
class Received:
    """One message: its channel's topic, the server's log time and the decoded message."""

    topic: str
    log_time_ns: int
    msg: Any
    data: bytes


@dataclass
class FoxgloveClient:
    """One connection; :meth:`connect` reads the server info and the first advertisements."""

    url: str
    ws: Any = None
    server_info: dict[str, Any] = field(default_factory=dict)
    channels: dict[str, dict[str, Any]] = field(default_factory=dict)  # by topic
    statuses: list[dict[str, Any]] = field(default_factory=list)
    received: list[Received] = field(default_factory=list)
    #: False: messages are only counted (``counts``), not decoded nor kept
    keep: bool = True
    counts: dict[str, int] = field(default_factory=dict)  # messages received, by topic
    _subs: dict[int, str] = field(default_factory=dict)  # subscription id -> topic
    _decoders: dict[str, Callable[[bytes], Any]] = field(default_factory=dict)
    _ids: Any = field(default_factory=lambda: itertools.count(1))

    def connect(self, timeout: float = 10.0) -> FoxgloveClient:
        from websockets.sync.client import connect

        # (entered here, closed by close(): one connection for the client's life)
        self.ws = connect(self.url, subprotocols=[SUBPROTOCOL], open_timeout=timeout,
                          max_size=None, max_queue=1024).__enter__()
        first = json.loads(self.ws.recv(timeout=timeout))
        assert first["op"] == "serverInfo", first
        self.server_info = first
        return self

    def __enter__(self) -> FoxgloveClient:
        return self if self.ws is not None else self.connect()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self.ws is not None:
            self.ws.close()
            self.ws = None

    # --- receiving -------------------------------------------------------------------------------
    def poll(self, timeout: float) -> bool:
        """Handle what arrives within ``timeout`` s (at least one frame if any); False: none."""
        try:
            frame = self.ws.recv(timeout=timeout)
        except TimeoutError:
            return False
        if isinstance(frame, bytes):
            self._data(frame)
        else:
            self._control(json.loads(frame))
        return True

    def drain(self) -> int:
        """Handle every frame already received (none waited for); how many."""
        n = 0
        while self.poll(0.0):
            n += 1
        return n

    def pump(self, condition: Callable[[], Any], timeout: float, what: str) -> Any:
        """Handle frames until ``condition()`` holds (AssertionError after ``timeout`` s)."""
        deadline = time.monotonic() + timeout
        while not (value := condition()):
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
            self.poll(min(0.2, remaining))
        return value

    def _control(self, msg: dict[str, Any]) -> None:
        if msg["op"] == "advertise":
            for ch in msg["channels"]:
                self.channels[ch["topic"]] = ch
        elif msg["op"] == "unadvertise":
            gone = set(msg["channelIds"])
            self.channels = {t: c for t, c in self.channels.items() if c["id"] not in gone}
        elif msg["op"] == "status":
            self.statuses.append(msg)

    def _data(self, frame: bytes) -> None:
        assert frame[0] == MESSAGE_DATA, f"unexpected binary opcode {frame[0]}"
        sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
        payload = frame[13:]
        topic = self._subs.get(sub_id)
        if topic is None:  # unsubscribed meanwhile
            return
        self.counts[topic] = self.counts.get(topic, 0) + 1
        if not self.keep:
            return
        self.received.append(Received(topic, log_time, self.decode(topic, payload), payload))

    def decode(self, topic: str, payload: bytes) -> Any:
        """``payload`` decoded from the schema ``topic``'s channel advertised (mcap_ros2)."""
        if topic not in self._decoders:
            from mcap.records import Schema
            from mcap_ros2.decoder import DecoderFactory

            ch = self.channels[topic]
            schema = Schema(id=ch["id"], name=ch["schemaName"], encoding=ch["schemaEncoding"],
                            data=ch["schema"].encode())
            decoder = DecoderFactory().decoder_for(ch["encoding"], schema)
            assert decoder is not None, f"no decoder for {ch['encoding']}/{ch['schemaEncoding']}"
            self._decoders[topic] = decoder
        return self._decoders[topic](payload)

    def of(self, topic: str) -> list[Received]:
        return [r for r in self.received if r.topic == topic]

    # --- sending ---------------------------------------------------------------------------------
    def subscribe(self, topics: Iterable[str]) -> dict[str, int]:
        """Subscribe to advertised ``topics``; their subscription ids."""
        subs = []
        ids = {}
        for topic in topics:
            sub_id = next(self._ids)
            self._subs[sub_id] = topic
            ids[topic] = sub_id
            subs.append({"id": sub_id, "channelId": self.channels[topic]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        return ids

    def unsubscribe(self, sub_ids: Iterable[int]) -> None:
        ids = list(sub_ids)
        for i in ids:
            self._subs.pop(i, None)
        self.ws.send(json.dumps({"op": "unsubscribe", "subscriptionIds": ids}))

    def send_json(self, msg: dict[str, Any]) -> None:
        self.ws.send(json.dumps(msg))

    def send_binary(self, frame: bytes) -> None:
        self.ws.send(frame)


def served_port(log_text: str) -> int | None:
    """The port live_view logged it serves on (None: not yet)."""
    found = re.search(r" on ws://[^ ]+:(\d+) ", log_text)
    return int(found.group(1)) if found else None


class ListeningClient:
    """A viewer in a thread of its own, as the Foxglove app with a layout open: connects to
    ``url`` (retrying for ``connect_timeout`` s), subscribes to ``topics`` once advertised and
    reads everything until :meth:`stop`, counting messages by topic (not decoding them: that
    cost is the viewer's, not the rig's)."""

    def __init__(self, url: str, topics: Iterable[str], connect_timeout: float = 30.0) -> None:
        self.client = FoxgloveClient(url, keep=False)
        self.topics = list(topics)
        self.connect_timeout = connect_timeout
        self.subscribed = threading.Event()
        self._stop = threading.Event()
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="foxglove-client", daemon=True)

    def start(self) -> ListeningClient:
        self._thread.start()
        return self

    def _run(self) -> None:
        try:
            deadline = time.monotonic() + self.connect_timeout
            while True:
                try:
                    self.client.connect()
                    break
                except OSError:
                    if time.monotonic() > deadline:
                        raise
                    self._stop.wait(0.5)
            self.client.pump(lambda: all(t in self.client.channels for t in self.topics),
                             self.connect_timeout, f"advertisements of {self.topics}")
            self.client.subscribe(self.topics)
            self.subscribed.set()
            while not self._stop.is_set():
                self.client.poll(0.2)
        except BaseException as exc:  # reported by stop()
            self.error = exc
        finally:
            self.client.close()

    def counts(self) -> dict[str, int]:
        return dict(self.client.counts)

    def stop(self) -> dict[str, int]:
        """Disconnect; the messages received by topic (RuntimeError: the client failed)."""
        self._stop.set()
        self._thread.join(10.0)
        if self.error is not None:
            raise RuntimeError(f"the Foxglove client failed: {self.error!r}") from self.error
        return self.counts()


# --- the shipped layout --------------------------------------------------------------------------
LAYOUT = Path(__file__).resolve().parents[2] / "docs" / "foxglove" / "superb_live.json"


def layout_paths(layout: dict[str, Any]) -> list[str]:
    """Every message path the layout's panels read (Plot, State Transitions series, Indicator
    and Raw Messages paths)."""
    out: list[str] = []
    for config in layout["configById"].values():
        out += [p["value"] for p in config.get("paths", [])]
        out += [config[k] for k in ("path", "topicPath") if config.get(k)]
    return out


def path_topic(path: str) -> str:
    """The topic of a message path ``/topic.field[0].sub``."""
    return path.split(".", 1)[0]


def layout_topics(layout_file: Path = LAYOUT) -> list[str]:
    """The topics the shipped layout subscribes to, sorted."""
    layout = json.loads(layout_file.read_text())
    return sorted({path_topic(p) for p in layout_paths(layout)})
