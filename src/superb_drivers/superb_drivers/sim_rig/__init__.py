"""sim_rig: the ROS nodes of the simulated rig (``sim_rig``, ``sim_drives``, ``sim_devices``,
``sim_daq`` executables).

- :mod:`.node`: ``SimRigNode`` (simulation parameters and test hooks) and ``main`` of
  ``sim_rig`` (the whole rig in one process: its composition ``build_sim_rig``, ``serve_rig``);
- :mod:`.drives`: ``sim_drives``, the plant and the simulated drives alone (no ROS);
- :mod:`.devices`: ``sim_devices``, the simulated devices alone;
- :mod:`.daq`: ``sim_daq``, the simulated DAQ with loadcell_node.

The ROS-free simulation they serve is :mod:`superb_drivers.sim`.

The public API is :data:`__all__`, loaded on first use (PEP 562 ``__getattr__``): importing one
module of this package does not load the others.
"""

from __future__ import annotations

from superb_drivers.lazy import lazy_exports

_HOME = {
    "SimRigNode": "node",
    "main": "node",
    "build_sim_rig": "node",
    "serve_rig": "node",
}

__all__ = [
    "SimRigNode",
    "build_sim_rig",
    "main",
    "serve_rig",
]


__getattr__, __dir__ = lazy_exports(__name__, _HOME)
