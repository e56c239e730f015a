"""The two-host tests need a pytest process of their own.

Fast DDS keeps what the first participant of a process found (its network interfaces, the
built-in transports); a participant made later inside the rig's network namespace then never
discovers the rig host (measured: the rig probe saw no drive/state in 90 s after any other topic
test had run in the same process; alone, the same test passed in 18 s). scripts/run_tests.sh
therefore runs tests/lab in a second pytest process; collected together with other tests, the
two-host tests are skipped with that reason.
"""

from __future__ import annotations

from pathlib import Path

import pytest

LAB = Path(__file__).resolve().parent


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    def in_lab(item: pytest.Item) -> bool:
        return LAB in Path(str(item.path)).resolve().parents

    if all(in_lab(i) for i in items):
        return
    skip = pytest.mark.skip(reason="two hosts: run tests/lab in a pytest process of its own "
                            "(scripts/run_tests.sh does; tests/lab/conftest.py says why)")
    for item in items:
        if in_lab(item) and "two_hosts" in item.nodeid:
            item.add_marker(skip)
