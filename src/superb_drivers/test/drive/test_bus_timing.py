"""Classic CAN frame lengths, arbitration and per-cycle load (drive/bus_timing.py), checked
against an independent bit-level reference written here: the CRC by polynomial division of
the whole message, the stuffing by looking at the transmitted string."""

from __future__ import annotations

import random
import struct

import pytest
from superb_drivers.drive import bus_timing as bt


def ref_crc15(bits: str) -> int:
    """CRC-15 as the remainder of M(x) * x^15 divided by the generator (x^15 term included)."""
    value = int(bits, 2) << 15 if bits else 0
    gen = 0x8000 | 0x4599
    for shift in range(value.bit_length() - 16, -1, -1):
        if value >> (shift + 15) & 1:
            value ^= gen << shift
    return value


def ref_frame(can_id: int, data: bytes) -> str:
    """The transmitted bits SOF..CRC (stuffed) + tail, as a string."""
    head = "0" + format(can_id, "011b") + "000" + format(len(data), "04b")
    head += "".join(format(b, "08b") for b in data)
    raw = head + format(ref_crc15(head), "015b")
    out = ""
    for bit in raw:
        out += bit
        if out[-5:] in ("00000", "11111"):
            out += "1" if out[-1] == "0" else "0"
    return out + "1" + "11" + "1" * 7 + "111"


def test_sync_frame_written_out():
    # SYNC, COB-ID 0x080, no data. SOF 0 | id 00010000000 | RTR 0 IDE 0 r0 0 | DLC 0000 |
    # CRC 001110000000101 (0x1C05, by ref_crc15). Stuffed, "^" after each inserted bit:
    #   0000 1 00000^1 00000^1 00000^1 0111 00000^1 00101   -> 34 + 4 stuff = 38 bits
    # then CRC delimiter 1, ACK slot + delimiter 2, EOF 7, intermission 3: 38 + 13 = 51 bits
    bits = "".join(map(str, bt.unstuffed_bits(0x080, b"")))
    assert bits == "0" + "00010000000" + "000" + "0000" + "001110000000101"
    assert bt.crc15([int(b) for b in bits[:19]]) == 0x1C05 == ref_crc15(bits[:19])
    stuffed = "".join(map(str, bt.stuff(bt.unstuffed_bits(0x080, b""))))
    assert stuffed == "00001" "000001" "000001" "000001" "0111" "000001" "00101"
    assert bt.frame_bits(0x080, b"") == 51


def test_stuff_bits_count_towards_the_next_run_and_follow_the_last_bit():
    # 0000011111: after 00000 a 1 is stuffed, which with 1111 makes five 1s: a 0 follows
    assert bt.stuff([0, 0, 0, 0, 0, 1, 1, 1, 1]) == [0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 0]
    assert bt.stuff([1] * 5) == [1] * 5 + [0]  # a run ending on the last bit is stuffed too
    assert bt.stuff([1] * 4) == [1] * 4


def test_frame_bits_agree_with_the_reference_on_random_frames():
    rng = random.Random(21)
    for _ in range(300):
        n = rng.randint(0, 8)
        can_id = rng.randint(0, 0x7FF)
        # plenty of zero bytes (small setpoints, a zero torque offset) for long runs
        data = bytes(rng.choice((0, 0xFF, rng.randint(0, 255))) for _ in range(n))
        assert bt.frame_bits(can_id, data) == len(ref_frame(can_id, data)), (can_id, data)


def test_lengths_between_the_unstuffed_and_the_worst_case():
    # 47 + 8n without a stuff bit; the worst case 8n + 47 + floor((34 + 8n - 1) / 4)
    assert [bt.worst_case_bits(n) for n in (0, 1, 6, 8)] == [55, 65, 115, 135]
    rng = random.Random(3)
    for n in range(9):
        for _ in range(50):
            data = bytes(rng.randint(0, 255) for _ in range(n))
            bits = bt.frame_bits(rng.randint(0, 0x7FF), data)
            assert 47 + 8 * n <= bits <= bt.worst_case_bits(n)


def test_frame_time_and_bad_frames():
    assert bt.frame_time(115) == pytest.approx(115e-6)
    assert bt.frame_time(115, 500_000) == pytest.approx(230e-6)
    with pytest.raises(ValueError):
        bt.frame_bits(0x800, b"")
    with pytest.raises(ValueError):
        bt.frame_bits(0x181, bytes(9))
    with pytest.raises(ValueError):
        bt.frame_time(1, 0)


