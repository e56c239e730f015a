"""Fixtures of the commissioning tests: the simulated rig's drives and DAQ in the test process,
each on a private python-can virtual channel (``commissioning.sim.SimulatedDevices``, the
devices ``commission --sim`` checks)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import replace
from typing import Any

import pytest
from superb_drivers.commissioning.settings import DaqSettings, DriveSettings
from superb_drivers.commissioning.sim import SimulatedDevices

from tests.harness.ros_graph import wait_until


@pytest.fixture
def sim_drives() -> Iterator[SimulatedDevices]:
    with SimulatedDevices(daq=False) as devices:
        yield devices


@pytest.fixture
def sim_daq() -> Iterator[SimulatedDevices]:
    with SimulatedDevices(drives=False) as devices:
        yield devices


@pytest.fixture
def drive_settings(sim_drives: SimulatedDevices) -> DriveSettings:
    """drive_node's defaults with config/drives.yaml's margin, on the simulated drives."""
    return sim_drives.drive_settings(DriveSettings(range_margin=0.02))


@pytest.fixture
def daq_settings(sim_daq: SimulatedDevices) -> DaqSettings:
    """loadcell_node's defaults, one second of samples, on the simulated DAQ."""
    return sim_daq.daq_settings(replace(DaqSettings(), seconds=1.0))


@pytest.fixture
def wait() -> Callable[..., Any]:
    def wait_for(cond: Callable[[], Any], timeout: float, what: str) -> Any:
        return wait_until(cond, timeout, what, spin=None, poll=0.005)
    return wait_for
