"""``ros2 run superb_drivers commission``: the commissioning check of the drives and the DAQ.

Reads the bus settings and limits from the drive_node and load-cell configuration files (flags
override them), runs :mod:`.drives` and :mod:`.daq`, prints a PASS/FAIL table (``--json``: one
JSON object) and exits 1 when a check failed, 2 on a bad argument or configuration file.
``--sim`` runs the same checks against simulated devices in this process (:mod:`.sim`;
``--as-built`` builds the simulated cells from overlays). ``--known-load FX FY MZ`` adds the
known-load checks of the cells (:class:`.daq.KnownLoad`): the operator is asked to put the load
on and take it off (with ``--sim`` the simulated DAQ does); ``--rest-n`` gives the cells' rest
levels at calibration for the offset check (with ``--sim``: the simulated pre-tension).
Not a ROS node: it talks to the buses directly, with drive_node and loadcell_node stopped.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from superb_drivers.commissioning.report import Check, all_passed, to_json, to_table
from superb_drivers.commissioning.settings import (
    DaqSettings,
    DriveSettings,
    SettingsError,
    config_dir,
    daq_settings_from_file,
    drive_settings_from_file,
)

# flag -> settings field (None values are not given: the file's value stays)
DRIVE_FLAGS = {"interface": "interface", "channel": "channel", "bitrate": "bitrate",
               "node_ids": "node_ids", "joint_names": "joint_names", "eds": "eds_path",
               "sdo_timeout": "sdo_timeout", "heartbeat_window": "heartbeat_window",
               "watchdog_margin": "watchdog_margin"}
DAQ_FLAGS = {"daq_interface": "interface", "daq_channel": "channel", "daq_fd": "fd",
             "daq_bitrate": "bitrate", "daq_data_bitrate": "data_bitrate",
             "daq_arbitration_id": "arbitration_id", "sample_rate": "sample_rate",
             "calibration_file": "calibration_file", "daq_seconds": "seconds",
             "rate_tolerance": "rate_tolerance", "noise_limit": "noise_limit",
             "min_headroom": "min_headroom"}


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog="commission",
        description="Commissioning check of the Super-B drives (CiA 402 over CANopen) and "
                    "load-cell DAQ: identity, device type, EDS, CSP, PDO mapping, limits and "
                    "heartbeat of every drive and that a silent master stops it (heartbeat "
                    "consumer, RPDO deadline); link, sample rate, counter continuity, "
                    "calibration, noise floor and saturation headroom of the DAQ (with "
                    "--known-load: each cell's gain and offset). Prints a "
                    "PASS/FAIL table and exits 1 when a check fails. Run it with drive_node "
                    "and loadcell_node stopped and the rig at rest: master_watchdog enables "
                    "each drive at rest and lets it fault; the drives are left disabled, "
                    "PRE-OPERATIONAL, with their objects restored. See docs/operating.md.")
    ap.add_argument("--drives-config", metavar="FILE",
                    help="drive_node parameters file (default: config/drives.yaml installed "
                         "with the package)")
    ap.add_argument("--loadcells-config", metavar="FILE",
                    help="calibration file (loadcells:) or loadcell_node parameters file "
                         "(default: config/loadcells.yaml installed with the package)")
    ap.add_argument("--no-drives", action="store_true", help="skip the drive checks")
    ap.add_argument("--no-daq", action="store_true", help="skip the DAQ checks")
    ap.add_argument("--sim", action="store_true",
                    help="check simulated drives and DAQ started in this process on private "
                         "virtual channels (overrides the bus options)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--verbose", "-v", action="store_true",
                    help="print the detail of every check, not only of the failed ones")
    d = ap.add_argument_group("drive bus (override --drives-config)")
    d.add_argument("--interface", help="python-can interface (socketcan, pcan, ...)")
    d.add_argument("--channel", help="python-can channel (can0, ...)")
    d.add_argument("--bitrate", type=int, help="bit/s")
    d.add_argument("--node-ids", type=int, nargs="+", metavar="ID",
                   help="CANopen node ids, in joint order")
    d.add_argument("--joint-names", nargs="+", metavar="NAME", help="joint names, in order")
    d.add_argument("--eds", help="EDS file of the drives")
    d.add_argument("--sdo-timeout", type=float, metavar="S", help="SDO response timeout, s")
    d.add_argument("--heartbeat-window", type=float, metavar="S",
                   help="s the drive heartbeats are watched (default 0.5)")
    d.add_argument("--watchdog-margin", type=float, metavar="S",
                   help="s a drive may take beyond its consumer time / RPDO deadline to "
                        "fault (master_watchdog, default 0.05)")
    q = ap.add_argument_group("DAQ (override --loadcells-config)")
    q.add_argument("--daq-interface", help="python-can interface of the DAQ link")
    q.add_argument("--daq-channel", help="python-can channel of the DAQ link")
    q.add_argument("--daq-fd", action=argparse.BooleanOptionalAction, default=None,
                   help="open the DAQ bus in CAN FD mode (default: on)")
    q.add_argument("--daq-bitrate", type=int, help="arbitration bit rate, bit/s (0: default)")
    q.add_argument("--daq-data-bitrate", type=int, help="CAN FD data bit rate, bit/s")
    q.add_argument("--daq-arbitration-id", type=lambda s: int(s, 0), metavar="ID",
                   help="CAN id of the DAQ's frames (default 0x0A0)")
    q.add_argument("--sample-rate", type=float, metavar="HZ", help="nominal rate, Hz")
    q.add_argument("--calibration-file", metavar="FILE", help="calibration YAML file")
    q.add_argument("--daq-seconds", type=float, metavar="S",
                   help="s of samples read (default 2)")
    q.add_argument("--rate-tolerance", type=float, metavar="FRACTION",
                   help="allowed relative deviation of the sample rate (default 0.01)")
    q.add_argument("--noise-limit", type=float, metavar="N",
                   help="max RMS noise per cell at rest, N (default 0.3)")
    q.add_argument("--min-headroom", type=float, metavar="N",
                   help="min force from the rest level to an ADC rail, N (default: the "
                        "cell's range)")
    q.add_argument("--known-load", type=float, nargs=3, metavar=("FX", "FY", "MZ"),
                   help="known-load check of the cells: a static load of Fx, Fy (N), Mz (N m) "
                        "about the load-cell reference point, put on when asked; each cell's "
                        "change against the calibration's prediction (gain error)")
    q.add_argument("--rest-n", type=float, nargs=3, metavar=("Y", "X_LOW", "X_HIGH"),
                   help="with --known-load: the cells' untared rest levels at calibration, N "
                        "(offset check; --sim: the simulated rods' pre-tension)")
    q.add_argument("--as-built", metavar="OVERLAYS",
                   help="with --sim: the simulated cells of these as-built overlays (names or "
                        "paths, comma-separated; their cell_gains, cell_offsets_n, lever arm)")
    return ap.parse_args(list(argv))


def _overrides(ns: argparse.Namespace, flags: dict[str, str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for flag, name in flags.items():
        value = getattr(ns, flag)
        if value is not None:
            out[name] = tuple(value) if isinstance(value, list) else value
    return out


def load_settings(ns: argparse.Namespace) -> tuple[DriveSettings, DaqSettings]:
    """The files' settings with the flags on top (SettingsError when unusable)."""
    drives_file = ns.drives_config or config_dir() / "drives.yaml"
    drive = (drive_settings_from_file(drives_file) if Path(drives_file).is_file()
             or ns.drives_config else DriveSettings())
    cells_file = ns.loadcells_config or config_dir() / "loadcells.yaml"
    daq = (daq_settings_from_file(cells_file) if ns.loadcells_config or Path(cells_file).is_file()
           else DaqSettings())
    try:
        return (replace(drive, **_overrides(ns, DRIVE_FLAGS)),
                replace(daq, **_overrides(ns, DAQ_FLAGS)))
    except (TypeError, ValueError) as exc:
        raise SettingsError(str(exc)) from exc


