"""`ros2 run` / `ros2 pkg executables` through scripts/env.sh, as a researcher uses them."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PYTHON_PACKAGES = ["superb_kinematics", "superb_drivers", "superb_experiments"]


def in_env(command: str, path_prefix: str | None = None, timeout: float = 120
           ) -> subprocess.CompletedProcess:
    """Run a bash command after sourcing scripts/env.sh in a clean-ish environment."""
    env = {k: v for k, v in os.environ.items() if k not in ("SUPERB_REAL_ROS2",)}
    # forget the shim that the test process itself may have on PATH
    env["PATH"] = ":".join(p for p in env["PATH"].split(":") if not p.endswith("ros2-shim"))
    if path_prefix:
        env["PATH"] = f"{path_prefix}:{env['PATH']}"
    return subprocess.run(
        ["bash", "-c", f"source scripts/env.sh && {command}"], cwd=ROOT, env=env,
        capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL, check=False,
    )


def executables(package: str) -> list[str]:
    result = in_env(f"ros2 pkg executables {package}")
    assert result.returncode == 0, result.stderr
    names = []
    for line in result.stdout.splitlines():
        pkg, exe = line.split()
        assert pkg == package
        names.append(exe)
    return names


@pytest.mark.parametrize("package", PYTHON_PACKAGES)
def test_each_python_package_has_executables_with_help(package: str) -> None:
    names = executables(package)
    assert names, f"{package} has no executables"
    for exe in names:
        result = in_env(f"ros2 run {package} {exe} --help", timeout=30)
        assert result.returncode == 0, f"{package} {exe} --help failed:\n{result.stderr}"
        assert "usage" in result.stdout.lower(), f"{package} {exe} --help printed no usage"


def test_ros2_run_of_unknown_package_or_executable_fails_clearly() -> None:
    result = in_env("ros2 run no_such_package foo")
    assert result.returncode != 0 and "not found" in result.stderr.lower()
    result = in_env("ros2 run superb_experiments no_such_executable")
    assert result.returncode != 0 and "no executable found" in result.stderr.lower()


def test_ros2_run_passes_arguments_through() -> None:
    result = in_env("ros2 run superb_experiments interface_probe check --timeout nonsense")
    assert result.returncode == 2 and "invalid float value" in result.stderr


def test_env_never_shadows_a_real_ros2(tmp_path: Path) -> None:
    fake = tmp_path / "ros2"
    fake.write_text("#!/bin/sh\necho real-ros2 \"$@\"\n")
    fake.chmod(0o755)
    result = in_env("command -v ros2 && ros2 pkg list", path_prefix=str(tmp_path))
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[0] == str(fake)
    assert "real-ros2 pkg list" in result.stdout


def test_env_sets_log_dir_inside_checkout_and_localhost_discovery() -> None:
    result = in_env('echo "$ROS_LOG_DIR|$ROS_AUTOMATIC_DISCOVERY_RANGE|$AMENT_PREFIX_PATH"')
    log_dir, discovery, ament = result.stdout.strip().split("|")
    assert Path(log_dir).resolve().is_relative_to(ROOT)
    assert discovery == "LOCALHOST"
    assert str(ROOT / ".venv") in ament.split(":")
