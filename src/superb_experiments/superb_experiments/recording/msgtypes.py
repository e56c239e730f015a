"""The recorded topics' types and QoS: the rig's known topics, ``name:pkg/msg/Type`` entries,
the Python class of a type, and rclpy QoS as rosbags stores it (offered_qos_profiles)."""

from __future__ import annotations

import importlib
from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

#: Types of the rig's topics (docs/graph.md); other topics may be given as "name:pkg/msg/Type".
KNOWN_TYPES = {
    "joint_states": "sensor_msgs/msg/JointState",
    "drive/state": "superb_msgs/msg/DriveState",
    "drive/setpoints": "sensor_msgs/msg/JointState",
    "loadcell/blocks": "superb_msgs/msg/LoadCellBlock",
    "loadcell/wrench": "geometry_msgs/msg/WrenchStamped",
    "end_effector_state": "superb_msgs/msg/EndEffectorState",
    "experiment/status": "superb_msgs/msg/ExperimentStatus",
    "experiment/metadata": "superb_msgs/msg/RunMetadata",
    "diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}
#: The recorder's own output (superb_msgs/RunMetadata), latched: written into the bag directly.
METADATA_TOPIC = "experiment/metadata"
METADATA_QOS = QoSProfile(
    depth=1,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def import_msg_type(msgtype: str) -> Any:
    """The Python class of ``pkg/msg/Type``."""
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _qtime(duration: Any) -> QosTime:
    ns = int(duration.nanoseconds)
    return QosTime(ns // 10**9, ns % 10**9)


def to_bag_qos(profile: QoSProfile) -> Qos:
    """rclpy QoSProfile -> rosbags Qos (what the bag stores as offered_qos_profiles)."""

    def enum(cls: Any, value: Any) -> Any:
        try:
            return cls[value.name]
        except KeyError:
            return cls.UNKNOWN

    return Qos(
        history=enum(QosHistory, profile.history),
        depth=int(profile.depth),
        reliability=enum(QosReliability, profile.reliability),
        durability=enum(QosDurability, profile.durability),
        deadline=_qtime(profile.deadline),
        lifespan=_qtime(profile.lifespan),
        liveliness=enum(QosLiveliness, profile.liveliness),
        liveliness_lease_duration=_qtime(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def parse_topic_entry(entry: str) -> tuple[str, str | None]:
    """``name`` or ``name:pkg/msg/Type`` -> (relative name, type or None)."""
    name, _, given = entry.partition(":")
    name = name.strip().lstrip("/")
    if not name:
        raise ValueError(f"empty topic name in {entry!r}")
    msgtype = given.strip() or KNOWN_TYPES.get(name)
    if msgtype and msgtype.count("/") != 2:
        raise ValueError(f"type of {entry!r} must look like pkg/msg/Type")
    return name, msgtype
