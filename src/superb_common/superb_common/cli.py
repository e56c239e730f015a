"""Command-line helpers shared by the executables."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from rclpy.utilities import remove_ros_args


def parse_node_args(parser: argparse.ArgumentParser, args: Sequence[str] | None = None
                    ) -> tuple[list[str], argparse.Namespace]:
    """``(argv, options)``: the full argv (``sys.argv`` when ``args`` is None, ROS arguments
    kept for ``rclpy.init``) and the parser's options from it without the ROS arguments and the
    program name. ``--help`` and bad options exit here, before ROS starts."""
    argv = list(sys.argv if args is None else args)
    return argv, parser.parse_args(remove_ros_args(argv)[1:])
