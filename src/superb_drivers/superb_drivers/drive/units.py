"""Units on the bus (see docs/drives.md) and their conversion to SI, no I/O.

- position: encoder increments, 2^20 per revolution (0x608F), ``COUNTS_PER_RAD`` per rad;
- velocity: increments/s;
- torque: per mille of the motor rated torque 0x6076 (mNm), as CiA 402 defines for 0x6071,
  0x6072, 0x6077, 0x60B2. The master reads 0x6076 from each drive at start-up.
"""

from __future__ import annotations

import math

COUNTS_PER_REV = 1 << 20
COUNTS_PER_RAD = COUNTS_PER_REV / (2.0 * math.pi)
INT32_MIN, INT32_MAX = -(1 << 31), (1 << 31) - 1
INT16_MIN, INT16_MAX = -(1 << 15), (1 << 15) - 1


def rad_to_counts(rad: float, counts_per_rad: float = COUNTS_PER_RAD) -> int:
    """Round to the nearest increment; raises ValueError outside the int32 range."""
    c = math.floor(rad * counts_per_rad + 0.5)
    if not INT32_MIN <= c <= INT32_MAX:
        raise ValueError(f"position {rad} rad is outside the int32 increment range")
    return c


def counts_to_rad(counts: int, counts_per_rad: float = COUNTS_PER_RAD) -> float:
    return counts / counts_per_rad


def nm_to_permille(nm: float, rated_torque_nm: float) -> int:
    """Torque in Nm -> int16 per mille of the rated torque (saturates at the int16 range)."""
    v = math.floor(nm / rated_torque_nm * 1000.0 + 0.5)
    return max(INT16_MIN, min(INT16_MAX, v))


def permille_to_nm(permille: int, rated_torque_nm: float) -> float:
    return permille * rated_torque_nm / 1000.0
