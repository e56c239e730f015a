"""The commissioning check (``ros2 run superb_drivers commission``), no ROS: one module per
device kind, :mod:`.drives` (CiA 402 drives over SDO (:mod:`.sdo`), against the limits
drive_node configures (:mod:`.limits`), with :mod:`.pdo` for drive_node's PDO
mapping, :mod:`.watchdog` for the drives' own guards against a silent master (its tools in
:mod:`.drive_probe`) and
:mod:`.bus_load` for the load drive_node's cycle makes on the bus) and :mod:`.daq` (the
load-cell DAQ through the production backend and pipeline), the results in
:mod:`.report`, the configuration in :mod:`.settings`, simulated devices for ``--sim`` in
:mod:`.sim`, the command line in :mod:`.cli`. See docs/operating.md.

The public API is :data:`__all__` (``from superb_drivers.commissioning import check_drives,
...``), loaded on first use (PEP 562 ``__getattr__``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from superb_drivers.lazy import lazy_exports

if TYPE_CHECKING:
    from superb_drivers.commissioning.bus_load import check_bus_load
    from superb_drivers.commissioning.daq import (
        KnownLoad,
        check_daq,
        known_load_checks,
        make_backend,
    )
    from superb_drivers.commissioning.drives import check_drives
    from superb_drivers.commissioning.limits import ConfiguredLimits, configured_limits
    from superb_drivers.commissioning.report import Check, all_passed, failures, to_json, to_table
    from superb_drivers.commissioning.settings import (
        DaqSettings,
        DriveSettings,
        SettingsError,
        config_dir,
        daq_settings_from_file,
        drive_settings_from_file,
    )
    from superb_drivers.commissioning.sim import SimulatedDevices
    from superb_drivers.commissioning.watchdog import check_master_watchdog

_HOME = {
    "ConfiguredLimits": "limits",
    "check_drives": "drives",
    "configured_limits": "limits",
    "check_master_watchdog": "watchdog",
    "check_bus_load": "bus_load",
    "KnownLoad": "daq",
    "check_daq": "daq",
    "known_load_checks": "daq",
    "make_backend": "daq",
    "Check": "report",
    "all_passed": "report",
    "failures": "report",
    "to_json": "report",
    "to_table": "report",
    "DaqSettings": "settings",
    "DriveSettings": "settings",
    "SettingsError": "settings",
    "config_dir": "settings",
    "daq_settings_from_file": "settings",
    "drive_settings_from_file": "settings",
    "SimulatedDevices": "sim",
}

__all__ = [
    "Check",
    "ConfiguredLimits",
    "DaqSettings",
    "DriveSettings",
    "KnownLoad",
    "SettingsError",
    "SimulatedDevices",
    "all_passed",
    "check_bus_load",
    "check_daq",
    "check_drives",
    "check_master_watchdog",
    "config_dir",
    "configured_limits",
    "daq_settings_from_file",
    "drive_settings_from_file",
    "failures",
    "known_load_checks",
    "make_backend",
    "to_json",
    "to_table",
]


__getattr__, __dir__ = lazy_exports(__name__, _HOME)
