"""The shipped Foxglove layout (docs/foxglove/superb_live.json): well formed, every path it reads
a field of a channel the live view advertises, every topic but the display stream recorded in
the bags (the same layout opens a recorded run), and no full-rate topic read."""

from __future__ import annotations

import json
import re

from rosbags.interfaces import Nodetype
from superb_experiments.live_view.node import DEFAULT_TOPICS, DISPLAY_TYPES
from superb_experiments.recording.msgtypes import KNOWN_TYPES
from superb_experiments.recording.reader import run_typestore

from tests.harness.foxglove_client import LAYOUT, layout_paths, layout_topics, path_topic

PANEL_TYPES = {"Plot", "StateTransitions", "Indicator", "RawMessages"}
PRIMITIVES = {"bool", "string", "float32", "float64", "int8", "uint8", "int16", "uint16",
              "int32", "uint32", "int64", "uint64"}
DISPLAY = {f"/loadcell/display/{k}": msgtype for k, msgtype in DISPLAY_TYPES.items()}
#: the streams at the rig's full rates (10 kHz in 100 Hz blocks, 250 Hz, one per SYNC)
FULL_RATE = {"/loadcell/blocks", "/joint_states", "/drive/setpoints"}


def leaves(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert node["direction"] in ("row", "column") and 0 < node["splitPercentage"] < 100
    return leaves(node["first"]) + leaves(node["second"])


def field_type(msgtype: str, fields: str) -> str:
    """The type a dotted field path (``axes[0].locked``) ends on, in ``msgtype``."""
    defs = run_typestore().fielddefs
    current: tuple = (Nodetype.NAME, msgtype)
    for part in fields.split("."):
        name, index = re.fullmatch(r"([a-z_0-9]+)(\[\d+\])?", part).groups()
        assert current[0] == Nodetype.NAME, f"{part}: not a message in {msgtype}.{fields}"
        by_name = dict(defs[current[1]][1])
        assert name in by_name, f"no field {name} in {current[1]}"
        current = by_name[name]
        if index:
            assert current[0] in (Nodetype.SEQUENCE, Nodetype.ARRAY), f"{part} not an array"
            current = current[1][0]
    assert current[0] == Nodetype.BASE, f"{msgtype}.{fields} is not a primitive"
    return str(current[1][0])


def test_the_layout_is_well_formed() -> None:
    layout = json.loads(LAYOUT.read_text())
    assert set(leaves(layout["layout"])) == set(layout["configById"])
    for panel_id, config in layout["configById"].items():
        kind, _, suffix = panel_id.partition("!")
        assert kind in PANEL_TYPES and suffix, panel_id
        assert config.get("title")
        for series in config.get("paths", []):
            assert series["timestampMethod"] == "receiveTime" and series["enabled"]


def test_every_path_reads_a_field_the_live_view_advertises() -> None:
    advertised = {f"/{t}": KNOWN_TYPES[t] for t in DEFAULT_TOPICS} | DISPLAY
    layout = json.loads(LAYOUT.read_text())
    for path in layout_paths(layout):
        topic = path_topic(path)
        assert topic in advertised, f"{path}: {topic} is not advertised"
        if "." in path:  # (a Raw Messages panel may show a whole message)
            assert field_type(advertised[topic], path.split(".", 1)[1]) in PRIMITIVES, path


def test_the_layout_shows_what_a_run_needs_and_opens_a_bag() -> None:
    paths = set(layout_paths(json.loads(LAYOUT.read_text())))
    needed = {"/loadcell/display/max.wrench.force.x", "/loadcell/display/min.wrench.torque.z",
              "/loadcell/wrench.wrench.force.y", "/drive/state.axes[1].position",
              "/drive/state.axes[0].position_setpoint", "/experiment/status.state",
              "/experiment/metadata.stop_reason", "/drive/state.axes[0].locked",
              "/drive/state.axes[1].state", "/loadcell/display/status.tared"}
    assert needed <= paths, needed - paths
    from superb_experiments.recording.parameters import DEFAULT_TOPICS as RECORDED

    live_only = set(layout_topics()) - {f"/{t}" for t in RECORDED}
    assert live_only and live_only <= set(DISPLAY)  # only the display stream is not in a bag


def test_the_layout_reads_no_full_rate_topic() -> None:
    """Every topic a client subscribes to is received whole by live_view (docs/graph.md)."""
    topics = set(layout_topics())
    assert not topics & FULL_RATE, topics & FULL_RATE
    assert "/loadcell/display/status" in topics  # the tare state at the display rate
