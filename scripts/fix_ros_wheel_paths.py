#!/usr/bin/env python3
"""Rewrite build-host paths baked into the ROS 2 Jazzy wheels' CMake export files.

The registry wheels were built under ``/opt/python/cp311-cp311``; their CMake exports and ament
index entries still name that prefix (Python headers, numpy headers, parent prefix paths), so a
colcon build of our own interface package fails to find them. This rewrites those paths to this
venv's real locations. Idempotent: a second run finds nothing left to change.

Run with the venv's Python: ``.venv/bin/python scripts/fix_ros_wheel_paths.py``.
"""

from __future__ import annotations

import argparse
import sys
import sysconfig
from pathlib import Path

BUILD_PREFIX = "/opt/python/cp311-cp311"


def replacements() -> list[tuple[str, str]]:
    """Most specific first, so the general prefix rule does not mangle the others."""
    import numpy

    return [
        (f"{BUILD_PREFIX}/lib/python3.11/site-packages/numpy/_core/include", numpy.get_include()),
        (f"{BUILD_PREFIX}/include/python3.11", sysconfig.get_paths()["include"]),
        (BUILD_PREFIX, sys.prefix),
    ]


def fix_tree(root: Path) -> int:
    """Rewrite every text file under root that names the build prefix; return files changed."""
    rules = replacements()
    changed = 0
    for path in root.rglob("*"):
        if not path.is_file() or path.is_symlink():
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except (UnicodeDecodeError, OSError):
            continue
        if BUILD_PREFIX not in text:
            continue
        for old, new in rules:
            text = text.replace(old, new)
        path.write_text(text, encoding="utf-8")
        changed += 1
    return changed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--prefix", default=sys.prefix, help="venv prefix (default: this Python's)")
    args = parser.parse_args(argv)
    share = Path(args.prefix) / "share"
    if not share.is_dir():
        print(f"error: {share} does not exist; is {args.prefix} the ROS venv?", file=sys.stderr)
        return 1
    changed = fix_tree(share)
    print(f"fix_ros_wheel_paths: rewrote {changed} file(s) under {share}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
