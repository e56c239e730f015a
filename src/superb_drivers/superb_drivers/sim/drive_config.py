"""What a simulated drive's servo and watch read of its object dictionary, in SI units."""

from __future__ import annotations

from typing import Protocol

from superb_drivers.drive import cia402 as c
from superb_drivers.drive.units import COUNTS_PER_RAD

__all__ = ["HARDWARE_TORQUE_LIMIT_NM", "ObjectGetter", "read_config"]

HARDWARE_TORQUE_LIMIT_NM = 131.0  # ETEL RTMBi140-100 peak torque


class ObjectGetter(Protocol):
    """Reads an object of the drive's dictionary: its value."""

    def __call__(self, index: int, subindex: int = 0) -> int | float: ...


def read_config(get: ObjectGetter) -> dict[str, float]:
    """The drive's configuration: ``rated`` torque (N m, 0x6076), servo gains ``kp``, ``kd``,
    ``ki``, ``tau_max`` (N m: 0x6072 of the rated torque, at most the hardware's peak),
    following-error ``fe_window`` (rad) and ``fe_timeout`` (s), software limits ``pmin``,
    ``pmax`` (rad), ``mode`` (0x6060), communication ``cycle`` (s, 0x1006) and ``hb_consumer``
    (0x1016 sub 1: producer id << 16 | time in ms)."""
    rated = float(get(c.RATED_TORQUE)) / 1000.0
    hb = int(get(c.CONSUMER_HEARTBEAT, 1))
    return dict(
        rated=rated,
        kp=float(get(c.SERVO_KP)), kd=float(get(c.SERVO_KD)),
        ki=float(get(c.SERVO_KI)),
        tau_max=min(HARDWARE_TORQUE_LIMIT_NM, float(get(c.MAX_TORQUE)) * rated / 1e3),
        fe_window=float(get(c.FOLLOWING_ERROR_WINDOW)) / COUNTS_PER_RAD,
        fe_timeout=float(get(c.FOLLOWING_ERROR_TIMEOUT)) / 1000.0,
        pmin=float(get(c.SOFTWARE_POSITION_LIMIT, 1)) / COUNTS_PER_RAD,
        pmax=float(get(c.SOFTWARE_POSITION_LIMIT, 2)) / COUNTS_PER_RAD,
        mode=float(get(c.MODES_OF_OPERATION)),
        cycle=float(get(c.COMM_CYCLE_PERIOD)) * 1e-6,
        hb_consumer=float(hb),  # 0x1016 sub 1: producer id << 16 | time ms
    )
