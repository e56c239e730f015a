"""Simulated devices of the Super-B rig (no ROS): the plant and CiA 402 drives on a CAN bus.

The public API is :data:`__all__` (``from superb_drivers.sim import Plant, ...``). The modules,
by concern:

- :mod:`.plant`: the mechanism the drives move (the model's dynamics, a lock per axis);
- :mod:`.servo`: a drive's cyclic synchronous position servo (pure Python);
- :mod:`.drive_protocol`, :mod:`.drive_pdo`, :mod:`.drive_live`, :mod:`.drive_stats`,
  :mod:`.drive_watch`, :mod:`.drive_config`: one simulated CiA 402 drive (object dictionary,
  NMT, heartbeat, EMCY, state machine; its PDOs, packed and unpacked with precompiled structs;
  the objects its cyclic path reads without the dictionary; its counters; its watch over the
  master; its configuration);
- :mod:`.drive`: the drives of one bus, stepping the plant at SYNC (``SimulatedDriveSet``);
- :mod:`.substeps`: a cycle's sub-steps of both servo loops and the plant in one loop;
- :mod:`.overrides`: what the simulated rig sets differently from the rig's parameter files;
- :mod:`.daq`: the simulated load-cell DAQ (``SimulatedDaq``), sampling a motion source of
  :mod:`.motion` through the base reactions and structural modes of :mod:`.modes`, framed by
  :mod:`.daq_frames`, sent in blocks to another process by :mod:`.daq_link`;
- :mod:`.as_built`: the as-built parameters of the simulated rig.

The names are loaded on first use (PEP 562 ``__getattr__``): importing one module of this
package does not load the others (nor canopen).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from superb_drivers.lazy import lazy_exports

if TYPE_CHECKING:
    from superb_drivers.sim.as_built import load_rig_params, shipped
    from superb_drivers.sim.daq import SimDaqConfig, SimulatedDaq
    from superb_drivers.sim.daq_frames import MALFORMED_KINDS
    from superb_drivers.sim.drive import SimulatedDriveSet
    from superb_drivers.sim.drive_config import HARDWARE_TORQUE_LIMIT_NM
    from superb_drivers.sim.drive_protocol import SimulatedDrive
    from superb_drivers.sim.drive_stats import DriveStats
    from superb_drivers.sim.modes import StructuralMode
    from superb_drivers.sim.motion import CallableMotion, PlantMotion, sine_motion
    from superb_drivers.sim.overrides import (
        COMPOSED_OVERRIDES,
        SIM_OVERRIDES,
        SIM_WIRING,
        SimOverride,
        cli_args,
        is_allowed,
        sim_node_defaults,
    )
    from superb_drivers.sim.plant import Plant, make_plant
    from superb_drivers.sim.servo import CspServo, ServoMode
    from superb_drivers.sim.substeps import step_drives

_HOME = {
    "Plant": "plant",
    "make_plant": "plant",
    "CspServo": "servo",
    "ServoMode": "servo",
    "DriveStats": "drive_stats",
    "HARDWARE_TORQUE_LIMIT_NM": "drive_config",
    "SimulatedDrive": "drive_protocol",
    "SimulatedDriveSet": "drive",
    "MALFORMED_KINDS": "daq_frames",
    "CallableMotion": "motion",
    "PlantMotion": "motion",
    "SimDaqConfig": "daq",
    "SimulatedDaq": "daq",
    "StructuralMode": "modes",
    "sine_motion": "motion",
    "load_rig_params": "as_built",
    "shipped": "as_built",
    "step_drives": "substeps",
    "COMPOSED_OVERRIDES": "overrides",
    "SIM_OVERRIDES": "overrides",
    "SIM_WIRING": "overrides",
    "SimOverride": "overrides",
    "cli_args": "overrides",
    "is_allowed": "overrides",
    "sim_node_defaults": "overrides",
}

__all__ = [
    "COMPOSED_OVERRIDES",
    "HARDWARE_TORQUE_LIMIT_NM",
    "MALFORMED_KINDS",
    "SIM_OVERRIDES",
    "SIM_WIRING",
    "CallableMotion",
    "CspServo",
    "DriveStats",
    "Plant",
    "PlantMotion",
    "ServoMode",
    "SimDaqConfig",
    "SimOverride",
    "SimulatedDaq",
    "SimulatedDrive",
    "SimulatedDriveSet",
    "StructuralMode",
    "cli_args",
    "is_allowed",
    "load_rig_params",
    "make_plant",
    "shipped",
    "sim_node_defaults",
    "sine_motion",
    "step_drives",
]


__getattr__, __dir__ = lazy_exports(__name__, _HOME)
