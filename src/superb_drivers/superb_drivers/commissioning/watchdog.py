"""The ``master_watchdog`` check: a silent master stops the drive, proven on the drive itself.

drive_node relies on the drives' own guards to stop the rig when the master dies (docs/drives.md,
"Safety and limits"): the heartbeat consumer 0x1016 and the RPDO deadline (RPDO1 event timer,
0x1400 sub 5), both with the abort connection option 0x6007 = 1 (fault) and the fault reaction
0x605E = 2. :func:`check_master_watchdog` configures one drive as drive_node does and makes this
process the master that falls silent:

1. heartbeat consumer: 0x1016 sub 1 = ``master_node_id`` << 16 | ``drive_consumer_timeout`` ms,
   0x6007 = 1, 0x605E = 2; the master heartbeat (COB-ID 0x700 + ``master_node_id``, 1 byte
   0x05) produced from this process every ``master_heartbeat_period``; NMT start; the heartbeat
   stopped. Passes when the drive's EMCY 0x8130 comes within ``drive_consumer_timeout`` +
   ``watchdog_margin`` of the last heartbeat sent and the statusword then shows FAULT (or
   FAULT_REACTION_ACTIVE).
2. RPDO deadline (after FAULT_RESET, heartbeat on): CSP (0x6060 = 8), 0x1006 / 0x60C2 =
   :data:`SYNC_PERIOD`, RPDO1 mapped as drive_node maps it (event timer = ``rpdo_deadline``);
   the drive enabled at rest: RPDO1 carries the drive's actual position as the target and a
   torque offset of 0, with SYNC, for :data:`HOLD_TIME`; then the RPDOs stop (SYNC and heartbeat
   go on). Passes when EMCY 0x8250 comes within ``rpdo_deadline`` + ``watchdog_margin`` of the
   last RPDO sent and the statusword shows FAULT (or FAULT_REACTION_ACTIVE).

Both times (last frame sent to the EMCY received, host clock) are reported. Nothing moves: the
only target ever sent is the position the drive holds. The caller runs it only on a free bus and
a drive that matches the EDS (``drives.DriveCommissioner``); the drive must be found neither
enabled nor in FAULT. Afterwards the drive is put back as far as possible: FAULT_RESET, disable
voltage (SWITCH_ON_DISABLED), NMT PRE-OPERATIONAL, then every object written restored to the
value read before (0x1016 while the heartbeat still runs, so that the restored consumer does not
fault the drive); what could not be put back is named in the detail.
"""

from __future__ import annotations

import contextlib
import math
import struct
import threading
import time
from collections.abc import Callable, Iterator

import canopen

from superb_drivers.commissioning import pdo
from superb_drivers.commissioning.drive_probe import (
    EmcyLog,
    Periodic,
    Phase,
    WatchdogAbort,
    read,
    state_of,
    wait_state,
    write,
)
from superb_drivers.commissioning.report import Check
from superb_drivers.commissioning.sdo import object_name
from superb_drivers.commissioning.settings import DriveSettings
from superb_drivers.drive import cia402 as c
from superb_drivers.drive.cia402 import State

SYNC_PERIOD = 0.01  # s, SYNC and RPDO1 period while the drive is enabled (written to 0x1006)
HOLD_TIME = 0.3  # s of RPDO1 + SYNC with the drive enabled before the RPDOs stop
SETTLE_PERIODS = 3  # master heartbeats sent before the drive is NMT-started
STATE_TIMEOUT = 2.0  # s for a drive to reach a CiA 402 state (fault reaction ramp included)
HEARTBEAT_OPERATIONAL = 0x05
NMT_START, NMT_PRE_OPERATIONAL = 0x01, 0x80
RPDO1 = next(s for s in pdo.DRIVE_NODE_PDOS if s.name == "RPDO1")
RPDO1_PAYLOAD = struct.Struct("<ih")  # target position 0x607A, torque offset 0x60B2

# (index, sub, what) of the objects written and restored, besides RPDO1's
CONFIG_OBJECTS: tuple[tuple[int, int | None, str], ...] = (
    (c.CONSUMER_HEARTBEAT, 1, "consumer heartbeat"),
    (c.ABORT_CONNECTION_OPTION, None, "abort connection option"),
    (c.FAULT_REACTION_OPTION, None, "fault reaction option"),
    (c.MODES_OF_OPERATION, None, "modes of operation"),
    (c.COMM_CYCLE_PERIOD, None, "communication cycle period"),
    (c.INTERPOLATION_PERIOD, 1, "interpolation period"),
    (c.INTERPOLATION_PERIOD, 2, "interpolation period index"),
)


