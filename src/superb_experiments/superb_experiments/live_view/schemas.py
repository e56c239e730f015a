"""What the live view tells a Foxglove client about each channel, and the CDR of its own
display stream: ROS 2 message definitions (``ros2msg``, the text a rosbag2 MCAP stores as a
channel's schema) and the :class:`~.reduce.WrenchSpan` s as geometry_msgs/WrenchStamped.

rosbags only (no ROS imports): the definitions come from its Jazzy typestore plus the project's
own messages (:func:`superb_experiments.recording.reader.run_typestore`).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from superb_experiments.live_view.reduce import WrenchSpan

WRENCH_TYPE = "geometry_msgs/msg/WrenchStamped"
BLOCK_TYPE = "superb_msgs/msg/LoadCellBlock"


class UnknownTypeError(ValueError):
    """A message type the typestore has no definition of."""


def ros2msg(typestore: Any, msgtype: str) -> str:
    """The ROS 2 message definition of ``msgtype`` (``pkg/msg/Type``) with the definitions of
    every type it uses appended, as rosbag2 stores it and Foxglove decodes it."""
    if msgtype not in typestore.fielddefs:
        raise UnknownTypeError(f"no message definition of {msgtype} (not a ROS 2 Jazzy type "
                               "nor one of the project's superb_msgs)")
    text, _digest = typestore.generate_msgdef(msgtype, ros_version=2)
    return str(text)


def wrench_cdr(typestore: Any, stamp_ns: int, frame_id: str, values: Iterable[float]) -> bytes:
    """CDR of a geometry_msgs/WrenchStamped stamped ``stamp_ns`` with force (Fx, Fy, 0) and
    torque (0, 0, Mz) from ``values`` = [Fx, Fy, Mz] (the base reactions of the rig's plane)."""
    types = typestore.types
    fx, fy, mz = (float(v) for v in values)
    msg = types[WRENCH_TYPE](
        header=types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9,
                                                       nanosec=stamp_ns % 10**9),
            frame_id=frame_id),
        wrench=types["geometry_msgs/msg/Wrench"](
            force=types["geometry_msgs/msg/Vector3"](x=fx, y=fy, z=0.0),
            torque=types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=mz)))
    return bytes(typestore.serialize_cdr(msg, WRENCH_TYPE))


def span_cdrs(typestore: Any, span: WrenchSpan, frame_id: str) -> dict[str, bytes]:
    """The three messages of one display window, by kind (min, max, mean), stamped with the
    ROS time of the window's first sample."""
    return {"min": wrench_cdr(typestore, span.stamp_ns, frame_id, span.minimum),
            "max": wrench_cdr(typestore, span.stamp_ns, frame_id, span.maximum),
            "mean": wrench_cdr(typestore, span.stamp_ns, frame_id, span.mean)}
