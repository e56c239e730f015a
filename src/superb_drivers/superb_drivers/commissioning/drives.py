"""Commissioning checks of the CiA 402 drives over SDO (no ROS).

Per drive (docs/operating.md, "Commissioning check"): identity 0x1018; device type 0x1000 (low
16 bits 402); the EDS matches (vendor and product of 0x1018 against the EDS's DeviceInfo); CSP
supported (0x6502 bit 7); drive_node's PDO mapping accepted (written, read back, restored:
:mod:`.pdo`); the limits drive_node configures (software position limits 0x607D, max torque
0x6072) written, read back and restored, and 0x6080 / 0x607F (max motor speed, max profile
velocity) compared with the velocity limit when the EDS has them; heartbeat: 0x1017 set to
drive_node's period for a window and the heartbeats seen on the bus timed, then restored;
master_watchdog (:mod:`.watchdog`): the drive's heartbeat consumer and RPDO deadline stop it
when this process, as its master, falls silent. Then, for the bus: drive_node's cycle (SYNC,
RPDO1, the drives' TPDOs, heartbeats) run for a moment with the drives that passed,
OPERATIONAL but disabled, and the bus load it makes measured (:mod:`.bus_load`).

The checks other than master_watchdog leave the CiA 402 state untouched (the bus load puts the
NMT state back); master_watchdog NMT-starts the drive, enables it at rest and makes it fault,
then puts it back to SWITCH_ON_DISABLED and PRE-OPERATIONAL. Every written object is put back.
Nothing is written while another master is active on the bus (SYNC or setpoint frames seen),
and only to a drive that reports CiA 402 and matches the EDS.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from collections.abc import Callable

import can
import canopen

from superb_drivers.commissioning import pdo, watchdog
from superb_drivers.commissioning.bus_load import check_bus_load
from superb_drivers.commissioning.limits import ConfiguredLimits, configured_limits
from superb_drivers.commissioning.report import Check
from superb_drivers.commissioning.sdo import SdoFailure, sdo_read, sdo_read_u32, sdo_write
from superb_drivers.commissioning.settings import DriveSettings, config_dir
from superb_drivers.drive import cia402 as c
from superb_drivers.drive.units import INT32_MAX, INT32_MIN, nm_to_permille

CSP_BIT = 1 << 7  # 0x6502 bit 7: cyclic synchronous position
PROFILE_CIA402 = 402
MAX_MOTOR_SPEED = 0x6080  # rpm (CiA 402)
MAX_PROFILE_VELOCITY = 0x607F  # velocity units (increments/s on this rig)
QUIET_WINDOW = 0.2  # s listened for another master before anything is written
class DriveCommissioner:
    """Runs the checks on the drives of one bus (``check()``); ``bus`` stays the caller's."""

    def __init__(self, bus: can.BusABC, settings: DriveSettings) -> None:
        self.bus = bus
        self.settings = settings
        self.eds = settings.eds_path or str(config_dir() / "etel_cia402.eds")
        self.network = canopen.Network(bus)
        self.network.NOTIFIER_CYCLE = 0.1  # quick shutdown
        self._ready: list[canopen.RemoteNode] = []  # drives that passed what writes require

    def check(self) -> list[Check]:
        checks: list[Check] = []
        self.network.connect()
        try:
            free = self._bus_free()
            checks.append(free)
            try:
                limits = configured_limits(self.settings)
            except (ValueError, OSError, KeyError) as exc:
                limits = {}
                checks.append(Check("configured_limits", "drive bus", False, "not available",
                                    "model limits of params_set",
                                    f"{self.settings.params_set}: {exc}"))
            for nid, joint in zip(self.settings.node_ids, self.settings.joint_names,
                                  strict=True):
                checks.extend(self._check_drive(nid, joint, limits.get(joint),
                                                writes=free.passed))
            if free.passed:
                checks.append(check_bus_load(self.network, self.bus, self._ready,
                                             self.settings))
        finally:  # the notifier only: the bus is the caller's
            if self.network.notifier is not None:
                self.network.notifier.stop(self.network.NOTIFIER_SHUTDOWN_TIMEOUT)
        return checks

    # --- the bus ---------------------------------------------------------------------------------
    def _bus_free(self) -> Check:
        """No other master may be running (drive_node): its SYNC and setpoints would fight
        with the writes of this check."""
        seen: list[int] = []
        cobs = [0x80, *(0x200 + n for n in self.settings.node_ids)]

        def on_frame(can_id: int, data: bytearray, timestamp: float) -> None:
            seen.append(can_id)

        for cob in cobs:
            self.network.subscribe(cob, on_frame)
        time.sleep(QUIET_WINDOW)
        for cob in cobs:
            self.network.unsubscribe(cob, on_frame)
        s = self.settings
        where = f"{s.interface}:{s.channel}"
        if seen:
            ids = ", ".join(f"0x{i:03X}" for i in sorted(set(seen)))
            return Check("bus_free", "drive bus", False, f"{len(seen)} frames ({ids})",
                         "no SYNC or setpoints from another master",
                         f"another master is active on {where} (stop drive_node first); "
                         "nothing was written to the drives")
        return Check("bus_free", "drive bus", True, f"no SYNC/RPDO in {QUIET_WINDOW:.1f} s",
                     "no SYNC or setpoints from another master", f"bus {where}")

    # --- one drive -------------------------------------------------------------------------------
    def _check_drive(self, nid: int, joint: str, limits: ConfiguredLimits | None,
                     writes: bool) -> list[Check]:
        dev = f"drive {joint} (node {nid})"
        try:
            node = canopen.RemoteNode(nid, self.eds)
        except (OSError, ValueError, KeyError) as exc:
            return [Check("eds", dev, False, "not readable", "a valid EDS file",
                          f"{self.eds}: {exc}; no check of this drive was run")]
        node.sdo.RESPONSE_TIMEOUT = self.settings.sdo_timeout
        self.network.add_node(node)
        out: list[Check] = []
        try:
            ident = [sdo_read_u32(node, c.IDENTITY, k) for k in (1, 2, 3, 4)]
        except SdoFailure as exc:
            return [Check("identity", dev, False, "no answer", "0x1018 readable",
                          f"{exc}: is the drive powered, are node id {nid} and the bit rate "
                          "right? The other checks of this drive were not run")]
        vendor, product, revision, serial = ident
        out.append(Check("identity", dev, True,
                         f"vendor 0x{vendor:08X} product 0x{product:08X} revision "
                         f"0x{revision:08X} serial {serial}", "0x1018 readable"))
        out.append(self._device_type(node, dev))
        out.append(self._eds_match(node, dev, vendor, product))
        out.append(self._csp(node, dev))
        if not writes:
            return out
        if not (out[1].passed and out[2].passed):
            out.append(Check("configuration", dev, False, "not written",
                             "a CiA 402 drive matching the EDS",
                             "the PDO mapping, limit, heartbeat and master_watchdog checks "
                             "were not run: "
                             "nothing is written to a drive that is not the one the EDS "
                             "describes (see device_type / eds_match)"))
            return out
        out.append(self._pdo_mapping(node, dev))
        out.extend(self._limits(node, dev, limits))
        out.append(self._heartbeat(node, dev))
        ready = out[-1].passed and all(check.passed for check in out
                                       if check.name == "pdo_mapping")
        out.append(watchdog.check_master_watchdog(self.network, node, dev, self.settings))
        if ready:
            self._ready.append(node)  # (the bus load check runs drive_node's cycle on it)
        return out

    def _device_type(self, node: canopen.RemoteNode, dev: str) -> Check:
        expected = "CiA 402 (low 16 bits = 402)"
        try:
            dtype = sdo_read_u32(node, c.DEVICE_TYPE)
        except SdoFailure as exc:
            return Check("device_type", dev, False, "not readable", expected, str(exc))
        profile = dtype & 0xFFFF
        ok = profile == PROFILE_CIA402
        return Check("device_type", dev, ok, f"0x{dtype:08X} (profile {profile})", expected,
                     "" if ok else f"0x1000 = 0x{dtype:08X}: device profile {profile}, not "
                     "CiA 402: not a CiA 402 drive, or the wrong node id")

    def _eds_match(self, node: canopen.RemoteNode, dev: str, vendor: int, product: int
                   ) -> Check:
        info = node.object_dictionary.device_information
        ev, ep = info.vendor_number, info.product_number
        expected = (f"vendor 0x{ev:08X} product 0x{ep:08X}" if ev is not None and ep is not None
                    else "VendorNumber and ProductNumber in the EDS")
        value = f"vendor 0x{vendor:08X} product 0x{product:08X}"
        if ev is None or ep is None:
            return Check("eds_match", dev, False, value, expected,
                         f"{self.eds} has no VendorNumber/ProductNumber in [DeviceInfo]: "
                         "cannot tell whether it describes this drive")
        ok = (vendor, product) == (ev, ep)
        return Check("eds_match", dev, ok, value, expected,
                     f"EDS {self.eds}" if ok else f"0x1018 differs from the DeviceInfo of "
                     f"{self.eds}: set eds_path to the vendor's EDS of this drive")

    def _csp(self, node: canopen.RemoteNode, dev: str) -> Check:
        expected = "bit 7 (cyclic synchronous position) set"
        try:
            modes = sdo_read_u32(node, c.SUPPORTED_MODES)
        except SdoFailure as exc:
            return Check("csp_supported", dev, False, "not readable", expected, str(exc))
        ok = bool(modes & CSP_BIT)
        return Check("csp_supported", dev, ok, f"0x6502 = 0x{modes:08X}", expected,
                     "" if ok else "the drive does not offer CSP (mode 8), which drive_node "
                     "uses")

    def _pdo_mapping(self, node: canopen.RemoteNode, dev: str) -> Check:
        deadline_ms = round(self.settings.rpdo_deadline * 1000)
        expected = "drive_node's mapping accepted, read back equal, restored"
        value = ", ".join(s.describe() for s in pdo.DRIVE_NODE_PDOS)
        try:
            saved = pdo.snapshot(node)
        except (canopen.SdoAbortedError, canopen.SdoCommunicationError, KeyError) as exc:
            return Check("pdo_mapping", dev, False, value, expected,
                         f"the PDO objects cannot be read: {exc}")
        problems: list[str] = []
        try:
            pdo.write_mapping(node, deadline_ms)
            for spec in pdo.DRIVE_NODE_PDOS:
                problems += pdo.read_back(node, spec, deadline_ms)
            if problems:
                problems.insert(0, "read back differs:")
        except pdo.MappingError as exc:
            problems.append(f"PDO mapping refused: {exc}")
        except (canopen.SdoAbortedError, canopen.SdoCommunicationError) as exc:
            problems.append(f"PDO mapping not read back: {exc}")
        not_restored = pdo.restore(node, saved)
        restored = ("previous mapping restored" if not not_restored else
                    f"the previous mapping could not be restored ({'; '.join(not_restored)}); "
                    "drive_node maps its own at start-up")
        return Check("pdo_mapping", dev, not problems, value, expected,
                     " ".join([*problems, restored]) if problems else restored)

    def _limits(self, node: canopen.RemoteNode, dev: str, lim: ConfiguredLimits | None
                ) -> list[Check]:
        if lim is None:
            return [Check("limits", dev, False, "not checked", "the configured limits",
                          "no configured limits for this joint (params_set / joint_names)")]
        try:
            rated = float(sdo_read(node, c.RATED_TORQUE)) / 1000.0  # mNm -> Nm
            inc = int(sdo_read(node, c.ENCODER_RESOLUTION, 1))
            rev = int(sdo_read(node, c.ENCODER_RESOLUTION, 2))
        except SdoFailure as exc:
            return [Check("limits", dev, False, "not checked", "0x6076 and 0x608F readable",
                          str(exc))]
        if rated <= 0 or inc <= 0 or rev <= 0:
            return [Check("limits", dev, False, f"0x6076 = {rated:g} Nm, 0x608F = {inc}/{rev}",
                          "rated torque and encoder resolution > 0",
                          "the drive's units cannot be converted")]
        cpr = inc / rev / (2 * math.pi)
        want_lo = max(INT32_MIN, round(lim.position_min * cpr))
        want_hi = min(INT32_MAX, round(lim.position_max * cpr))
        want_tq = min(65535, max(0, nm_to_permille(lim.max_torque, rated)))
        out = [
            self._write_read_restore(
                node, dev, "position_limits",
                [(c.SOFTWARE_POSITION_LIMIT, 1, want_lo), (c.SOFTWARE_POSITION_LIMIT, 2, want_hi)],
                lambda v: f"[{v[0] / cpr:.4f}, {v[1] / cpr:.4f}] rad ({v[0]}, {v[1]} inc)",
                f"[{lim.position_min:.4f}, {lim.position_max:.4f}] rad as configured"),
            self._write_read_restore(
                node, dev, "max_torque", [(c.MAX_TORQUE, None, want_tq)],
                lambda v: f"{v[0]} per mille = {v[0] * rated / 1000.0:.1f} Nm",
                f"{want_tq} per mille ({lim.max_torque:.1f} Nm of the rated {rated:.1f} Nm)"),
        ]
        out += self._speed_limits(node, dev, lim, cpr)
        return out

    def _write_read_restore(self, node: canopen.RemoteNode, dev: str, name: str,
                            writes: list[tuple[int, int | None, int]],
                            show: Callable[[list[int]], str], expected: str) -> Check:
        """Write the configured values, read them back, put the previous ones back."""
        try:
            before = [int(sdo_read(node, i, s)) for i, s, _v in writes]
        except SdoFailure as exc:
            return Check(name, dev, False, "not readable", expected, str(exc))
        problem = ""
        after: list[int] = []
        try:
            for i, s, v in writes:
                sdo_write(node, i, s, v)
            after = [int(sdo_read(node, i, s)) for i, s, _v in writes]
            if after != [v for _i, _s, v in writes]:
                problem = f"the drive keeps {show(after)} after the write"
        except SdoFailure as exc:
            problem = f"refused: {exc}"
        restored = f"power-on value {show(before)} restored"
        try:
            for (i, s, _v), old in zip(writes, before, strict=True):
                sdo_write(node, i, s, old)
        except SdoFailure as exc:
            restored = f"power-on value {show(before)} not restored ({exc})"
        value = show(after) if after else "not written"
        return Check(name, dev, not problem, value, expected,
                     f"{problem}; {restored}" if problem else restored)

    def _speed_limits(self, node: canopen.RemoteNode, dev: str, lim: ConfiguredLimits,
                      cpr: float) -> list[Check]:
        """0x6080 / 0x607F, only when the EDS has them: the drive must not cap the speed below
        the master's velocity limit (else a checked profile would be clipped by the drive)."""
        out = []
        conversions = ((MAX_MOTOR_SPEED, "max_motor_speed", 2 * math.pi / 60.0, "rpm"),
                       (MAX_PROFILE_VELOCITY, "max_profile_velocity", 1.0 / cpr, "inc/s"))
        for index, name, to_rad_s, unit in conversions:
            if index not in node.object_dictionary:
                continue
            expected = f">= {lim.velocity:.2f} rad/s (velocity limit)"
            try:
                raw = float(sdo_read(node, index))
            except SdoFailure as exc:
                out.append(Check(name, dev, False, "not readable", expected, str(exc)))
                continue
            speed = raw * to_rad_s
            ok = speed >= lim.velocity
            out.append(Check(name, dev, ok, f"{raw:g} {unit} = {speed:.2f} rad/s", expected,
                             "" if ok else f"the drive limits the speed below drive_node's "
                             f"velocity_limit: lower velocity_limit or raise 0x{index:04X}"))
        return out

    def _heartbeat(self, node: canopen.RemoteNode, dev: str) -> Check:
        s = self.settings
        period_ms = max(1, round(s.drive_heartbeat_period * 1000))
        expected = (f"every {period_ms} ms, never more than "
                    f"{s.drive_heartbeat_timeout * 1000:.0f} ms apart")
        try:
            before = int(sdo_read(node, c.PRODUCER_HEARTBEAT))
        except SdoFailure as exc:
            return Check("heartbeat", dev, False, "not readable", expected, str(exc))
        # (frame timestamp, host time at reception): the frame's own stamp (socketcan: the
        # kernel's receive time; virtual bus: the send time) is not delayed by this process
        # being descheduled; an interface stamping on a clock of its own (> 1 s off) is timed
        # by reception instead
        stamps: list[tuple[float, float]] = []
        states: set[int] = set()
        lock = threading.Lock()

        def on_heartbeat(can_id: int, data: bytearray, timestamp: float) -> None:
            if len(data) == 1:
                with lock:
                    stamps.append((timestamp or 0.0, time.time()))
                    states.add(data[0] & 0x7F)

        problem = ""
        self.network.subscribe(0x700 + pdo.node_id(node), on_heartbeat)
        try:
            sdo_write(node, c.PRODUCER_HEARTBEAT, None, period_ms)
            start = time.time()  # the drive produces from its SDO response on
            time.sleep(s.heartbeat_window)
            end = time.time()
        except SdoFailure as exc:
            problem = f"0x1017 refused: {exc}"
            start = end = time.time()
        finally:
            self.network.unsubscribe(0x700 + pdo.node_id(node), on_heartbeat)
        restored = f"0x1017 = {before} ms at power-on, restored"
        try:
            sdo_write(node, c.PRODUCER_HEARTBEAT, None, before)
        except SdoFailure as exc:
            restored = f"0x1017 = {before} ms at power-on, not restored ({exc})"
        with lock:
            own_clock = any(abs(frame - rx) > 1.0 for frame, rx in stamps)
            seen = sorted(t for t in (rx if own_clock else frame for frame, rx in stamps)
                          if start <= t <= end)
            nmt = sorted(states)
        if problem:
            return Check("heartbeat", dev, False, "not produced", expected,
                         f"{problem}; {restored}")
        edges = [start, *seen, end]
        gaps = [b - a for a, b in itertools.pairwise(edges)]
        worst = max(gaps)
        intervals = sorted(b - a for a, b in itertools.pairwise(seen))
        median = intervals[len(intervals) // 2] if intervals else float("nan")
        value = (f"{len(seen)} in {end - start:.2f} s, median {median * 1000:.1f} ms, "
                 f"longest gap {worst * 1000:.1f} ms")
        ok = len(seen) >= 2 and worst <= s.drive_heartbeat_timeout
        states_text = ", ".join(_NMT_NAMES.get(v, str(v)) for v in nmt) or "none"
        detail = f"NMT state {states_text}; {restored}"
        if not ok:
            detail = (f"heartbeats missing: drive_node would stop this drive after "
                      f"{s.drive_heartbeat_timeout * 1000:.0f} ms without one; {detail}")
        return Check("heartbeat", dev, ok, value, expected, detail)


_NMT_NAMES = {0: "boot-up", 4: "STOPPED", 5: "OPERATIONAL", 127: "PRE-OPERATIONAL"}


def check_drives(bus: can.BusABC, settings: DriveSettings) -> list[Check]:
    """All drive checks on an open bus (the caller keeps and closes it)."""
    return DriveCommissioner(bus, settings).check()
