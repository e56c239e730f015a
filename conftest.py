"""Workspace-wide pytest configuration: the topic-level test harness (tests/harness)."""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))

LOG_ROOT = ROOT / "log" / "tests"


def _ros_available() -> bool:
    try:
        import rclpy  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.hookimpl(tryfirst=True, hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo) -> Iterator[None]:
    outcome = yield
    report = outcome.get_result()
    setattr(item, f"rep_{report.when}", report)


@pytest.fixture
def ros_graph(request: pytest.FixtureRequest) -> Iterator[object]:
    """A private ROS graph for one test (own ROS_DOMAIN_ID, localhost-only discovery).

    Use ``ros_graph.start(pkg, exe, ...)`` to start executables, ``ros_graph.node`` for an
    in-process node, and ``ros_graph.wait_until`` / ``wait_for_topic`` instead of sleeps. Child
    logs are attached to the report when the test fails; all processes are stopped at teardown.
    """
    if not _ros_available():
        pytest.fail("rclpy is not importable: run the tests through 'make test' (scripts/env.sh)")
    from tests.harness.ros_graph import RosGraph, allocate_domain_id, graph_environment

    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", request.node.nodeid)[-120:]
    log_dir = LOG_ROOT / safe
    (log_dir / "ros").mkdir(parents=True, exist_ok=True)
    domain_id = allocate_domain_id()
    env = graph_environment(domain_id, log_dir)
    graph = RosGraph(domain_id=domain_id, log_dir=log_dir, env=env)
    try:
        yield graph
    finally:
        failed = any(
            getattr(request.node, f"rep_{w}", None) is not None
            and getattr(request.node, f"rep_{w}").failed
            for w in ("setup", "call")
        )
        graph.close()
        if failed:
            sys.stderr.write(f"\n===== logs of {request.node.nodeid} (domain {domain_id}) =====\n")
            sys.stderr.write(graph.logs() + "\n")


@pytest.fixture
def tmp_bags(tmp_path: Path) -> Path:
    """A private bags folder for a test."""
    path = tmp_path / "bags"
    path.mkdir()
    return path


def pytest_configure(config: pytest.Config) -> None:
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    config.addinivalue_line("markers", "topic: topic-level test (real nodes over real DDS)")
    config.addinivalue_line(
        "markers", "sim_e2e: whole experiments on the simulated rig (sim_rig + recorder + "
        "sequencer + kinematics_node); select or deselect with -m")
    config.addinivalue_line(
        "markers", "two_hosts: the rig and the lab on two network namespaces (tests/lab; "
        "skipped, saying why, where namespaces cannot be made; docs/lab-network.md)")
