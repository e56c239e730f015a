"""The bus load check of the commissioning: drive_node's cycle run for a moment on the bus it
will use, and the load it makes measured (no ROS).

drive_node is stopped while ``commission`` runs, so its traffic is made here, as drive_node
makes it: every drive gets drive_node's PDO mapping (:mod:`.pdo`) and heartbeat period, goes
OPERATIONAL (NMT start), and for ``bus_load_window`` s the check sends, at ``sync_rate``, one
RPDO1 per drive (its own position as the target, no torque offset: the drives stay disabled,
so nothing moves) and then the SYNC, which the drives answer with their TPDOs. Every frame the
check's bus sends and receives is timed (:mod:`superb_drivers.drive.bus_load`: exact bit
stuffing, arbitration) and the busy fraction of each SYNC cycle reported (p50, p99, max), the
mean load at the nominal SYNC period (this host's SYNC loop is less punctual than drive_node's
cyclic process: a late cycle does not lower it), and that mean with every frame at its
worst-case stuffing.
drive_node's own heartbeat is not sent (a drive that consumes it would take its end for a lost
master): its frames are added to the mean by computation; so are the drives' heartbeats, at the
period drive_node gives them (a heartbeat is timed by the drive's clock, not by the SYNCs: the
heartbeats that fell into a window this host stretched by running late made the mean depend on
the host's load). Then each drive goes back to the NMT
state its heartbeats showed before (pre-operational when none did), and the mapping and
heartbeat period are restored.

The check passes when the mean, master heartbeat included, is at most ``bus_load_limit`` of
the bus (0.5: the budget of docs/drives.md, "The bus: frames, rates and load").
"""

from __future__ import annotations

import time

import can
import canopen

from superb_drivers.commissioning import pdo
from superb_drivers.commissioning.report import Check
from superb_drivers.commissioning.settings import DriveSettings
from superb_drivers.drive import cia402 as c
from superb_drivers.drive.bus_load import load_of, meter_bus
from superb_drivers.drive.bus_timing import SYNC_COB_ID, frame_bits
from superb_drivers.drive.configure import RPDO1

NMT_START, NMT_STOP, NMT_PRE_OPERATIONAL = 0x01, 0x02, 0x80
# NMT state a drive's heartbeat showed -> the command that puts it back
_BACK_TO = {"OPERATIONAL": NMT_START, "STOPPED": NMT_STOP}
SETTLE_CYCLES = 20  # cycles run before the measurement (the drives' first answers)
HEARTBEAT_IDS = range(0x701, 0x780)  # the drives' heartbeats (CiA 301: 0x700 + node id)


def _restore(node: canopen.RemoteNode, saved: pdo.Snapshot, heartbeat_ms: int, nmt: str
             ) -> list[str]:
    """Put ``node`` back as it was: NMT state first (a mapping is changed in pre-operational),
    then the PDOs and the heartbeat period. What failed, as text."""
    failed = []
    try:
        node.nmt.send_command(NMT_PRE_OPERATIONAL)
        failed += pdo.restore(node, saved)
        node.sdo[c.PRODUCER_HEARTBEAT].raw = heartbeat_ms
        command = _BACK_TO.get(nmt)
        if command is not None:
            node.nmt.send_command(command)
    except (canopen.SdoAbortedError, canopen.SdoCommunicationError, can.CanError) as exc:
        failed.append(str(exc))
    return failed


def _cycle(network: canopen.Network, targets: list[tuple[int, bytes]], period: float,
           cycles: int) -> None:
    """``cycles`` SYNC cycles at ``period`` s: the RPDOs, then the SYNC at its due time."""
    due = time.monotonic() + period
    for _ in range(cycles):
        for cob, payload in targets:
            network.send_message(cob, payload)
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)  # the cycle's schedule, as drive_node's SYNC thread
        network.send_message(SYNC_COB_ID, b"")
        due += period
        if due < time.monotonic():  # late (this host): the next cycle on the schedule
            due = time.monotonic() + period


