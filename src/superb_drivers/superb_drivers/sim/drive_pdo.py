"""The PDOs of a simulated drive, as the device side sees them (CiA 301).

The master configures them over SDO in 0x1400/0x1600 (RPDO) and 0x1800/0x1A00 (TPDO); mapping
writes are validated (0x06040041 not mappable, 0x06040042 more than 64 bits). RPDOs are decoded
into the object dictionary (a wrong length is not processed and answered with EMCY 0x8210);
synchronous TPDOs (transmission type 1..240) are sampled at SYNC.

The cyclic path does not go through canopen's object dictionary: when the configuration is
parsed (once after it was written over SDO, :attr:`DevicePdos.dirty`), each PDO whose entries
are all of fixed-size types gets a precompiled ``struct.Struct`` of its payload
(:func:`pdo_layout`). An RPDO is then unpacked in one call, its controlword handed to the
drive's handler and its bytes stored as they came (``rx_handlers``: the objects that need no
validation); a TPDO is packed in one call from the drive's live values (``live``: statusword,
actual values, computed from the device state). Any other mapped object takes canopen's path
(``set_data`` / ``get_data``, with the drive's callbacks), as every object did before. The
frames are those of canopen's own PDO encoding of the same mapping (tested both ways:
test/sim/test_drive_pdo_layout.py).
"""

from __future__ import annotations

import logging
import struct
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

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

#: an RPDO object's handler: called with the value received (None: the value is only stored)
RxHandler = Callable[[int], None] | None
#: a TPDO object's live value, computed from the device state
LiveValue = Callable[[], int | float]


@dataclass
class PdoConfig:
    """One PDO as configured in the object dictionary, with its precompiled cyclic path:
    ``layout`` (its payload, None when an entry is not of a fixed-size type), for an RPDO
    ``rx_plan`` (per entry: index, subindex, byte range, handler; None: canopen's path for the
    whole PDO), for a TPDO ``getters`` (per entry, the value to pack)."""

    cob_id: int
    valid: bool
    trans_type: int
    event_timer_ms: int
    entries: list[tuple[int, int, int]]  # (index, subindex, bits)
    layout: struct.Struct | None = None
    rx_plan: list[tuple[int, int, int, int, RxHandler]] | None = None
    getters: list[LiveValue] = field(default_factory=list)

    @property
    def size(self) -> int:
        return sum(bits for _i, _s, bits in self.entries) // 8


def pdo_layout(node: canopen.LocalNode, entries: list[tuple[int, int, int]]
               ) -> struct.Struct | None:
    """The payload of a PDO mapping ``entries`` as one little-endian ``struct.Struct`` (the
    objects' own formats, canopen's ``ODVariable.STRUCT_TYPES``, one after the other);
    None if an entry is not a whole fixed-size type of that many bits, or not in the
    dictionary."""
    fmt = "<"
    for index, sub, bits in entries:
        try:
            obj = node._find_object(index, sub)
        except SdoAbortedError:
            return None
        st = obj.STRUCT_TYPES.get(obj.data_type)
        if not isinstance(st, struct.Struct) or st.size * 8 != bits:
            return None
        fmt += st.format.lstrip("<")
    return struct.Struct(fmt)