class MasterWatchdog:
    """The check on one drive (module docstring); ``run()`` returns its :class:`Check`."""

    def __init__(self, network: canopen.Network, node: canopen.RemoteNode, device: str,
                 settings: DriveSettings) -> None:
        self.network = network
        self.node = node
        self.nid = pdo.node_id(node)
        self.device = device
        self.s = settings
        self.emcy = EmcyLog()
        self.saved: dict[tuple[int, int | None], int] = {}
        self.saved_pdo: pdo.Snapshot | None = None
        self.notes: list[str] = []  # configuration the drive did not take
        self.heartbeat: Periodic | None = None
        self.cyclic: Periodic | None = None
        self._rpdo_on = threading.Event()
        self._target = 0
        self.moved: float | None = None  # rad between the held target and the position
        self.changed = False  # something was written: put back
        self.written: set[tuple[int, int | None]] = set()  # objects the drive took

    # --- settings --------------------------------------------------------------------------------
    @property
    def consumer_ms(self) -> int:
        return max(1, round(self.s.drive_consumer_timeout * 1000))

    @property
    def deadline_ms(self) -> int:
        return max(1, round(self.s.rpdo_deadline * 1000))

    def expected(self) -> str:
        m = self.s.watchdog_margin
        return (f"EMCY 0x8130 + FAULT <= {(self.s.drive_consumer_timeout + m) * 1000:.0f} ms "
                f"after the last heartbeat, EMCY 0x8250 + FAULT <= "
                f"{(self.s.rpdo_deadline + m) * 1000:.0f} ms after the last RPDO1")

    def wanted(self) -> dict[tuple[int, int | None], int]:
        return {
            (c.CONSUMER_HEARTBEAT, 1): (self.s.master_node_id << 16) | self.consumer_ms,
            (c.ABORT_CONNECTION_OPTION, None): 1,
            (c.FAULT_REACTION_OPTION, None): c.FAULT_REACTION_QUICK_STOP_RAMP,
            (c.MODES_OF_OPERATION, None): c.MODE_CSP,
            (c.COMM_CYCLE_PERIOD, None): round(SYNC_PERIOD * 1e6),
            (c.INTERPOLATION_PERIOD, 1): round(SYNC_PERIOD * 1e3),
            (c.INTERPOLATION_PERIOD, 2): -3,
        }

    # --- the check -------------------------------------------------------------------------------
    def run(self) -> Check:
        cob = 0x80 + self.nid
        self.network.subscribe(cob, self.emcy.on_frame)
        phases: list[Phase] = []
        problem = ""
        try:
            self._prepare()
            phases.append(self._heartbeat_phase())
            self._clear_fault()
            phases.append(self._rpdo_phase())
        except WatchdogAbort as exc:
            problem = str(exc)
        finally:
            leftovers = self._put_back()
            self.network.unsubscribe(cob, self.emcy.on_frame)
        value = ", ".join(p.value() for p in phases) or "not run"
        problems = [p.problem() for p in phases if not p.passed]
        if problem:
            problems.append(problem)
        if self.notes:
            problems.append("not taken by the drive: " + "; ".join(self.notes))
        passed = not problems and len(phases) == 2
        put_back = ", ".join(["FAULT_RESET", "SWITCH_ON_DISABLED", "PRE-OPERATIONAL",
                              *(object_name(i, s) for i, s in self.saved if (i, s) in self.written),
                              "RPDO1"])
        restored = ("Nothing was written to the drive." if not self.changed else
                    f"Put back: {put_back}." if not leftovers else
                    "Not put back: " + "; ".join(leftovers) + ".")
        states = "".join(f"{p.name} stopped: {p.state.value}. " for p in phases)
        held = ("" if self.moved is None else
                f"Held at rest: {self.moved:.2e} rad from the target after {HOLD_TIME:g} s "
                f"enabled. ")
        detail = " ".join([*(f"{p[0].upper()}{p[1:]}." for p in problems),
                           states + held + restored])
        return Check("master_watchdog", self.device, passed, value, self.expected(), detail)

    def _prepare(self) -> None:
        """Refuse a drive found enabled or in FAULT; save, then write the configuration."""
        found = state_of(self.node)
        if found in (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE) or c.is_fault(found):
            raise WatchdogAbort(f"the drive is {found.value}: the check runs only on a drive "
                                "that is neither enabled nor in FAULT (clear it first)")
        for index, sub, _what in CONFIG_OBJECTS:
            self.saved[(index, sub)] = read(self.node, index, sub)
        try:
            self.saved_pdo = pdo.snapshot(self.node, (RPDO1,))
        except (canopen.SdoAbortedError, canopen.SdoCommunicationError, KeyError) as exc:
            raise WatchdogAbort(f"RPDO1 not readable: {exc}") from exc
        self.changed = True
        for (index, sub), value in self.wanted().items():
            text = f"0x{value:08X}" if index == c.CONSUMER_HEARTBEAT else str(value)
            try:
                write(self.node, index, sub, value)
            except WatchdogAbort as exc:
                self.notes.append(f"{object_name(index, sub)} = {text} refused ({exc})")
                continue
            self.written.add((index, sub))
            got = read(self.node, index, sub)
            if got != value:
                self.notes.append(f"{object_name(index, sub)} = {text} read back as {got}")
        try:
            pdo.write_mapping(self.node, self.deadline_ms, (RPDO1,))
        except pdo.MappingError as exc:
            raise WatchdogAbort(f"RPDO1 not mapped: {exc}") from exc
        for index, sub, what in CONFIG_OBJECTS[:2]:
            got = read(self.node, index, sub)
            text = f"0x{got:08X}" if index == c.CONSUMER_HEARTBEAT else str(got)
            self.notes_if_off(index, sub, what, got, text)

    def notes_if_off(self, index: int, sub: int | None, what: str, got: int, text: str) -> None:
        """Name in the detail a guard the drive keeps switched off."""
        if index == c.CONSUMER_HEARTBEAT and not got & 0xFFFF:
            self.notes.append(f"{object_name(index, sub)} = {text}: {what} off")
        elif index == c.ABORT_CONNECTION_OPTION and got == 0:
            self.notes.append(f"{object_name(index, sub)} = 0: no reaction to a lost master")

    def _send_heartbeat(self) -> bool:
        self.network.send_message(0x700 + self.s.master_node_id, bytes([HEARTBEAT_OPERATIONAL]))
        return True

    def _start_heartbeat(self) -> None:
        """Produce the master heartbeat; returns once SETTLE_PERIODS of them are sent."""
        period = self.s.master_heartbeat_period
        self.heartbeat = Periodic(period, self._send_heartbeat, f"watchdog-hb-{self.nid}")
        self.heartbeat.start().wait_cycles(SETTLE_PERIODS, 1.0 + SETTLE_PERIODS * period)

    def _stop_heartbeat(self) -> float:
        hb, self.heartbeat = self.heartbeat, None
        last = hb.stop() if hb is not None else None
        return time.time() if last is None else last

    def _heartbeat_phase(self) -> Phase:
        phase = Phase("Heartbeat", "heartbeat", c.EMCY_HEARTBEAT,
                      self.s.drive_consumer_timeout + self.s.watchdog_margin)
        self._start_heartbeat()
        self.node.nmt.send_command(NMT_START)
        time.sleep(SETTLE_PERIODS * self.s.master_heartbeat_period)  # the drive runs, watched
        last = self._stop_heartbeat()
        self._observe(phase, last)
        return phase

    def _observe(self, phase: Phase, last: float) -> None:
        """Wait for ``phase``'s EMCY after ``last``, then for the fault state."""
        at = self.emcy.wait_for(phase.code, last, phase.bound + 0.5)
        phase.delay = None if at is None else max(0.0, at - last)
        phase.state = wait_state(self.node, c.is_fault, 0.2 if at is not None else 0.0)
        phase.other = [k for k in self.emcy.codes_since(last) if k != phase.code]

    def _clear_fault(self) -> None:
        """FAULT_RESET (rising edge of bit 7) once the fault reaction is over; SWITCH_ON_DISABLED
        (WatchdogAbort when it is not reached)."""
        state = wait_state(self.node, lambda s: s != State.FAULT_REACTION_ACTIVE, STATE_TIMEOUT)
        if state == State.FAULT:
            write(self.node, c.CONTROLWORD, None, c.CMD_DISABLE_VOLTAGE)
            write(self.node, c.CONTROLWORD, None, c.CMD_FAULT_RESET)
        write(self.node, c.CONTROLWORD, None, c.CMD_DISABLE_VOLTAGE)
        state = wait_state(self.node, lambda s: s == State.SWITCH_ON_DISABLED, STATE_TIMEOUT)
        if state != State.SWITCH_ON_DISABLED:
            raise WatchdogAbort(f"the drive stays {state.value} after FAULT_RESET")

    def _send_cyclic(self) -> bool:
        sent_rpdo = self._rpdo_on.is_set()
        if sent_rpdo:
            self.network.send_message(RPDO1.cob_base + self.nid,
                                      RPDO1_PAYLOAD.pack(self._target, 0))
        self.network.send_message(0x80, b"")
        return sent_rpdo

    def _rpdo_phase(self) -> Phase:
        phase = Phase("RPDO1", "RPDO1", c.EMCY_RPDO_TIMEOUT,
                      self.s.rpdo_deadline + self.s.watchdog_margin)
        self._start_heartbeat()
        self.node.nmt.send_command(NMT_START)
        counts_per_rad = max(1, read(self.node, c.ENCODER_RESOLUTION, 1)) / max(
            1, read(self.node, c.ENCODER_RESOLUTION, 2)) / (2 * math.pi)
        self._target = read(self.node, c.POSITION_ACTUAL)  # hold where the drive is
        write(self.node, c.TARGET_POSITION, None, self._target)
        write(self.node, c.TORQUE_OFFSET, None, 0)
        self._rpdo_on.set()
        self.cyclic = Periodic(SYNC_PERIOD, self._send_cyclic, f"watchdog-sync-{self.nid}").start()
        for cw, goal in ((c.CMD_SHUTDOWN, State.READY_TO_SWITCH_ON),
                         (c.CMD_SWITCH_ON, State.SWITCHED_ON),
                         (c.CMD_ENABLE_OPERATION, State.OPERATION_ENABLED)):
            write(self.node, c.CONTROLWORD, None, cw)
            state = wait_state(self.node, self._reached(goal), STATE_TIMEOUT)
            if state != goal:
                raise WatchdogAbort(f"not enabled: the drive went {state.value} instead of "
                                    f"{goal.value} (controlword 0x{cw:04X})")
        time.sleep(HOLD_TIME)  # enabled, holding, RPDO1 and SYNC every SYNC_PERIOD
        if state_of(self.node) != State.OPERATION_ENABLED:
            raise WatchdogAbort(f"the drive left OPERATION_ENABLED while RPDO1 came every "
                                f"{SYNC_PERIOD * 1000:.0f} ms (EMCY: "
                                f"{', '.join(f'0x{k:04X}' for k, _t in self.emcy.frames)})")
        self.moved = abs(read(self.node, c.POSITION_ACTUAL) - self._target) / counts_per_rad
        self._rpdo_on.clear()
        # a cycle may have been sending RPDO1 as the flag was cleared: the last one is known
        # once the next cycle (SYNC only) is done
        self.cyclic.wait_cycles(2, 1.0)
        self._observe(phase, self.cyclic.last or time.time())
        return phase

    @staticmethod
    def _reached(goal: State) -> Callable[[State], bool]:
        def accept(state: State) -> bool:
            return state == goal or c.is_fault(state)
        return accept

    # --- afterwards ------------------------------------------------------------------------------
    def _put_back(self) -> list[str]:
        """Everything the check changed, put back as far as possible; what was not."""
        failed: list[str] = []
        if not self.changed:
            return failed
        self._rpdo_on.clear()
        # SYNC goes on (without RPDO1) until the drive is disabled: a fault reaction ramp
        # ends, and the simulated drives' plant only steps at SYNC
        with self._step(failed, "SWITCH_ON_DISABLED"):
            self._clear_fault()
        if self.cyclic is not None:
            self.cyclic.stop()
            self.cyclic = None
        with self._step(failed, "NMT PRE-OPERATIONAL"):
            self.node.nmt.send_command(NMT_PRE_OPERATIONAL)
        # 0x1016 first, while our heartbeat (if running) still runs: a consumer restored
        # with a time then cannot fault the drive for the heartbeat stopping after it
        for (index, sub), value in self.saved.items():
            if (index, sub) not in self.written:
                continue
            with self._step(failed, f"{object_name(index, sub)} = {value}"):
                write(self.node, index, sub, value)
        self._stop_heartbeat()
        if self.saved_pdo is not None:
            failed += pdo.restore(self.node, self.saved_pdo, (RPDO1,))
        with self._step(failed, "SWITCH_ON_DISABLED at the end"):
            state = state_of(self.node)
            if state != State.SWITCH_ON_DISABLED:
                raise WatchdogAbort(f"the drive is {state.value}")
        return failed

    @contextlib.contextmanager
    def _step(self, failed: list[str], what: str) -> Iterator[None]:
        try:
            yield
        except (WatchdogAbort, canopen.SdoAbortedError, canopen.SdoCommunicationError) as exc:
            failed.append(f"{what} ({exc})")


def check_master_watchdog(network: canopen.Network, node: canopen.RemoteNode, device: str,
                          settings: DriveSettings) -> Check:
    """The ``master_watchdog`` check of one drive (module docstring)."""
    return MasterWatchdog(network, node, device, settings).run()
