"""loadcell_node's parameters: the table (description, range, read-only or run time), the check
a range cannot express, and where the default calibration file is (docs/loadcells.md,
"Parameters: read-only or applied at run time")."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from superb_common import Param
from superb_drivers.loadcell.frames import DEFAULT_ARBITRATION_ID


def default_calibration_file() -> str:
    """config/loadcells.yaml of the installed package (source tree as a fallback)."""
    try:
        from ament_index_python.packages import get_package_share_directory

        path = Path(get_package_share_directory("superb_drivers")) / "config" / "loadcells.yaml"
        if path.is_file():
            return str(path)
    except (ImportError, LookupError, ValueError):
        pass
    return str(Path(__file__).resolve().parents[1] / "config" / "loadcells.yaml")


#: read-only: the DAQ link, its sample layout, the calibration and the tare history (fixed when the
#: pipeline is built); the others are applied at run time (docs/loadcells.md)
PARAMETERS: dict[str, Param] = {
    "interface": Param("socketcan", "python-can interface of the DAQ link (socketcan, pcan, "
                       "kvaser, virtual, ...; unix: the simulated devices' UNIX-socket link, "
                       "channel = its path, read in blocks)", read_only=True),
    "channel": Param("can0", "python-can channel of the DAQ link", read_only=True),
    "fd": Param(True, "open the bus in CAN FD mode (required: 64-byte frames)", read_only=True),
    "bitrate": Param(0, "nominal (arbitration) bit rate, bit/s; 0 = interface default",
                     (0, 8_000_000), read_only=True),
    "data_bitrate": Param(0, "CAN FD data-phase bit rate, bit/s; 0 = default",
                          (0, 16_000_000), read_only=True),
    "arbitration_id": Param(DEFAULT_ARBITRATION_ID, "11-bit CAN id of the DAQ's sample frames",
                            (0, 0x7FF), read_only=True),
    "sample_rate": Param(10000.0, "nominal DAQ sample rate, Hz", (1.0, 100000.0),
                         read_only=True),
    "block_size": Param(100, "samples per published block", (1, 10000), read_only=True),
    "calibration_file": Param("", "YAML calibration file (sensitivity, offset, range, position "
                              "per cell); empty = config/loadcells.yaml of the package",
                              read_only=True),
    "wrench_decimation": Param(100, "samples averaged per loadcell/wrench message",
                               (1, 100000)),
    "poll_period": Param(0.02, "how often received frames are processed, s", (0.001, 0.1)),
    "link_timeout": Param(0.25, "no valid frame for this long = DAQ link down, s",
                          (0.01, 10.0)),
    "diagnostics_rate": Param(1.0, "diagnostics publish rate, Hz", (0.1, 10.0)),
    "tare_duration": Param(0.5, "default tare averaging window, s (at most tare_history)",
                           (0.001, 5.0)),
    "tare_history": Param(5.0, "history kept for tare (max window), s", (0.1, 60.0),
                          read_only=True),
    "tare_max_std": Param(0.3, "tare refused if a cell's std over the window exceeds this, N",
                          (0.0, 50.0)),
    "tare_max_peak_to_peak": Param(2.5, "tare refused if a cell's peak-to-peak over the window "
                                   "exceeds this, N", (0.0, 100.0)),
    "motion_velocity_threshold": Param(0.01, "tare refused while any drive/state axis velocity "
                                       "exceeds this, rad/s", (0.0, 100.0)),
    "drive_state_timeout": Param(0.5, "tare refused when the newest drive/state is older than "
                                 "this (or none came): the motion check cannot see the rig, s",
                                 (0.01, 60.0)),
    "configure_timeout": Param(1.0, "s configure waits for the DAQ's first valid frame "
                               "before it fails (DAQ off or not connected)", (0.05, 30.0)),
    "configure_retry_period": Param(2.0, "s between two configure attempts while the DAQ is "
                                    "absent (the node's own bring-up)", (0.1, 60.0)),
    "frame_id": Param("loadcell_link", "frame of the blocks and the wrench", read_only=True),
}


def check_parameters(values: Mapping[str, Any], _changed: Any = ()) -> str | None:
    """The checks a range cannot express (start-up and every run-time change)."""
    if values["tare_duration"] > values["tare_history"]:
        return (f"tare_duration ({values['tare_duration']:g} s) must not exceed tare_history "
                f"({values['tare_history']:g} s): the window is taken from that history")
    return None
