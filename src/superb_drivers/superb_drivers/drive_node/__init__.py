"""drive_node: the ROS node of the CiA 402 drive master (``drive_node`` executable).

- :mod:`.node`: ``DriveNode``, the lifecycle node, and ``main``;
- :mod:`.parameters`: its parameter table and the check of their values;
- :mod:`.topics`: what it publishes (joint states, drive state, setpoints, diagnostics);
- :mod:`.requests`: its services and action (command, set_lock, run_profile).

The ROS-free master it serves is :mod:`superb_drivers.drive`.

The public API is :data:`__all__`, loaded on first use (PEP 562 ``__getattr__``): importing one
module of this package does not load the others.
"""

from __future__ import annotations

from superb_drivers.lazy import lazy_exports

_HOME = {
    "DriveNode": "node",
    "main": "node",
    "PARAMETERS": "parameters",
    "SIMULATED_BUS": "parameters",
    "SIMULATION_ONLY": "parameters",
    "check_parameters": "parameters",
    "hardware_caps": "parameters",
    "parameter_table": "parameters",
    "DriveTopics": "topics",
    "DriveRequests": "requests",
}

__all__ = [
    "PARAMETERS",
    "SIMULATED_BUS",
    "SIMULATION_ONLY",
    "DriveNode",
    "DriveRequests",
    "DriveTopics",
    "check_parameters",
    "hardware_caps",
    "main",
    "parameter_table",
]


__getattr__, __dir__ = lazy_exports(__name__, _HOME)
