"""The fault-injection benchmark's scenario registry (benchmarks/fault_bench.py): every scenario
registered once, where it is defined, and run in the order the shared graph needs."""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"


@pytest.fixture(scope="module")
def registry():
    sys.path.insert(0, str(BENCHMARKS))
    try:
        importlib.import_module("fault_injection")
        yield importlib.import_module("fault_bench")
    finally:
        sys.path.remove(str(BENCHMARKS))


def test_every_scenario_module_registers_its_functions(registry) -> None:
    modules = sorted(p.stem for p in BENCHMARKS.glob("fault_scenarios_*.py"))
    assert modules, "no scenario module"
    by_module: dict[str, list[str]] = {}
    for entry in registry.SCENARIOS.values():
        by_module.setdefault(entry.func.__module__, []).append(entry.name)
    assert sorted(by_module) == modules  # fault_injection.py imports every one of them
    for name in modules:
        module = sys.modules[name]
        defined = sorted(n.removeprefix("sc_") for n in vars(module) if n.startswith("sc_"))
        assert sorted(by_module[name]) == defined, name


def test_the_shared_graph_comes_first_and_the_reboot_last_on_it(registry) -> None:
    order = sorted(registry.SCENARIOS.values(), key=lambda s: s.order)
    shared = [s.name for s in order if not s.own_graph]
    assert shared and shared[-1] == "drive_reboot_mid_run"
    first_own = next(i for i, s in enumerate(order) if s.own_graph)
    assert all(s.own_graph for s in order[first_own:])


def test_a_scenario_module_loaded_twice_is_refused(registry) -> None:
    spec = importlib.util.spec_from_file_location("second_copy",
                                                  BENCHMARKS / "fault_scenarios_locks.py")
    module = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    before = dict(registry.SCENARIOS)
    with pytest.raises(ValueError, match="registered twice"):
        spec.loader.exec_module(module)
    registry.SCENARIOS.clear()
    registry.SCENARIOS.update(before)
