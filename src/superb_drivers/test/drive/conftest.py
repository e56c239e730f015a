"""Fixtures for the drive master tests: simulated drives + the production master on one bus.

The test files follow the master's parts: start-up configuration (test_configure.py), profile
runs (test_profile.py), locks (test_locks.py), supervision (test_supervision.py), the SYNC
cycle (test_cycle.py), feedback samples (test_feedback.py), the SYNC history (test_history.py,
no bus), the bus' frame timing and load (test_bus_timing.py, no bus; test_bus_load.py), the
master in its cyclic process (test_remote.py, on the ``drives`` point-to-point link) and the
front both masters meet (test_front.py).
"""

from __future__ import annotations

import itertools
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from typing import Any

import can
import numpy as np
import pytest
from superb_drivers.drive.bus import make_bus
from superb_drivers.drive.limits import SampledTrajectory, model_axis_limits, resample
from superb_drivers.drive.master import DriveMaster, MasterConfig
from superb_drivers.sim.drive import SimulatedDriveSet
from superb_drivers.sim.plant import Plant, make_plant

from tests.harness.ros_graph import wait_until

_CHANNELS = itertools.count()
SIM_DRIVES = ("import sys; from superb_drivers.sim_rig.drives import main; "
              "sys.exit(main())")
JOINTS = ("actuator_1", "actuator_2")


def wait_for(cond: Callable[[], Any], timeout: float, what: str) -> Any:
    """Poll ``cond`` until truthy; fail with ``what`` after ``timeout`` s (no ROS node here)."""
    return wait_until(cond, timeout, what, spin=None, poll=0.005)


class Rig:
    """Plant + simulated drives + master on one virtual bus."""

    def __init__(self, pumped: bool = False, mute_tpdos: tuple[int, ...] = (),
                 **config: Any) -> None:
        """``pumped``: the sim_rig set-up: the drives' frames handled in the master's SYNC thread
        (``SimulatedDriveSet.pump``), both on :func:`make_bus` virtual buses. ``mute_tpdos``:
        indices of drives that never send a TPDO (from before the master starts)."""
        self.channel = f"drivetest-{next(_CHANNELS)}-{time.monotonic_ns()}"
        self.plant: Plant = make_plant("superb", "balanced")

        def bus() -> can.BusABC:
            if pumped:
                return make_bus("virtual", self.channel)
            return can.Bus(interface="virtual", channel=self.channel)

        self.sim = SimulatedDriveSet(self.plant, bus(), (1, 2), pumped=pumped).start()
        for k in mute_tpdos:
            self.sim.drives[k].tpdos_muted = True
        from superb_kinematics.params import load_params

        l1, l2 = model_axis_limits(load_params("superb"))
        self.limits = {"actuator_1": l1, "actuator_2": l2}
        self.events: list[str] = []
        # generous communication timeouts: the test machine is shared and often overloaded (a
        # 0.18 s pause of this process' bus threads aborted runs at the 0.05 s feedback_timeout)
        config = {"drive_heartbeat_timeout": 0.5, "drive_consumer_timeout": 0.5,
                  "rpdo_deadline": 0.2, "feedback_timeout": 0.3, **config}
        cfg = MasterConfig(joint_names=JOINTS, node_ids=(1, 2), limits=self.limits, **config)
        self.setpoints: list[tuple[float, list[float]]] = []  # (stamp, positions) per cycle
        self.master = DriveMaster(cfg, bus(), lock_actuator=self.plant.set_locked,
                                  on_event=self.events.append,
                                  pace=self.sim.pump if pumped else None)
        self.master.on_setpoints = lambda stamp, q, _tau: self.setpoints.append((stamp, q))
        self.master.start()

    def close(self) -> None:
        self.master.close()
        self.sim.stop()

    @staticmethod
    def cosine_move(joint: str, q0: float, delta: float, duration: float,
                    period: float = 1e-3) -> SampledTrajectory:
        t = np.arange(0.0, duration + 1e-12, period)
        q = q0 + 0.5 * delta * (1 - np.cos(np.pi * t / duration))
        return resample([joint], t, q[:, None], None, period)

    def axis(self, name: str) -> Any:
        return next(a for a in self.master.snapshot().axes if a.joint_name == name)

    def moving(self, wait: Callable[..., Any], delta: float, duration: float,
               progress: float) -> tuple[Any, float]:
        """Enable, start a cosine move of actuator_2 and return its run once ``progress`` is
        done."""
        m = self.master
        m.command(1)
        q1 = self.axis("actuator_2").position_setpoint
        run = m.start_profile(self.cosine_move("actuator_2", q1, delta, duration))
        wait(lambda: run.progress > progress or run.done.is_set(), 3.0, "profile under way")
        assert not run.done.is_set(), run.message
        return run, q1

    def set_tpdo1_valid(self, k: int, valid: bool) -> None:
        """CiA 301: bit 31 of a TPDO's COB-ID marks it not valid; drive k + 1 stops or
        resumes."""
        master = self.master
        with master.sdo.lock:
            master.nodes[k].sdo[0x1800][1].raw = (0 if valid else 0x80000000) | (0x180 + k + 1)

    def stall(self, seconds: float) -> None:
        """Block the master's SYNC loop for ``seconds`` (its next cycle waits for the state
        lock), as a descheduled or GIL-starved host does. The sleep is the stall being
        simulated."""
        with self.master.state.lock:
            time.sleep(seconds)

    def stamp_intervals(self) -> np.ndarray:
        return np.diff(np.array([s for s, _q in self.setpoints]))


@pytest.fixture
def rig_factory() -> Iterator[Callable[..., Rig]]:
    rigs: list[Rig] = []

    def make(**config: Any) -> Rig:
        rig = Rig(**config)
        rigs.append(rig)
        return rig

    yield make
    for r in rigs:
        r.close()


@pytest.fixture
def rig(rig_factory) -> Rig:
    return rig_factory()


@pytest.fixture
def wait() -> Callable[..., Any]:
    return wait_for


@pytest.fixture
def drives(tmp_path):
    """sim_drives in its own process on a point-to-point link; its socket path."""
    sock = str(tmp_path / "can.sock")
    proc = subprocess.Popen([sys.executable, "-c", SIM_DRIVES, "--p2p", "--socket", sock,
                             "--locked", "actuator_1"], stdout=subprocess.PIPE, text=True)
    assert "point-to-point" in proc.stdout.readline()
    yield sock
    proc.terminate()
    proc.wait(timeout=10)