def run_drive_checks(settings: DriveSettings) -> list[Check]:
    """Open the drive bus as drive_node does (``drive.bus.make_bus``) and check the drives."""
    import can

    from superb_drivers.commissioning.drives import check_drives
    from superb_drivers.drive.bus import make_bus

    where = f"{settings.interface}:{settings.channel}"
    try:
        bus = make_bus(settings.interface, settings.channel, settings.bitrate)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        return [Check("bus", "drive bus", False, "not opened", f"{where} open",
                      f"{exc}: is the interface up (ip link set {settings.channel} up type "
                      f"can bitrate {settings.bitrate})?")]
    try:
        return check_drives(bus, settings)
    finally:
        bus.shutdown()


def run_daq_checks(settings: DaqSettings, known_load: Any = None) -> list[Check]:
    """Open the DAQ link as loadcell_node does (``loadcell.backend.CanFdDaq``) and check it
    (``known_load``: a :class:`.daq.KnownLoad`, or None)."""
    from superb_drivers.commissioning.daq import check_daq, make_backend

    return check_daq(make_backend(settings), settings, known_load)


def run_checks(drive: DriveSettings | None, daq: DaqSettings | None,
               known_load: Any = None) -> list[Check]:
    """The drive checks then the DAQ checks (None: skipped)."""
    checks: list[Check] = []
    if drive is not None:
        checks += run_drive_checks(drive)
    if daq is not None:
        checks += run_daq_checks(daq, known_load)
    return checks


