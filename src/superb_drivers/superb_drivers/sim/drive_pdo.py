"""The PDOs of a simulated drive, as the device side sees them (CiA 301).

The master configures them over SDO in 0x1400/0x1600 (RPDO) and 0x1800/0x1A00 (TPDO); mapping
writes are validated (0x06040041 not mappable, 0x06040042 more than 64 bits). RPDOs are decoded
into the object dictionary (a wrong length is not processed and answered with EMCY 0x8210);
synchronous TPDOs (transmission type 1..240) are sampled at SYNC.
"""

from __future__ import annotations

import logging
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import canopen
from canopen.sdo import SdoAbortedError

from superb_drivers.drive import cia402 as c
from superb_drivers.sim.drive_stats import DriveStats

LOG = logging.getLogger(__name__)

SDO_ABORT_NOT_MAPPABLE = 0x06040041
SDO_ABORT_PDO_LENGTH = 0x06040042
EMCY_PDO_LENGTH = 0x8210
MAPPING_OBJECTS = (0x1600, 0x1601, 0x1A00, 0x1A01)
PDO_OBJECTS_END = 0x1C00  # 0x1400..0x1BFF: PDO communication and mapping parameters


@dataclass
class PdoConfig:
    """One PDO as configured in the object dictionary."""

    cob_id: int
    valid: bool
    trans_type: int
    event_timer_ms: int
    entries: list[tuple[int, int, int]]  # (index, subindex, bits)

    @property
    def size(self) -> int:
        return sum(bits for _i, _s, bits in self.entries) // 8


class DevicePdos:
    """RPDO reception and TPDO sampling of one drive (``get`` reads its object dictionary,
    ``lock`` is the drive's)."""

    def __init__(self, node: canopen.LocalNode, get: Callable[[int, int], int | float],
                 stats: DriveStats, lock: threading.RLock) -> None:
        self.node = node
        self.get = get
        self.stats = stats
        self.lock = lock
        self.rpdos: list[PdoConfig] = []
        self.tpdos: list[PdoConfig] = []
        self.dirty = True  # the configuration changed: parse it again before the next cycle
        self.sync_counter = 0  # SYNCs received (transmission types 2..240 send every n-th)
        self.last_rpdo: float | None = None  # s, on :attr:`clock`: the last RPDO (deadline)
        #: the drive's clock (the drive set's: plant time while SYNCs come, sim/drive.py)
        self.clock: Callable[[], float] = time.monotonic
        self._subscribed: list[int] = []

    def validate_write(self, index: int, subindex: int, data: bytes) -> None:
        """Refuse (SdoAbortedError) a mapping entry that cannot be mapped or overfills a PDO."""
        is_map = index in MAPPING_OBJECTS
        if not is_map or subindex > 8:
            return
        (value,) = struct.unpack("<B" if subindex == 0 else "<I", data)
        if subindex == 0:
            total = 0
            for k in range(1, value + 1):
                entry = int(self.get(index, k))
                total += entry & 0xFF
            if total > 64:
                raise SdoAbortedError(SDO_ABORT_PDO_LENGTH)
            return
        if value == 0:
            return
        obj_index, obj_sub, bits = value >> 16, (value >> 8) & 0xFF, value & 0xFF
        try:
            obj = self.node._find_object(obj_index, obj_sub)
        except SdoAbortedError:
            raise SdoAbortedError(SDO_ABORT_NOT_MAPPABLE) from None
        if not obj.pdo_mappable or len(obj) != bits:
            raise SdoAbortedError(SDO_ABORT_NOT_MAPPABLE)
        rpdo = index < c.TPDO_COMM
        if (rpdo and not obj.writable) or (not rpdo and not obj.readable):
            raise SdoAbortedError(SDO_ABORT_NOT_MAPPABLE)

    def parse(self) -> None:
        """Read the PDO configuration from the object dictionary; subscribe the valid RPDOs."""
        def parse(comm: int, mapping: int) -> PdoConfig:
            cob = int(self.get(comm, 1))
            tt = int(self.get(comm, 2))
            try:
                timer = int(self.get(comm, 5))
            except SdoAbortedError:
                timer = 0
            n = int(self.get(mapping, 0))
            entries = []
            for k in range(1, n + 1):
                e = int(self.get(mapping, k))
                if e:
                    entries.append((e >> 16, (e >> 8) & 0xFF, e & 0xFF))
            return PdoConfig(cob & 0x7FF, not cob & 0x80000000, tt, timer, entries)

        self.rpdos = [parse(c.RPDO_COMM + k, c.RPDO_MAP + k) for k in range(2)]
        self.tpdos = [parse(c.TPDO_COMM + k, c.TPDO_MAP + k) for k in range(2)]
        net = self.node.network
        for cob in self._subscribed:
            net.unsubscribe(cob, self._on_rpdo)
        self._subscribed = []
        for p in self.rpdos:
            if p.valid and p.entries:
                net.subscribe(p.cob_id, self._on_rpdo)
                self._subscribed.append(p.cob_id)
        self.dirty = False

    def _on_rpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if self.node.nmt.state != "OPERATIONAL":
            return
        pdo = next((p for p in self.rpdos if p.cob_id == can_id and p.valid), None)
        if pdo is None:
            return
        if len(data) != pdo.size:
            # CiA 301: PDO not processed due to length error
            self.stats.bad_rpdos += 1
            self.node.emcy.send(EMCY_PDO_LENGTH, 0x10)
            return
        offset = 0
        with self.lock:
            for index, sub, bits in pdo.entries:
                n = bits // 8
                try:
                    self.node.set_data(index, sub, bytes(data[offset:offset + n]))
                except SdoAbortedError as exc:
                    LOG.warning("drive %d: RPDO object 0x%04X refused: %s", self.node.id, index,
                                exc)
                offset += n
            self.stats.rpdos += 1
            self.last_rpdo = self.clock()

    def tpdo_frames(self, sync_counter: int | None = None) -> list[tuple[int, bytes]]:
        """Sample the synchronous TPDOs due at SYNC number ``sync_counter`` (this one if None)."""
        counter = self.sync_counter if sync_counter is None else sync_counter
        frames = []
        for p in self.tpdos:
            if not (p.valid and p.entries) or p.trans_type > 240:
                continue
            every = max(1, p.trans_type)
            if counter % every:
                continue
            payload = b"".join(self.node.get_data(i, s) for i, s, _b in p.entries)
            frames.append((p.cob_id, payload))
        return frames

    def sends(self, cob_id: int) -> bool:
        """Whether ``cob_id`` is one of this drive's TPDOs."""
        return cob_id in (p.cob_id for p in self.tpdos)
