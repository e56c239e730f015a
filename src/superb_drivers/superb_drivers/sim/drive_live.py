"""What a simulated drive's cyclic path reads without its object dictionary: the objects
computed from the device state (statusword, actual values: read over SDO through canopen's read
callback, packed into TPDOs directly, :mod:`.drive_pdo`) and the struct of each cyclic object
it stores (the target position and torque offset the RPDOs write)."""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterable
from typing import Protocol

import canopen

from superb_drivers.drive import cia402 as c
from superb_drivers.drive.units import COUNTS_PER_RAD
from superb_drivers.sim.plant import Plant
from superb_drivers.sim.servo import CspServo


class LiveDrive(Protocol):
    """What :func:`live_objects` reads of a simulated drive (``drive_protocol.SimulatedDrive``,
    which imports this module: a protocol, not an import back)."""

    axis: int
    plant: Plant
    servo: CspServo
    _cfg: dict[str, float]
    _error_code: int

    def statusword(self) -> int: ...

    def get(self, index: int, subindex: int = 0) -> int | float: ...

__all__ = ["LiveDrive", "cyclic_layouts", "live_objects"]


def live_objects(drive: LiveDrive) -> dict[int, Callable[[], int]]:
    """Index (subindex 0) -> the object's value now, computed from ``drive``'s state, in the
    object's units (counts, per mille of the rated torque, ...)."""
    axis, plant, servo = drive.axis, drive.plant, drive.servo

    def torque() -> int:
        rated = drive._cfg.get("rated", 40.0)
        return max(-32768, min(32767, round(servo.torque_command / rated * 1000.0)))

    return {
        c.STATUSWORD: drive.statusword,
        c.POSITION_ACTUAL: lambda: plant.encoder_counts(axis),
        c.VELOCITY_ACTUAL: lambda: round(servo.velocity * COUNTS_PER_RAD),
        c.TORQUE_ACTUAL: torque,
        c.MODES_DISPLAY: lambda: int(drive.get(c.MODES_OF_OPERATION)),
        c.FOLLOWING_ERROR_ACTUAL: lambda: round(
            (servo.target - plant.position(axis)) * COUNTS_PER_RAD),
        c.POSITION_DEMAND: lambda: round(servo.target * COUNTS_PER_RAD),
        c.ERROR_CODE: lambda: drive._error_code,
        c.ERROR_REGISTER: lambda: 0x01 if drive._error_code else 0,
    }


def cyclic_layouts(node: canopen.LocalNode, indexes: Iterable[int]) -> dict[int, struct.Struct]:
    """Index -> the struct of its type (subindex 0, from the node's EDS), for those of
    ``indexes`` that are of a fixed-size struct type."""
    out = {}
    for index in indexes:
        obj = node._find_object(index, 0)
        st = obj.STRUCT_TYPES.get(obj.data_type)
        if isinstance(st, struct.Struct):
            out[index] = st
    return out
