"""Load-cell DAQ core (no ROS): frame layout, counter tracking, calibration, tare, clock, blocks.

The public API is :data:`__all__` (``from superb_drivers.loadcell import LoadCellPipeline, ...``).
The modules, by concern:

- :mod:`.frames`: the DAQ's CAN FD frame layout, encoding and decoding;
- :mod:`.counter`: the sample counter across frames (wrap, gaps);
- :mod:`.calibration`: counts to forces and moments (N, N m), its file;
- :mod:`.tare`: the tare estimate at rest;
- :mod:`.clock`: DAQ sample times to host times;
- :mod:`.pipeline`: frames to calibrated blocks;
- :mod:`.backend`: the DAQ link (``DaqBackend``, the CAN FD one ``CanFdDaq``);
- :mod:`.wire_block`, :mod:`.stream`: frames of the project's UNIX-socket links in blocks, and
  the backend that reads the simulated devices' DAQ link so (``StreamDaq``).

The names are loaded on first use (PEP 562 ``__getattr__``): importing one module of this
package does not load the others.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from superb_drivers.lazy import lazy_exports

if TYPE_CHECKING:
    from superb_drivers.loadcell.backend import CanFdDaq, DaqBackend, name_os_thread
    from superb_drivers.loadcell.calibration import (
        Calibration,
        CalibrationError,
        calibration_from_dict,
        default_calibration,
        load_calibration,
    )
    from superb_drivers.loadcell.clock import ClockMapper
    from superb_drivers.loadcell.counter import CounterTracker
    from superb_drivers.loadcell.frames import (
        COUNTER_MODULUS,
        DEFAULT_ARBITRATION_ID,
        FRAME_BYTES,
        SAMPLES_PER_FRAME,
        FrameError,
        batch_from_messages,
        decode_frames,
        encode_frames,
    )
    from superb_drivers.loadcell.pipeline import Block, LoadCellPipeline
    from superb_drivers.loadcell.tare import TareEstimator

_HOME = {
    "COUNTER_MODULUS": "frames",
    "DEFAULT_ARBITRATION_ID": "frames",
    "FRAME_BYTES": "frames",
    "SAMPLES_PER_FRAME": "frames",
    "FrameError": "frames",
    "batch_from_messages": "frames",
    "decode_frames": "frames",
    "encode_frames": "frames",
    "CounterTracker": "counter",
    "Calibration": "calibration",
    "CalibrationError": "calibration",
    "calibration_from_dict": "calibration",
    "default_calibration": "calibration",
    "load_calibration": "calibration",
    "TareEstimator": "tare",
    "ClockMapper": "clock",
    "Block": "pipeline",
    "LoadCellPipeline": "pipeline",
    "CanFdDaq": "backend",
    "DaqBackend": "backend",
    "name_os_thread": "backend",
}

__all__ = [
    "COUNTER_MODULUS",
    "DEFAULT_ARBITRATION_ID",
    "FRAME_BYTES",
    "SAMPLES_PER_FRAME",
    "Block",
    "Calibration",
    "CalibrationError",
    "CanFdDaq",
    "ClockMapper",
    "CounterTracker",
    "DaqBackend",
    "FrameError",
    "LoadCellPipeline",
    "TareEstimator",
    "batch_from_messages",
    "calibration_from_dict",
    "decode_frames",
    "default_calibration",
    "encode_frames",
    "load_calibration",
    "name_os_thread",
]


__getattr__, __dir__ = lazy_exports(__name__, _HOME)