def operator_known_load(ns: argparse.Namespace) -> Any:
    """The :class:`.daq.KnownLoad` of ``--known-load`` on the real rig: the operator puts it
    on and takes it off when asked (stdin)."""
    from superb_drivers.commissioning.daq import KnownLoad

    fx, fy, mz = ns.known_load

    def ask(what: str) -> None:
        print(f"commission: {what}, then press Enter", file=sys.stderr, flush=True)
        sys.stdin.readline()

    return KnownLoad(
        wrench=(fx, fy, mz),
        apply=lambda: ask(f"put the known load on (Fx {fx:g} N, Fy {fy:g} N, Mz {mz:g} N m "
                          "about the load-cell reference point) and let it hang still"),
        remove=lambda: ask("take the known load off"),
        rest_n=None if ns.rest_n is None else tuple(ns.rest_n))


def main(argv: Sequence[str] | None = None) -> int:
    ns = parse_args(sys.argv[1:] if argv is None else argv)
    if ns.no_drives and ns.no_daq:
        print("commission: nothing to check (--no-drives and --no-daq)", file=sys.stderr)
        return 2
    try:
        drive, daq = load_settings(ns)
    except SettingsError as exc:
        print(f"commission: {exc}", file=sys.stderr)
        return 2
    want_drive = None if ns.no_drives else drive
    want_daq = None if ns.no_daq else daq
    if ns.sim:
        from superb_drivers.commissioning.sim import SimulatedDevices

        with SimulatedDevices(drive.node_ids, drive.eds_path or None, drives=not ns.no_drives,
                              daq=not ns.no_daq, as_built=ns.as_built) as devices:
            load = None
            if ns.known_load is not None and want_daq is not None:
                load = devices.known_load(tuple(ns.known_load))
                if ns.rest_n is not None:
                    load = replace(load, rest_n=tuple(ns.rest_n))
            checks = run_checks(
                None if want_drive is None else devices.drive_settings(want_drive),
                None if want_daq is None else devices.daq_settings(want_daq), load)
    else:
        if ns.as_built:
            print("commission: --as-built needs --sim", file=sys.stderr)
            return 2
        checks = run_checks(want_drive, want_daq,
                            None if ns.known_load is None else operator_known_load(ns))
    print(to_json(checks) if ns.json else to_table(checks, verbose=ns.verbose))
    return 0 if all_passed(checks) else 1


if __name__ == "__main__":
    sys.exit(main())