def check_bus_load(network: canopen.Network, bus: can.BusABC,
                   nodes: list[canopen.RemoteNode], settings: DriveSettings) -> Check:
    """Run drive_node's cycle on ``nodes`` (configured-for-writes drives of ``network`` over
    ``bus``) and measure its load (module docstring). Leaves the drives as found."""
    s = settings
    period = 1.0 / s.sync_rate
    expected = (f"mean <= {s.bus_load_limit:.0%} of {s.bitrate / 1000:g} kbit/s per "
                f"{period * 1000:g} ms SYNC cycle (heartbeats included)")
    if not nodes:
        return Check("bus_load", "drive bus", False, "not measured", expected,
                     "no drive to run drive_node's cycle with (see the drive checks)")
    meter = meter_bus(bus, s.bitrate)
    deadline_ms = round(s.rpdo_deadline * 1000)
    hb_ms = max(1, round(s.drive_heartbeat_period * 1000))
    done: list[tuple[canopen.RemoteNode, pdo.Snapshot, int, str]] = []
    problem = ""
    since = until = 0.0
    try:
        targets = []
        for node in nodes:
            nmt = str(node.nmt.state)
            saved = pdo.snapshot(node)
            before = int(node.sdo[c.PRODUCER_HEARTBEAT].raw)
            done.append((node, saved, before, nmt))
            pdo.write_mapping(node, deadline_ms)
            node.sdo[c.PRODUCER_HEARTBEAT].raw = hb_ms
            position = int(node.sdo[c.POSITION_ACTUAL].raw)
            targets.append((0x200 + pdo.node_id(node), RPDO1.pack(position, 0)))
        for node in nodes:
            node.nmt.send_command(NMT_START)
        _cycle(network, targets, period, SETTLE_CYCLES)
        since = time.time()
        _cycle(network, targets, period, max(2, round(s.bus_load_window / period)))
        until = time.time()
    except (canopen.SdoAbortedError, canopen.SdoCommunicationError, pdo.MappingError,
            can.CanError, KeyError) as exc:
        problem = f"drive_node's cycle could not be run: {exc}"
    finally:
        not_restored = []
        for node, saved, before, nmt in done:
            not_restored += _restore(node, saved, before, nmt)
    restored = ("NMT states, PDO mapping and heartbeat periods restored" if not not_restored
                else f"not restored: {'; '.join(not_restored)}")
    if problem:
        return Check("bus_load", "drive bus", False, "not measured", expected,
                     f"{problem}; {restored}")
    window = [f for f in meter.frames(since) if f[0] <= until]
    # heartbeats come at their period of wall time, however late this host ran the cycles:
    # counted at their rate, not as many as fell into a window a late host stretched
    heartbeat_ids = sorted({f[1] for f in window if f[1] in HEARTBEAT_IDS})
    load = load_of([f for f in window if f[1] not in HEARTBEAT_IDS], s.bitrate, period)
    if load.exact.cycles == 0:
        return Check("bus_load", "drive bus", False, "no complete SYNC cycle seen", expected,
                     f"the check's own SYNCs were not seen on the bus; {restored}")
    master_hb = frame_bits(0x700 + s.master_node_id, b"\x05") / (
        s.bitrate * s.master_heartbeat_period)
    drives_hb = sum(frame_bits(cob, b"\x05") for cob in heartbeat_ids) / (
        s.bitrate * s.drive_heartbeat_period)
    mean = load.exact.mean + master_hb + drives_hb
    worst = load.worst_case.mean + master_hb + drives_hb
    e = load.exact
    value = (f"mean {mean:.1%} (p50 {e.p50:.1%}, p99 {e.p99:.1%}, max {e.max:.1%}); "
             f"worst-case stuffing mean {worst:.1%}")
    detail = (f"{e.cycles} cycles of {period * 1000:g} ms at {s.bitrate / 1000:g} kbit/s; "
              f"drive_node's heartbeat (every {s.master_heartbeat_period * 1000:g} ms, not sent "
              f"by the check) adds {master_hb:.2%} to the means, the {len(heartbeat_ids)} "
              f"drives' heartbeats (every {s.drive_heartbeat_period * 1000:g} ms, seen on the "
              f"bus) {drives_hb:.2%} at their rate; {restored}")
    ok = mean <= s.bus_load_limit and not not_restored
    if not ok and not not_restored:
        detail = (f"drive_node's cycle would use more than {s.bus_load_limit:.0%} of the bus: "
                  f"lower sync_rate or raise the bit rate; {detail}")
    return Check("bus_load", "drive bus", ok, value, expected, detail)
