"""CAN FD frame layout of the load-cell DAQ, with vectorised encode/decode (numpy, no ROS).

Classic CAN cannot carry 10 kHz x 3 channels, so the DAQ sends 64-byte CAN FD frames, each with
several consecutive samples of all three cells and the hardware sample counter of its first sample.

Layout (version 1), all multi-byte fields little-endian; see docs/loadcells.md::

    byte  0..3   counter   uint32, DAQ sample counter of the first sample in the frame (wraps 2^32)
    byte  4      count     number of valid samples in the frame, 1..SAMPLES_PER_FRAME
    byte  5      status    bit 0 ADC over-range, bit 1 DAQ buffer overrun, bit 2 clock unlocked
    byte  6..59  samples   SAMPLES_PER_FRAME x 3 channels x int24 (two's complement),
                           sample-major: sample s, channel c at 6 + 9 s + 3 c (unused ones zero)
    byte 60      version   LAYOUT_VERSION
    byte 61..63  reserved  zero

6 samples x 3 channels x 3 bytes = 54 bytes + 6 header + 4 trailer = 64 bytes, so 10 kHz needs
10000 / 6 = 1666.7 frames/s (at 2 Mbit/s data phase a 64-byte frame takes about 0.3 ms: ~50 % load).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import can

FRAME_BYTES = 64
SAMPLES_PER_FRAME = 6
NUM_CHANNELS = 3
HEADER_BYTES = 6
SAMPLE_BYTES = 3 * NUM_CHANNELS
VERSION_OFFSET = HEADER_BYTES + SAMPLES_PER_FRAME * SAMPLE_BYTES  # 60
LAYOUT_VERSION = 1
COUNTER_MODULUS = 1 << 32
DEFAULT_ARBITRATION_ID = 0x0A0
INT24_MIN = -(1 << 23)
INT24_MAX = (1 << 23) - 1

STATUS_ADC_OVERRANGE = 0x01
STATUS_DAQ_OVERRUN = 0x02
STATUS_CLOCK_UNLOCKED = 0x04

assert VERSION_OFFSET + 4 == FRAME_BYTES


class FrameError(ValueError):
    """Bad arguments to the frame encoder."""


def encode_frames(
    counters: np.ndarray | Sequence[int],
    samples: np.ndarray,
    counts: np.ndarray | Sequence[int] | None = None,
    status: np.ndarray | Sequence[int] | int = 0,
) -> np.ndarray:
    """Encode M frames into an (M, 64) uint8 array.

    counters: (M,) first-sample counter of each frame (taken mod 2^32).
    samples: (M, SAMPLES_PER_FRAME, 3) integer raw counts within the signed 24-bit range.
    counts: (M,) valid samples per frame (default: all); samples beyond the count are zeroed.
    """
    samples = np.asarray(samples)
    if samples.ndim != 3 or samples.shape[1:] != (SAMPLES_PER_FRAME, NUM_CHANNELS):
        raise FrameError(f"samples must be (M, {SAMPLES_PER_FRAME}, 3), got {samples.shape}")
    m = samples.shape[0]
    if np.any(samples < INT24_MIN) or np.any(samples > INT24_MAX):
        raise FrameError("raw counts outside the signed 24-bit range")
    cnt = (
        np.full(m, SAMPLES_PER_FRAME, dtype=np.int64)
        if counts is None
        else np.asarray(counts, dtype=np.int64).reshape(m)
    )
    if np.any(cnt < 1) or np.any(cnt > SAMPLES_PER_FRAME):
        raise FrameError(f"sample count per frame must be 1..{SAMPLES_PER_FRAME}")
    ctr = np.asarray(counters, dtype=np.int64).reshape(m) % COUNTER_MODULUS
    out = np.zeros((m, FRAME_BYTES), dtype=np.uint8)
    out[:, 0:4] = ctr.astype("<u4").view(np.uint8).reshape(m, 4)
    out[:, 4] = cnt
    out[:, 5] = np.broadcast_to(np.asarray(status, dtype=np.uint8), (m,))
    valid = np.arange(SAMPLES_PER_FRAME)[None, :] < cnt[:, None]
    raw = np.where(valid[:, :, None], samples, 0).astype(np.int64) & 0xFFFFFF
    packed = np.empty((m, SAMPLES_PER_FRAME, NUM_CHANNELS, 3), dtype=np.uint8)
    packed[..., 0] = raw & 0xFF
    packed[..., 1] = (raw >> 8) & 0xFF
    packed[..., 2] = (raw >> 16) & 0xFF
    out[:, HEADER_BYTES:VERSION_OFFSET] = packed.reshape(m, -1)
    out[:, VERSION_OFFSET] = LAYOUT_VERSION
    return out


@dataclass
class DecodedFrames:
    """M valid frames, decoded."""

    counter: np.ndarray  # (M,) int64, counter of the first sample, 0..2^32-1
    count: np.ndarray  # (M,) int64 valid samples per frame
    status: np.ndarray  # (M,) uint8
    raw: np.ndarray  # (M, SAMPLES_PER_FRAME, 3) int32 raw counts
    rx_time: np.ndarray  # (M,) float64 host receive time, s (epoch)

    def __len__(self) -> int:
        return int(self.counter.shape[0])


def decode_frames(data: np.ndarray, rx_time: np.ndarray | None = None) -> DecodedFrames:
    """Decode an (M, 64) uint8 array of already validated frames (no checks here)."""
    data = np.asarray(data, dtype=np.uint8).reshape(-1, FRAME_BYTES)
    m = data.shape[0]
    counter = np.ascontiguousarray(data[:, 0:4]).view("<u4").reshape(m).astype(np.int64)
    body = data[:, HEADER_BYTES:VERSION_OFFSET].reshape(m, SAMPLES_PER_FRAME, NUM_CHANNELS, 3)
    b = body.astype(np.int32)
    raw = b[..., 0] | (b[..., 1] << 8) | (b[..., 2] << 16)
    raw = (raw ^ 0x800000) - 0x800000  # sign-extend 24 -> 32 bit
    times = np.zeros(m) if rx_time is None else np.asarray(rx_time, dtype=np.float64).reshape(m)
    return DecodedFrames(
        counter=counter,
        count=data[:, 4].astype(np.int64),
        status=data[:, 5].copy(),
        raw=raw.astype(np.int32),
        rx_time=times,
    )


def check_payloads(data: np.ndarray) -> np.ndarray:
    """Per-frame rejection reason for (M, 64) payloads: '' = valid (vectorised)."""
    reasons = np.full(data.shape[0], "", dtype=object)
    bad_version = data[:, VERSION_OFFSET] != LAYOUT_VERSION
    bad_reserved = np.any(data[:, VERSION_OFFSET + 1 :] != 0, axis=1)
    cnt = data[:, 4]
    bad_count = (cnt < 1) | (cnt > SAMPLES_PER_FRAME)
    reasons[bad_reserved] = "reserved_bytes_not_zero"
    reasons[bad_count] = "bad_sample_count"
    reasons[bad_version] = "bad_layout_version"
    return reasons


@dataclass
class FrameBatch:
    """Valid frames of one read, plus what was dropped and why."""

    frames: DecodedFrames
    rejected: Counter[str] = field(default_factory=Counter)
    foreign: int = 0  # frames with another arbitration id (other traffic on the bus, not errors)


def _empty_decoded() -> DecodedFrames:
    return decode_frames(np.zeros((0, FRAME_BYTES), dtype=np.uint8), np.zeros(0))


def batch_from_messages(messages: Iterable[can.Message], arbitration_id: int) -> FrameBatch:
    """Validate python-can messages and decode the good ones in one vectorised pass.

    Frames with another arbitration id are counted as foreign; frames with our id that are
    error/remote frames, not CAN FD, or not 64 bytes long, or whose payload fails
    `check_payloads`, are dropped and counted by reason.
    """
    rejected: Counter[str] = Counter()
    foreign = 0
    payloads: list[bytes] = []
    times: list[float] = []
    for msg in messages:
        if msg.is_error_frame:
            rejected["error_frame"] += 1
            continue
        if msg.arbitration_id != arbitration_id or msg.is_extended_id:
            foreign += 1
            continue
        if msg.is_remote_frame:
            rejected["remote_frame"] += 1
        elif not msg.is_fd:
            rejected["not_can_fd"] += 1
        elif msg.dlc != FRAME_BYTES or len(msg.data) != FRAME_BYTES:
            rejected["bad_length"] += 1
        else:
            payloads.append(bytes(msg.data))
            times.append(msg.timestamp)
    if not payloads:
        return FrameBatch(_empty_decoded(), rejected, foreign)
    data = np.frombuffer(b"".join(payloads), dtype=np.uint8).reshape(-1, FRAME_BYTES)
    rx = np.asarray(times, dtype=np.float64)
    reasons = check_payloads(data)
    ok = reasons == ""
    if not np.all(ok):
        rejected.update(str(r) for r in reasons[~ok])
        data, rx = data[ok], rx[ok]
    return FrameBatch(decode_frames(data, rx), rejected, foreign)
