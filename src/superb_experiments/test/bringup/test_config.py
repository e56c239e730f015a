"""The real rig's parameter files: each loads into its node (every key a declared parameter,
every value accepted), each in a process of its own (a node reads the process' ROS arguments)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from superb_experiments.bringup.config import RIG_FILES, file_keys, rig_params_file


def check(node: str, path: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "superb_experiments.bringup.config", node,
                           str(path)], capture_output=True, text=True, timeout=120, check=False)


@pytest.mark.parametrize("node", sorted(RIG_FILES))
def test_each_rig_file_loads_into_its_node(node: str) -> None:
    path = rig_params_file(node)
    assert path.is_file(), path
    assert file_keys(path, node)  # a section of its own, not empty
    res = check(node, path)
    assert res.returncode == 0, res.stdout + res.stderr


def test_an_undeclared_key_and_a_refused_value_are_found(tmp_path: Path) -> None:
    typo = tmp_path / "typo.yaml"
    typo.write_text("sequencer:\n  ros__parameters:\n    drive_timeot: 0.5\n")
    res = check("sequencer", typo)
    assert res.returncode == 1 and "drive_timeot: not a parameter of sequencer" in res.stdout
    bad = tmp_path / "bad.yaml"
    # the master must stop the drives before their own following-error window does
    bad.write_text("drive_node:\n  ros__parameters:\n    following_error_limit: 0.5\n")
    res = check("drive_node", bad)
    assert res.returncode == 1 and "following_error_limit" in res.stdout, res.stdout
    out_of_range = tmp_path / "range.yaml"
    out_of_range.write_text("loadcell_node:\n  ros__parameters:\n    block_size: 0\n")
    res = check("loadcell_node", out_of_range)
    assert res.returncode == 1 and "block_size" in res.stdout, res.stdout
