"""The CDR decoder (`analysis.cdr`) against rosbags' deserializer, message by message."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from superb_experiments.analysis import bagsource
from superb_experiments.analysis.cdr import CdrError
from superb_experiments.analysis.synthetic_bags import SyntheticRunSpec, write_run
from superb_experiments.recording.reader import open_run as bagio_open_run

BLOCK = "superb_msgs/msg/LoadCellBlock"
JOINT = "sensor_msgs/msg/JointState"
META = "superb_msgs/msg/RunMetadata"
STORE = bagsource.typestore()
T = STORE.types


def _header(sec: int, nsec: int, frame: str) -> Any:
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                                    frame_id=frame)


def _block(n: int, frame: str = "loadcell_link", seed: int = 0, tared: bool = False) -> Any:
    rng = np.random.default_rng(seed)
    return T[BLOCK](
        header=_header(1_700_000_000 + seed, 999_999_999 - seed, frame),
        first_sample_index=2**41 + 7 * seed, sample_rate=10_000.0 + 0.37 * seed, sample_count=n,
        gap_before=2**33 + seed, tared=tared,
        raw_counts=rng.integers(-2**23, 2**23, 3 * n).astype(np.int32),
        cell_forces=rng.normal(0, 50, 3 * n).astype(np.float32),
        fx=rng.normal(0, 5, n).astype(np.float32), fy=rng.normal(0, 5, n).astype(np.float32),
        mz=rng.normal(0, 1, n).astype(np.float32),
        saturation=rng.integers(0, 8, n).astype(np.uint8))


def _joint(names: list[str], k: int, frame: str = "", vel: bool = True) -> Any:
    pos = np.arange(k * len(names), dtype=np.float64) * 0.1 - 1.0
    return T[JOINT](header=_header(-3, 5, frame), name=names, position=pos,
                    velocity=pos * 2 if vel else np.zeros(0), effort=np.zeros(0))


def _same(ours: Any, ref: Any, path: str = "") -> None:
    """Every field of rosbags' message ``ref`` equals (value, dtype) the one of ``ours``."""
    names = [name for name, _desc in STORE.fielddefs[ref.__msgtype__][1]]
    assert list(ours._fields) == names
    for name in names:
        a, b = getattr(ours, name), getattr(ref, name)
        where = f"{path}{name}"
        if dataclasses.is_dataclass(b):
            _same(a, b, where + ".")
        elif isinstance(b, np.ndarray):
            assert isinstance(a, np.ndarray) and a.dtype == b.dtype, where
            assert np.array_equal(a, b), where
        else:
            assert type(a) is type(b) and a == b, (where, a, b)


def _check(msgtype: str, msgs: list[Any]) -> None:
    lay = bagsource.layout(STORE, msgtype)
    assert lay is not None
    raws = [bytes(STORE.serialize_cdr(m, msgtype)) for m in msgs]
    refs = [STORE.deserialize_cdr(r, msgtype) for r in raws]
    for raw, ref in zip(raws, refs, strict=True):
        _same(lay.decode(raw), ref)
    for ours, ref in zip(lay.decode_many(raws), refs, strict=True):  # column-wise
        _same(ours, ref)


@pytest.mark.parametrize("frame", ["", "a", "ab", "abc", "abcd", "abcdefg", "loadcell_link",
                                   "\u00e9t\u00e9"])
def test_load_cell_blocks_equal_rosbags_for_every_string_length(frame: str) -> None:
    """The string's length moves every later field's alignment (uint64 after it at 8)."""
    _check(BLOCK, [_block(n, frame, seed=n, tared=bool(n % 2)) for n in (0, 1, 3, 100, 101)])


def test_blocks_of_one_length_but_different_content_decode_one_by_one() -> None:
    """Equal byte length does not mean equal shape: frame ids of one length but other text, and
    a block whose sequences trade lengths, must not be sliced with the first one's offsets."""
    msgs = [_block(100, "abc", seed=i) for i in range(5)]
    msgs.insert(2, _block(100, "xyz", seed=9))
    _check(BLOCK, msgs)
    lay = bagsource.layout(STORE, BLOCK)
    assert lay is not None
    a = _block(4, "ab")
    b = dataclasses.replace(a, fx=np.zeros(2, np.float32), fy=np.zeros(6, np.float32))
    raws = [bytes(STORE.serialize_cdr(m, BLOCK)) for m in (a, a, b, a)]
    assert len({len(r) for r in raws}) == 1
    out = lay.decode_many(raws)
    assert [len(m.fx) for m in out] == [4, 4, 2, 4] and len(out[2].fy) == 6


def test_joint_states_and_metadata_equal_rosbags() -> None:
    _check(JOINT, [_joint(["actuator_1", "actuator_2"], 1), _joint(["a", "bc", "def"], 3, "x"),
                   _joint([], 0), _joint(["actuator_1", "actuator_2"], 10, "odd", vel=False)]
           + [_joint(["actuator_1", "actuator_2"], 1)] * 4)
    meta = T[META](header=_header(1, 2, ""), campaign="c", run_id="r1", bag_path="/b",
                   software_version="0.1", git_commit="abc+dirty", start_reason="",
                   stop_reason="completed", metadata_yaml="a: 1\nb: [x, y]\n")
    _check(META, [meta, meta, meta])


def test_malformed_bytes_are_cdr_errors() -> None:
    lay = bagsource.layout(STORE, BLOCK)
    assert lay is not None
    raw = bytes(STORE.serialize_cdr(_block(10), BLOCK))
    with pytest.raises(CdrError, match=r"overrun|truncated"):
        lay.decode(raw[:-5])
    with pytest.raises(CdrError, match="little-endian"):
        lay.decode(b"\x00\x00" + raw[2:])
    broken = bytearray(raw)
    broken[12:16] = (1000).to_bytes(4, "little")  # frame_id length (payload offset 8): too long
    with pytest.raises(CdrError, match="string"):
        lay.decode(bytes(broken))
    with pytest.raises(CdrError) as exc:
        lay.decode_many([raw, raw, raw[:-5], raw])
    assert exc.value.index == 2


def test_types_with_nested_sequences_fall_back_to_rosbags() -> None:
    assert bagsource.layout(STORE, "diagnostic_msgs/msg/DiagnosticArray") is None


def test_messages_of_a_bag_equal_rosbags(tmp_path: Path) -> None:
    """What the analysis reads (RunSource.messages) equals rosbags' reading, message by message,
    for every topic of a synthetic run (gaps, saturation, batched setpoints)."""
    tr = write_run(tmp_path, SyntheticRunSpec(run_id="r", campaign="c", daq_gaps={5: 30},
                                              drop_blocks=(7,), reaction_scale=40.0))
    topics = [bagsource.TOPIC_BLOCKS, bagsource.TOPIC_JOINTS, bagsource.TOPIC_SETPOINTS,
              bagsource.TOPIC_METADATA]
    src = bagsource.open_run(tr.path)
    try:
        ours = list(src.messages(topics))
    finally:
        src.close()
    with bagio_open_run(tr.path) as reader:
        ref = [(c.topic.lstrip("/"), t, reader.deserialize(raw, c.msgtype))
               for c, t, raw in reader.messages(reader.connections)]
    assert len(ours) == len(ref) > bagsource.WINDOW
    for (topic, stamp, msg), (rtopic, rstamp, rmsg) in zip(ours, ref, strict=True):
        assert (topic, stamp) == (rtopic, rstamp)
        _same(msg, rmsg)
