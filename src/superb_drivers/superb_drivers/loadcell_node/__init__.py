"""loadcell_node: the ROS node of the load-cell DAQ (``loadcell_node`` executable).

- :mod:`.node`: ``LoadCellNode``, the lifecycle node, and ``main``;
- :mod:`.parameters`: its parameter table and the check of their values;
- :mod:`.diagnostics`: its diagnostics status;
- :mod:`.tare`: the ``loadcell/tare`` service and its motion check.

The ROS-free pipeline it serves is :mod:`superb_drivers.loadcell`.

The public API is :data:`__all__`, loaded on first use (PEP 562 ``__getattr__``): importing one
module of this package does not load the others.
"""

from __future__ import annotations

from superb_drivers.lazy import lazy_exports

_HOME = {
    "LoadCellNode": "node",
    "main": "node",
    "PARAMETERS": "parameters",
    "check_parameters": "parameters",
    "default_calibration_file": "parameters",
    "LinkView": "diagnostics",
    "daq_status": "diagnostics",
}

__all__ = [
    "PARAMETERS",
    "LinkView",
    "LoadCellNode",
    "check_parameters",
    "daq_status",
    "default_calibration_file",
    "main",
]


__getattr__, __dir__ = lazy_exports(__name__, _HOME)
