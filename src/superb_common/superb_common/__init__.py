"""superb_common: how every Super-B executable runs its nodes, declares their parameters
(read-only or validated and applied at run time), and shared CLI helpers.

It depends on rclpy only: superb_kinematics, superb_drivers and superb_experiments all import
it, and it imports none of them, so there is no import cycle (docs/architecture.md).
"""

from superb_common.cli import parse_node_args
from superb_common.node_runner import (
    NodeRunner,
    SpinThread,
    make_executor,
    spin_for,
    spin_until,
)
from superb_common.parameters import NodeParameters, Param, ParameterError
from superb_common.stop_signal import StopSignal

__all__ = [
    "NodeParameters",
    "NodeRunner",
    "Param",
    "ParameterError",
    "SpinThread",
    "StopSignal",
    "make_executor",
    "parse_node_args",
    "spin_for",
    "spin_until",
]
