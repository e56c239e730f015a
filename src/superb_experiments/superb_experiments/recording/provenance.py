"""Where a run's software came from: the checkout, its git commit, the package version, and
the free disk space beside the bag (recorded in run.yaml)."""

from __future__ import annotations

import os
import shutil
import subprocess
from importlib import metadata as importlib_metadata
from pathlib import Path


def checkout_root() -> Path:
    """The checkout: $SUPERB_ROOT (set by scripts/env.sh), else the working directory."""
    return Path(os.environ.get("SUPERB_ROOT") or os.getcwd())


def git_commit(root: Path) -> str:
    """``git rev-parse HEAD`` of ``root`` (with ``+dirty`` for local changes), or ''."""
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
            timeout=5, check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True, text=True, timeout=5, check=False,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""
    return head + ("+dirty" if dirty else "")


def software_version() -> str:
    try:
        return importlib_metadata.version("superb_experiments")
    except importlib_metadata.PackageNotFoundError:
        return "unknown"


def free_mb(path: Path) -> float:
    """Free space (MB) of the file system holding ``path`` (or its nearest existing parent)."""
    probe = path
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    return shutil.disk_usage(probe).free / 1e6
