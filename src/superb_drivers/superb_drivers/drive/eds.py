"""Where the drives' EDS (``config/etel_cia402.eds``) is: the master's default object dictionary
of the drives, and the one the simulated drives are built from."""

from __future__ import annotations

from pathlib import Path


def default_eds_path() -> Path:
    """The EDS installed with the package (falls back to the source tree)."""
    try:
        from ament_index_python.packages import get_package_share_directory

        p = Path(get_package_share_directory("superb_drivers")) / "config" / "etel_cia402.eds"
        if p.is_file():
            return p
    except Exception:
        pass
    return Path(__file__).resolve().parents[2] / "config" / "etel_cia402.eds"
