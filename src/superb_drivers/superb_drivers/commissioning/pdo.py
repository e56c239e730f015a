"""drive_node's PDO mapping as data, written, read back and restored over SDO.

:data:`DRIVE_NODE_PDOS` is the mapping drive_node writes at start-up (``DriveMaster`` in
``drive/master.py``, docs/drives.md "PDO mapping"); :func:`write_mapping` writes it the way the
master does (canopen's PDO API from the EDS defaults), :func:`read_back` reads the objects back
with plain SDO uploads, and :func:`snapshot` / :func:`restore` save and put back what the drive
had before (CiA 301 order: PDO invalid, communication parameters, mapping count 0, entries,
count, COB-ID). ``test_commission_drives.py`` checks that this layout is the one the master
actually maps.
"""

from __future__ import annotations

from dataclasses import dataclass

import canopen

from superb_drivers.drive.configure import TPDO2_EVERY

PDO_INVALID = 1 << 31


@dataclass(frozen=True)
class PdoSpec:
    """One PDO as drive_node maps it."""

    name: str
    receive: bool  # RPDO (from the master) or TPDO (from the drive)
    number: int  # 1-based
    cob_base: int  # COB-ID = cob_base + node id
    enabled: bool
    trans_type: int | None  # None: left as the EDS default
    event_timer: bool  # the RPDO deadline goes to sub 5
    entries: tuple[tuple[int, int, int], ...]  # (index, subindex, bits)

    @property
    def comm_index(self) -> int:
        return (0x1400 if self.receive else 0x1800) + self.number - 1

    @property
    def map_index(self) -> int:
        return (0x1600 if self.receive else 0x1A00) + self.number - 1

    def describe(self) -> str:
        if not self.enabled:
            return f"{self.name} off"
        return f"{self.name} " + " + ".join(f"{i:04X}/{bits}" for i, _s, bits in self.entries)


DRIVE_NODE_PDOS: tuple[PdoSpec, ...] = (
    PdoSpec("RPDO1", True, 1, 0x200, True, 1, True,
            ((0x607A, 0, 32), (0x60B2, 0, 16))),  # target position, torque offset
    PdoSpec("RPDO2", True, 2, 0x300, True, 1, False,
            ((0x6040, 0, 16),)),  # controlword (sent by a stop only)
    PdoSpec("TPDO1", False, 1, 0x180, True, 1, False,
            ((0x6041, 0, 16), (0x6064, 0, 32))),  # statusword, position: every SYNC
    PdoSpec("TPDO2", False, 2, 0x280, True, TPDO2_EVERY, False,
            ((0x606C, 0, 32), (0x6077, 0, 16))),  # velocity, torque: every 10th SYNC
)


class MappingError(RuntimeError):
    """The drive refused (SDO abort) or did not answer while the mapping was written."""


def node_id(node: canopen.RemoteNode) -> int:
    """A remote node's id (canopen types it as optional; a RemoteNode always has one)."""
    if node.id is None:
        raise ValueError("a RemoteNode without a node id")
    return int(node.id)


def _pdo_map(node: canopen.RemoteNode, spec: PdoSpec) -> canopen.pdo.PdoMap:
    return (node.rpdo if spec.receive else node.tpdo)[spec.number]


def write_mapping(node: canopen.RemoteNode, rpdo_deadline_ms: int,
                  specs: tuple[PdoSpec, ...] = DRIVE_NODE_PDOS) -> None:
    """Write ``specs`` as the master does; raises MappingError naming the refused PDO."""
    try:
        node.rpdo.read(from_od=True)
        node.tpdo.read(from_od=True)
    except KeyError as exc:
        raise MappingError(f"the EDS lacks a PDO object: {exc}") from exc
    maps = []
    for spec in specs:
        m = _pdo_map(node, spec)
        m.clear()
        for index, sub, _bits in spec.entries:
            if m.add_variable(index, sub) is None:
                raise MappingError(f"{spec.name}: 0x{index:04X} is not in the EDS")
        m.cob_id, m.enabled = spec.cob_base + node_id(node), spec.enabled
        if spec.trans_type is not None:
            m.trans_type = spec.trans_type
        if spec.event_timer:
            m.event_timer = rpdo_deadline_ms
        maps.append((spec, m))
    for spec, m in maps:
        try:
            m.save()
        except canopen.SdoAbortedError as exc:
            raise MappingError(f"{spec.name} (0x{spec.map_index:04X}) refused: {exc}") from exc
        except canopen.SdoCommunicationError as exc:
            raise MappingError(f"{spec.name}: no SDO response ({exc})") from exc


