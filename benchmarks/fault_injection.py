#!/usr/bin/env python3
"""Fault injection on the simulated rig: each scenario injects one fault and checks the outcome.

    source scripts/env.sh && python benchmarks/fault_injection.py [--json] [--only NAME ...]

Runs every scenario of the ``fault_scenarios_*.py`` modules (``--help`` lists them; what each
checks: docs/experiments.md) through the harness of fault_bench.py, and prints one line a
scenario, or {"scenarios": [{"name", "passed", "detail", "seconds"}]} with --json. The shared
rig graph is sim_rig's own composition with fault services, hosted by fault_rig_host.py; the
other scenarios open graphs of their own. A scenario is added in one place: a function
registered with ``fault_bench.scenario`` in one of the modules below (a new module: add it
below).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

# every scenario module registers its scenarios on import (fault_bench.run orders them)
import fault_scenarios_lifecycle  # noqa: F401
import fault_scenarios_locks  # noqa: F401
import fault_scenarios_rig  # noqa: F401
import fault_scenarios_stops  # noqa: F401
from fault_bench import run


def main(argv: list[str] | None = None) -> int:
    return run(argv, description=__doc__.splitlines()[0])


if __name__ == "__main__":
    sys.exit(main())
