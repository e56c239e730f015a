"""The simulated drive's lean PDO path (sim.drive_pdo: precompiled layouts, no object dictionary
per cycle) against canopen's own PDO encoding of the same mapping, for random values, both
ways: the TPDOs it packs are canopen's frames and decode to the values; the RPDOs canopen
packs decode to the values, stored as canopen's own path stores them."""

from __future__ import annotations

import random

import canopen
import pytest
from superb_drivers.drive import cia402 as c

#: TPDO mappings: the rig's (drive.configure.map_pdos) and one of mixed types and sizes
TPDO_MAPPINGS = {
    "rig": ((c.STATUSWORD, c.POSITION_ACTUAL), (c.VELOCITY_ACTUAL, c.TORQUE_ACTUAL)),
    "mixed": ((c.MODES_DISPLAY, c.FOLLOWING_ERROR_ACTUAL, c.ERROR_REGISTER, c.TORQUE_ACTUAL),
              (c.ERROR_CODE, c.POSITION_DEMAND, c.STATUSWORD)),
}
#: the value range of each type (canopen data type code -> (min, max))
RANGES = {0x2: (-128, 127), 0x3: (-(1 << 15), (1 << 15) - 1), 0x4: (-(1 << 31), (1 << 31) - 1),
          0x5: (0, 255), 0x6: (0, (1 << 16) - 1), 0x7: (0, (1 << 32) - 1)}
ROUNDS = 200


def _map(pdo: canopen.pdo.PdoMap, objects: tuple[int, ...], cob: int, every: int = 1) -> None:
    pdo.clear()
    for index in objects:
        pdo.add_variable(index)
    pdo.cob_id, pdo.trans_type, pdo.enabled = cob, every, True
    pdo.save()


def _random_value(rng: random.Random, var: canopen.pdo.PdoVariable) -> int:
    lo, hi = RANGES[var.od.data_type]
    return rng.randint(lo, hi)


@pytest.mark.parametrize("mapping", sorted(TPDO_MAPPINGS))
def test_tpdos_are_canopens_frames_for_random_values(sim, node, wait, mapping):
    """TPDO1 and TPDO2, mapped over SDO, packed from random live values: canopen's encoding of
    the mapping (read back from the drive over SDO) gives the same bytes, and decodes them to
    the values."""
    node.tpdo.read(from_od=True)
    for k, objects in enumerate(TPDO_MAPPINGS[mapping], start=1):
        _map(node.tpdo[k], objects, 0x80 + 0x100 * k + 1)
    node.nmt.state = "OPERATIONAL"
    drive = sim.drives[0]
    wait(lambda: drive.node.nmt.state == "OPERATIONAL", 1.0, "the drive operational")
    node.tpdo.read()  # the mapping as the drive holds it
    rng = random.Random(23)
    values: dict[int, int] = {}
    for index in sorted({i for objs in TPDO_MAPPINGS[mapping] for i in objs}):
        drive.pdos.live[index] = lambda index=index: values[index]
    with drive.lock:
        drive.pdos.parse()
    assert all(p.layout is not None for p in drive.pdos.tpdos)
    for _ in range(ROUNDS):
        for pdo in (node.tpdo[1], node.tpdo[2]):
            for var in pdo:
                values[var.od.index] = _random_value(rng, var)
        frames = dict(drive.pdos.tpdo_frames(0))
        assert sorted(frames) == [0x181, 0x281]
        for pdo in (node.tpdo[1], node.tpdo[2]):
            for var in pdo:
                var.raw = values[var.od.index]
            assert frames[pdo.cob_id] == bytes(pdo.data)  # canopen's encoding
            pdo.on_message(pdo.cob_id, bytearray(frames[pdo.cob_id]), 0.0)
            assert [var.raw for var in pdo] == [values[var.od.index] for var in pdo]


def test_rpdos_decode_canopens_frames_for_random_values(sim, node, wait):
    """RPDO1 (target position, torque offset) and RPDO2 (controlword) packed by canopen with
    random values: the lean path stores the values (read back over SDO), hands the controlword
    to the drive's handler, and stores the same bytes as canopen's own path (set_data)."""
    node.rpdo.read(from_od=True)
    _map(node.rpdo[1], (c.TARGET_POSITION, c.TORQUE_OFFSET), 0x201)
    _map(node.rpdo[2], (c.CONTROLWORD,), 0x301)
    node.nmt.state = "OPERATIONAL"
    drive = sim.drives[0]
    wait(lambda: drive.node.nmt.state == "OPERATIONAL", 1.0, "the drive operational")
    seen: list[int] = []
    drive.pdos.rx_handlers[c.CONTROLWORD] = seen.append  # (the state machine left alone)
    with drive.lock:
        drive.pdos.parse()
    assert all(p.rx_plan is not None for p in drive.pdos.rpdos)
    rng = random.Random(2323)
    store = drive.node.data_store
    for _ in range(ROUNDS):
        for pdo in (node.rpdo[1], node.rpdo[2]):
            sent = {var.od.index: _random_value(rng, var) for var in pdo}
            for var in pdo:
                var.raw = sent[var.od.index]
            frame = bytearray(pdo.data)
            drive.pdos._on_rpdo(pdo.cob_id, frame, 0.0)
            assert {i: drive.get(i) for i in sent} == sent
            assert all(drive._stored(i) == v for i, v in sent.items() if i != c.CONTROLWORD)
            if c.CONTROLWORD in sent:
                assert seen[-1] == sent[c.CONTROLWORD]
            lean = {i: store[i][0] for i in sent}
            config = drive.pdos._rx_by_cob[pdo.cob_id]
            plan, config.rx_plan = config.rx_plan, None  # canopen's path, the same frame
            for i in sent:
                del store[i][0]
            drive.pdos._on_rpdo(pdo.cob_id, frame, 0.0)
            config.rx_plan = plan
            assert {i: store[i][0] for i in sent} == lean
    assert len(seen) == ROUNDS
    assert drive.stats.rpdos == 4 * ROUNDS
