"""The counters of one simulated drive (for tests); imports nothing else of the package."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["DriveStats"]


@dataclass
class DriveStats:
    """Counters of one simulated drive: SYNCs seen, RPDOs received (and those refused for their
    length), TPDOs sent, the EMCY error codes sent (in order)."""

    syncs: int = 0
    rpdos: int = 0
    bad_rpdos: int = 0
    tpdos: int = 0
    emcys: list[int] = field(default_factory=list)
