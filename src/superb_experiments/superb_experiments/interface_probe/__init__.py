"""Round-trip every superb_msgs interface over DDS (the ``interface_probe`` executable)."""

from superb_experiments.interface_probe.node import ProbeChecker, ProbeServer, interface_types

__all__ = ["ProbeChecker", "ProbeServer", "interface_types"]
