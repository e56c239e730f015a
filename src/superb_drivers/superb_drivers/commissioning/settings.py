"""What the commissioning check needs to know about the buses and the configured limits.

The values come from the same files the driver nodes read, so that the check tests the set-up
the nodes will use:

- the drives: a ROS parameters file with a ``drive_node:`` section (``config/drives.yaml``);
- the DAQ: either a calibration file (top-level ``loadcells:``, ``config/loadcells.yaml``; the
  link then has loadcell_node's defaults) or a ROS parameters file with a ``loadcell_node:``
  section (link parameters and ``calibration_file``).

Defaults are drive_node's and loadcell_node's parameter defaults; command-line flags override
the files (:func:`dataclasses.replace`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import yaml

DEFAULT_ARBITRATION_ID = 0x0A0  # loadcell.frames.DEFAULT_ARBITRATION_ID (kept import-free)


class SettingsError(ValueError):
    """A configuration file that cannot be used (the message names the file and the field)."""


@dataclass(frozen=True)
class DriveSettings:
    """The drive bus and what drive_node would configure (its parameter names and defaults)."""

    interface: str = "socketcan"
    channel: str = "can0"
    bitrate: int = 1_000_000
    node_ids: tuple[int, ...] = (1, 2)
    joint_names: tuple[str, ...] = ("actuator_1", "actuator_2")
    eds_path: str = ""  # "" = the EDS installed with the package
    params_set: str = "superb"
    range_margin: float = 0.0
    velocity_limit: float = 0.0  # 0 = the model's actuator limit
    acceleration_limit: float = 3000.0
    torque_limit: float = 0.0  # 0 = the model's actuator limit
    drive_heartbeat_period: float = 0.02
    drive_heartbeat_timeout: float = 0.2
    master_node_id: int = 127
    master_heartbeat_period: float = 0.02
    drive_consumer_timeout: float = 0.2  # 0x1016: the drives' consumer time for the master
    rpdo_deadline: float = 0.05
    sdo_timeout: float = 0.5
    sync_rate: float = 1000.0  # Hz
    # the check's own: how long heartbeats are watched per drive (s)
    heartbeat_window: float = 0.5
    # the check's own: how long drive_node's cycle is run for the bus load (s), the most of
    # the bus its mean may use
    bus_load_window: float = 0.5
    bus_load_limit: float = 0.5
    # the check's own: s a drive may take beyond its consumer time / RPDO deadline to send its
    # EMCY (master_watchdog)
    watchdog_margin: float = 0.05

    def __post_init__(self) -> None:
        if len(self.node_ids) != len(self.joint_names) or not self.node_ids:
            raise SettingsError("node_ids and joint_names must have the same, non-zero length")
        for nid in self.node_ids:
            if not 1 <= nid <= 127:
                raise SettingsError(f"node id {nid} outside 1..127")
        if self.heartbeat_window <= 0 or self.drive_heartbeat_period <= 0:
            raise SettingsError("heartbeat_window and drive_heartbeat_period must be > 0")
        if (self.sync_rate <= 0 or self.master_heartbeat_period <= 0
                or self.bus_load_window <= 0 or self.bitrate <= 0):
            raise SettingsError("sync_rate, master_heartbeat_period, bus_load_window and "
                                "bitrate must be > 0")
        if not 1 <= self.master_node_id <= 127 or self.master_node_id in self.node_ids:
            raise SettingsError(f"master_node_id {self.master_node_id} outside 1..127 or a "
                                "drive's node id")
        if not 0 < self.master_heartbeat_period < self.drive_consumer_timeout:
            raise SettingsError("master_heartbeat_period must be > 0 and below "
                                "drive_consumer_timeout")
        if self.rpdo_deadline <= 0 or self.watchdog_margin < 0:
            raise SettingsError("rpdo_deadline must be > 0 and watchdog_margin >= 0")


@dataclass(frozen=True)
class DaqSettings:
    """The DAQ link (loadcell_node's parameter names and defaults) and the check's bounds."""

    interface: str = "socketcan"
    channel: str = "can0"
    fd: bool = True
    bitrate: int = 0  # 0 = the interface's default
    data_bitrate: int = 0
    arbitration_id: int = DEFAULT_ARBITRATION_ID
    sample_rate: float = 10000.0  # Hz, nominal
    calibration_file: str = ""  # "" = config/loadcells.yaml installed with the package
    # the check's own
    seconds: float = 2.0  # s of samples read
    rate_tolerance: float = 0.01  # relative deviation of the measured rate from the nominal
    noise_limit: float = 0.3  # N RMS per cell at rest (loadcell_node's tare_max_std)
    min_headroom: float = 0.0  # N from the rest level to an ADC rail; 0 = the cell's range

    def __post_init__(self) -> None:
        if self.seconds <= 0:
            raise SettingsError("the DAQ window (seconds) must be > 0")
        if self.sample_rate <= 0:
            raise SettingsError("sample_rate must be > 0")


def config_dir() -> Path:
    """``config/`` of the installed package (the source tree's when not installed): where the
    EDS, drives.yaml and loadcells.yaml are."""
    from superb_drivers.sim.drive import default_eds_path

    return Path(default_eds_path()).parent


def _read_yaml(path: str | Path) -> dict[str, Any]:
    try:
        data = yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise SettingsError(f"cannot read {path}: {exc}") from exc
    except yaml.YAMLError as exc:
        raise SettingsError(f"{path} is not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise SettingsError(f"{path} is not a YAML mapping")
    return data


def ros_parameters(data: dict[str, Any], node_name: str) -> dict[str, Any] | None:
    """The ``ros__parameters`` of ``node_name`` in a parameters file (``/**`` applies to every
    node, a node's own section wins); None when the file has neither."""
    found = False
    out: dict[str, Any] = {}
    for key in ("/**", node_name, f"/{node_name}"):
        section = data.get(key)
        if isinstance(section, dict) and isinstance(section.get("ros__parameters"), dict):
            out.update(section["ros__parameters"])
            found = True
    return out if found else None


def _coerce(cls: type, values: dict[str, Any], source: str) -> dict[str, Any]:
    """The entries of ``values`` that are fields of ``cls``, converted to the fields' types."""
    out: dict[str, Any] = {}
    for f in fields(cls):
        if f.name not in values or values[f.name] is None:
            continue
        raw = values[f.name]
        default: Any = f.default
        try:
            if isinstance(default, tuple):
                kind = type(default[0]) if default else str
                out[f.name] = tuple(kind(v) for v in raw)
            elif isinstance(default, bool):
                if not isinstance(raw, bool):
                    raise TypeError("not a boolean")
                out[f.name] = raw
            else:
                out[f.name] = type(default)(raw)
        except (TypeError, ValueError) as exc:
            raise SettingsError(f"{source}: {f.name}: bad value {raw!r} ({exc})") from exc
    return out


def drive_settings_from_file(path: str | Path) -> DriveSettings:
    """DriveSettings from a parameters file with a ``drive_node:`` section."""
    params = ros_parameters(_read_yaml(path), "drive_node")
    if params is None:
        raise SettingsError(f"{path}: no drive_node ros__parameters")
    return DriveSettings(**_coerce(DriveSettings, params, str(path)))


def daq_settings_from_file(path: str | Path) -> DaqSettings:
    """DaqSettings from a calibration file (``loadcells:``) or a parameters file with a
    ``loadcell_node:`` section (see the module docstring)."""
    data = _read_yaml(path)
    if "loadcells" in data:
        return DaqSettings(calibration_file=str(path))
    params = ros_parameters(data, "loadcell_node")
    if params is None:
        raise SettingsError(f"{path}: neither a calibration file (loadcells:) nor "
                            "loadcell_node ros__parameters")
    values = dict(params)
    if "tare_max_std" in values:
        values.setdefault("noise_limit", values["tare_max_std"])
    return DaqSettings(**_coerce(DaqSettings, values, str(path)))