Snapshot = dict[tuple[int, int], int]


def _subs(node: canopen.RemoteNode, index: int) -> list[int]:
    """The sub-indices of a record/array object in the EDS (0 excluded), ascending."""
    obj = node.object_dictionary[index]
    if not isinstance(obj, canopen.objectdictionary.ODRecord | canopen.objectdictionary.ODArray):
        raise KeyError(f"0x{index:04X} is not a record in the EDS")
    return sorted(s for s in obj.subindices if s != 0)


def _upload(node: canopen.RemoteNode, index: int, sub: int) -> int:
    return int(node.sdo[index][sub].raw)


def snapshot(node: canopen.RemoteNode, specs: tuple[PdoSpec, ...] = DRIVE_NODE_PDOS
             ) -> Snapshot:
    """The drive's current communication and mapping objects of ``specs`` (SDO uploads)."""
    out: Snapshot = {}
    for spec in specs:
        for index in (spec.comm_index, spec.map_index):
            subs = _subs(node, index)
            for sub in ([0, *subs] if index == spec.map_index else subs):
                out[(index, sub)] = _upload(node, index, sub)
    return out


def read_back(node: canopen.RemoteNode, spec: PdoSpec, rpdo_deadline_ms: int) -> list[str]:
    """What differs between the drive's objects and ``spec`` (empty: the mapping is in)."""
    nid = node_id(node)
    problems = []
    cob = _upload(node, spec.comm_index, 1)
    if bool(cob & PDO_INVALID) == spec.enabled:
        problems.append(f"{spec.name} is {'invalid' if spec.enabled else 'valid'} "
                        f"(COB-ID 0x{cob:08X})")
    if spec.enabled and cob & 0x7FF != spec.cob_base + nid:
        problems.append(f"{spec.name} COB-ID 0x{cob & 0x7FF:03X} != "
                        f"0x{spec.cob_base + nid:03X}")
    if spec.trans_type is not None:
        tt = _upload(node, spec.comm_index, 2)
        if tt != spec.trans_type:
            problems.append(f"{spec.name} transmission type {tt} != {spec.trans_type}")
    if spec.event_timer:
        et = _upload(node, spec.comm_index, 5)
        if et != rpdo_deadline_ms:
            problems.append(f"{spec.name} event timer {et} ms != {rpdo_deadline_ms} ms")
    count = _upload(node, spec.map_index, 0)
    if count != len(spec.entries):
        problems.append(f"{spec.name} maps {count} objects, not {len(spec.entries)}")
    for k, (index, sub, bits) in enumerate(spec.entries, start=1):
        want = index << 16 | sub << 8 | bits
        got = _upload(node, spec.map_index, k)
        if got != want:
            problems.append(f"{spec.name} entry {k} 0x{got:08X} != 0x{want:08X}")
    return problems


def restore(node: canopen.RemoteNode, saved: Snapshot,
            specs: tuple[PdoSpec, ...] = DRIVE_NODE_PDOS) -> list[str]:
    """Write ``saved`` back, each PDO invalid while its mapping changes (CiA 301); every PDO
    is tried. Returns what could not be restored (empty: all of it)."""
    failed = []
    for spec in specs:
        try:
            _restore_one(node, saved, spec)
        except (canopen.SdoAbortedError, canopen.SdoCommunicationError) as exc:
            failed.append(f"{spec.name}: {exc}")
    return failed


def _restore_one(node: canopen.RemoteNode, saved: Snapshot, spec: PdoSpec) -> None:
    comm, mapping = spec.comm_index, spec.map_index
    cob = saved[(comm, 1)]
    node.sdo[comm][1].raw = cob | PDO_INVALID
    for (index, sub), value in saved.items():
        if index == comm and sub != 1 and node.sdo[comm][sub].od.writable:
            node.sdo[comm][sub].raw = value
    node.sdo[mapping][0].raw = 0
    for (index, sub), value in saved.items():
        if index == mapping and sub != 0:
            node.sdo[mapping][sub].raw = value
    node.sdo[mapping][0].raw = saved[(mapping, 0)]
    node.sdo[comm][1].raw = cob
