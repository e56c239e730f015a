"""Drive driver core (no ROS): CANopen CiA 402 master for the two Super-B direct drives.

The public API is :data:`__all__` (``from superb_drivers.drive import DriveMaster, ...``). The
modules, by concern:

- :mod:`.front`: :class:`DriveMasterFront`, the protocol every drive master meets and every
  caller (the ROS node, the benchmarks) declares; :class:`ProfileHandle`, a started run;
- :mod:`.master`: :class:`DriveMaster`, the master in the caller's process, composed of one part per
  CANopen service: :mod:`.configure` (NMT reset, SDO configuration, PDO mapping) over
  :mod:`.sdo`, :mod:`.cycle` (the SYNC loop) with :mod:`.history`, :mod:`.feedback` (TPDOs),
  :mod:`.supervision` (heartbeat, EMCY, timeouts, following error, safety stops),
  :mod:`.commands` (CiA 402 state machine), :mod:`.locks`, :mod:`.profile`, sharing
  :mod:`.state`; its settings in :mod:`.config`;
- :mod:`.cia402`: the CiA 402 device profile (objects, state machine, words; shared with the
  simulated drives);
- :mod:`.units`: units on the bus;
- :mod:`.limits`: actuator limits and the trajectory check done before any motion;
- :mod:`.frames`: counting malformed and unexpected frames;
- :mod:`.bus`: creating the python-can bus (incl. the loopback socket bridge for simulation;
  ``unix`` and ``unix-p2p`` are python-can interfaces registered by this package), the
  point-to-point link :mod:`.peer_bus`, their shared wire format :mod:`.wire`;
- :mod:`.bus_timing`: classic CAN frame lengths (bit stuffing), arbitration, load per SYNC
  cycle (pure Python and numpy); :mod:`.bus_load`: the meter of a bus' frames;
- :mod:`.eds`: where the drives' EDS is installed.

The names are loaded on first use (PEP 562 ``__getattr__``): importing a light module of this
package (``units``, ``cia402``) does not load canopen and the master.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from superb_drivers.lazy import lazy_exports

if TYPE_CHECKING:
    from superb_drivers.drive.bus import MASTER_RX_DEPTH, BusBridge, UnixSocketBus, make_bus
    from superb_drivers.drive.bus_load import BusLoadMeter, meter_bus
    from superb_drivers.drive.bus_timing import CycleLoad, cycle_load, frame_bits
    from superb_drivers.drive.config import MasterConfig
    from superb_drivers.drive.eds import default_eds_path
    from superb_drivers.drive.front import DriveMasterFront, ProfileHandle
    from superb_drivers.drive.history import HIST
    from superb_drivers.drive.limits import (
        AxisLimits,
        SampledTrajectory,
        TrajectoryRejected,
        check_trajectory,
        model_axis_limits,
        resample,
    )
    from superb_drivers.drive.master import DriveMaster
    from superb_drivers.drive.state import (
        AxisStatus,
        DriveError,
        FeedbackSample,
        ProfileRun,
        Snapshot,
    )

_HOME = {
    "DriveMaster": "master",
    "DriveMasterFront": "front",
    "ProfileHandle": "front",
    "MasterConfig": "config",
    "DriveError": "state",
    "AxisStatus": "state",
    "Snapshot": "state",
    "FeedbackSample": "state",
    "ProfileRun": "state",
    "HIST": "history",
    "AxisLimits": "limits",
    "SampledTrajectory": "limits",
    "TrajectoryRejected": "limits",
    "check_trajectory": "limits",
    "model_axis_limits": "limits",
    "resample": "limits",
    "make_bus": "bus",
    "BusBridge": "bus",
    "UnixSocketBus": "bus",
    "MASTER_RX_DEPTH": "bus",
    "BusLoadMeter": "bus_load",
    "meter_bus": "bus_load",
    "CycleLoad": "bus_timing",
    "cycle_load": "bus_timing",
    "frame_bits": "bus_timing",
    "default_eds_path": "eds",
}

__all__ = [
    "HIST",
    "MASTER_RX_DEPTH",
    "AxisLimits",
    "AxisStatus",
    "BusBridge",
    "BusLoadMeter",
    "CycleLoad",
    "DriveError",
    "DriveMaster",
    "DriveMasterFront",
    "FeedbackSample",
    "MasterConfig",
    "ProfileHandle",
    "ProfileRun",
    "SampledTrajectory",
    "Snapshot",
    "TrajectoryRejected",
    "UnixSocketBus",
    "check_trajectory",
    "cycle_load",
    "default_eds_path",
    "frame_bits",
    "make_bus",
    "meter_bus",
    "model_axis_limits",
    "resample",
]


__getattr__, __dir__ = lazy_exports(__name__, _HOME)