class DevicePdos:
    """RPDO reception and TPDO sampling of one drive (``get`` reads its object dictionary,
    ``lock`` is the drive's)."""

    def __init__(self, node: canopen.LocalNode, get: Callable[[int, int], int | float],
                 stats: DriveStats, lock: threading.RLock,
                 live: Mapping[int, LiveValue] | None = None,
                 rx_handlers: Mapping[int, RxHandler] | None = None) -> None:
        """``live``: the objects (subindex 0) a TPDO packs from the device state without the
        dictionary; ``rx_handlers``: the objects (subindex 0) an RPDO writes without it, each
        with its handler (module docstring)."""
        self.node = node
        self.get = get
        self.stats = stats
        self.lock = lock
        self.live = dict(live or {})
        self.rx_handlers = dict(rx_handlers or {})
        self.rpdos: list[PdoConfig] = []
        self.tpdos: list[PdoConfig] = []
        self.dirty = True  # the configuration changed: parse it again before the next cycle
        self.sync_counter = 0  # SYNCs received (transmission types 2..240 send every n-th)
        self.last_rpdo: float | None = None  # s, on :attr:`clock`: the last RPDO (deadline)
        #: the drive's clock (the drive set's: one period per SYNC while SYNCs come, sim/drive.py)
        self.clock: Callable[[], float] = time.monotonic
        self._subscribed: list[int] = []
        self._rx_by_cob: dict[int, PdoConfig] = {}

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
            return PdoConfig(cob & 0x7FF, not cob & 0x80000000, tt, timer, entries,
                             pdo_layout(self.node, entries))

        self.rpdos = [parse(c.RPDO_COMM + k, c.RPDO_MAP + k) for k in range(2)]
        self.tpdos = [parse(c.TPDO_COMM + k, c.TPDO_MAP + k) for k in range(2)]
        for p in self.rpdos:
            p.rx_plan = self._rx_plan(p)
        for p in self.tpdos:
            p.getters = [self._getter(i, s) for i, s, _b in p.entries]
        net = self.node.network
        for cob in self._subscribed:
            net.unsubscribe(cob, self._on_rpdo)
        self._subscribed = []
        for p in self.rpdos:
            if p.valid and p.entries:
                net.subscribe(p.cob_id, self._on_rpdo)
                self._subscribed.append(p.cob_id)
        self._rx_by_cob = {p.cob_id: p for p in reversed(self.rpdos) if p.valid}
        self.dirty = False

    def _rx_plan(self, pdo: PdoConfig) -> list[tuple[int, int, int, int, RxHandler]] | None:
        """Per entry of an RPDO: index, subindex, its bytes, its handler; None unless every
        entry is an object of ``rx_handlers`` and the PDO has a layout."""
        if pdo.layout is None:
            return None
        plan = []
        start = 0
        for index, sub, bits in pdo.entries:
            if sub != 0 or index not in self.rx_handlers:
                return None
            plan.append((index, sub, start, start + bits // 8, self.rx_handlers[index]))
            start += bits // 8
        return plan

    def _getter(self, index: int, sub: int) -> LiveValue:
        """A TPDO entry's value: live, or read through the dictionary (canopen's path)."""
        live = self.live.get(index) if sub == 0 else None
        if live is not None:
            return live
        return lambda: self.get(index, sub)

    def _on_rpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if self.node.nmt.state != "OPERATIONAL":
            return
        pdo = self._rx_by_cob.get(can_id)
        if pdo is None:
            return
        if len(data) != pdo.size:
            # CiA 301: PDO not processed due to length error
            self.stats.bad_rpdos += 1
            self.node.emcy.send(EMCY_PDO_LENGTH, 0x10)
            return
        plan, layout = pdo.rx_plan, pdo.layout
        with self.lock:
            if plan is not None and layout is not None:  # the lean path (module docstring)
                store = self.node.data_store
                for (index, sub, a, b, handler), value in zip(plan, layout.unpack(data),
                                                              strict=True):
                    if handler is not None:
                        handler(value)
                    store.setdefault(index, {})[sub] = bytes(data[a:b])
                self.stats.rpdos += 1
                self.last_rpdo = self.clock()
                return
            offset = 0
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
            frames.append((p.cob_id, self._payload(p)))
        return frames

    def _payload(self, p: PdoConfig) -> bytes:
        """A TPDO's payload: packed from its getters in one call, else canopen's encoding of
        each object (also for a value that does not fit its type: canopen's ValueError)."""
        if p.layout is not None:
            try:
                return p.layout.pack(*[g() for g in p.getters])
            except struct.error:
                pass
        return b"".join(self.node.get_data(i, s) for i, s, _b in p.entries)

    def sends(self, cob_id: int) -> bool:
        """Whether ``cob_id`` is one of this drive's TPDOs."""
        return cob_id in (p.cob_id for p in self.tpdos)