def test_arbitration_lowest_id_wins_among_the_waiting_frames():
    # t=0: 0x281 alone on an idle bus starts at once; 0x181 and 0x080 are offered while it is
    # on the bus: at its end the SYNC (lowest id) goes first, then 0x181; 0x701 offered at 10 s
    # finds the bus idle again
    offered = [0.0, 1e-5, 2e-5, 10.0]
    ids = [0x281, 0x181, 0x080, 0x701]
    dur = [1e-4, 1e-4, 5e-5, 6e-5]
    start, end = bt.arbitrate(offered, ids, dur)
    assert list(start) == pytest.approx([0.0, 1.5e-4, 1e-4, 10.0])
    assert list(end) == pytest.approx([1e-4, 2.5e-4, 1.5e-4, 10.00006])


def test_arbitration_equal_ids_in_offer_order():
    start, _end = bt.arbitrate([0.0, 1e-6, 2e-6], [0x300, 0x200, 0x200], [1e-4] * 3)
    assert list(start) == pytest.approx([0.0, 1e-4, 2e-4])


def test_cycle_load_of_a_synthetic_cycle():
    # three 1 ms cycles; each: SYNC at its start, two 6-byte TPDOs right after, two 6-byte
    # RPDOs 0.3 ms before the next SYNC; a heartbeat in the second cycle only
    tp = struct.pack("<Hi", 0x1237, 0x00012345)
    rp = struct.pack("<ih", -250000, 0)
    frames: list[tuple[float, int, bytes]] = []
    for k in range(4):
        t = k * 1e-3
        frames.append((t, 0x080, b""))
        if k == 3:
            break
        frames += [(t + 1e-6, 0x181, tp), (t + 1e-6, 0x182, tp),
                   (t + 0.7e-3, 0x201, rp), (t + 0.7e-3, 0x202, rp)]
        if k == 1:
            frames.append((t + 0.5e-3, 0x701, b"\x05"))
    load = bt.cycle_load(frames, period=1e-3)
    each = (bt.frame_bits(0x080, b"") + bt.frame_bits(0x181, tp) + bt.frame_bits(0x182, tp)
            + bt.frame_bits(0x201, rp) + bt.frame_bits(0x202, rp)) * 1e-6 / 1e-3
    hb = bt.frame_bits(0x701, b"\x05") * 1e-6 / 1e-3
    assert load.exact.cycles == 3
    assert load.exact.p50 == pytest.approx(each)
    assert load.exact.max == pytest.approx(each + hb)
    assert load.exact.mean == pytest.approx(each + hb / 3)
    worst = (55 + 4 * 115) * 1e-6 / 1e-3
    assert load.worst_case.p50 == pytest.approx(worst)
    assert load.worst_case.max == pytest.approx(worst + 65e-3)
    assert load.as_dict()["worst_case"]["cycles"] == 3  # type: ignore[index]


def test_a_frame_on_the_bus_delays_the_sync_that_starts_the_next_cycle():
    # a 135-bit-ish frame offered 0.1 ms before the second SYNC is still on the bus at 1 ms:
    # the SYNC waits for its end, so the first cycle is longer and the second shorter
    frames = [(0.0, 0x080, b""), (0.9e-3, 0x100, b"\xff" * 8), (1e-3, 0x080, b""),
              (2e-3, 0x080, b"")]
    load = bt.cycle_load(frames)
    sync = bt.frame_bits(0x080, b"") * 1e-6
    eight = bt.frame_bits(0x100, b"\xff" * 8) * 1e-6
    late = 0.9e-3 + eight - 1e-3
    assert late > 0
    first = (sync + eight) / (1e-3 + late)
    second = sync / (1e-3 - late)
    assert load.exact.cycles == 2
    assert load.exact.max == pytest.approx(max(first, second))
    assert load.exact.p50 == pytest.approx((first + second) / 2)  # (of two cycles)
    # the mean is the time average: all the busy time over the two cycles' length
    assert load.exact.mean == pytest.approx((2 * sync + eight) / 2e-3)
    nominal = bt.cycle_load(frames, period=1e-3)
    assert nominal.exact.max == load.exact.max  # per cycle: always over its own length
    assert nominal.exact.mean == pytest.approx((2 * sync + eight) / 2e-3)
    # a SYNC schedule stretched by a slow host: the time average drops, the nominal one not
    slow = [(t * 1.5, cob, data) for t, cob, data in frames]
    assert bt.cycle_load(slow).exact.mean < 0.8 * load.exact.mean
    assert bt.cycle_load(slow, period=1e-3).exact.mean == pytest.approx(nominal.exact.mean)


def test_no_complete_cycle():
    load = bt.cycle_load([(0.0, 0x080, b""), (1e-4, 0x181, b"\x00")])
    assert load.exact.cycles == 0 and load.exact.max != load.exact.max  # NaN
