"""What the live view tells a Foxglove client about each channel: ROS 2 message definitions
(``ros2msg``, the text a rosbag2 MCAP stores as a channel's schema), and the types of its own
display stream (the CDR of which: :mod:`.cdr`).

rosbags only (no ROS imports): the definitions come from its Jazzy typestore plus the project's
own messages (:func:`superb_experiments.recording.reader.run_typestore`).
"""

from __future__ import annotations

from typing import Any

WRENCH_TYPE = "geometry_msgs/msg/WrenchStamped"
BLOCK_TYPE = "superb_msgs/msg/LoadCellBlock"
STATUS_TYPE = "superb_msgs/msg/LoadCellDisplayStatus"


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
