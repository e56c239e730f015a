"""The SYNC cycle lock-stepped with the simulated drives (drive/lock_step.py, drive/clock.py):
the rig's own timeouts, a starved host that slows the simulation instead of faulting it, the
stopped clock named, the real-time cap; in one process (the pumped drives, on the bus that
keeps the SYNC's stamp) and in the rig's layout (the master's cyclic process, the drives in a
process of their own on the point-to-point link)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest
from superb_drivers.drive.clock import LockStepClock
from superb_drivers.drive.cyclic_messages import BusSpec
from superb_drivers.drive.remote import CyclicMaster

from .conftest import SIM_DRIVES, wait_for
from .test_remote import config

#: the real rig's watchdogs (config/drives.yaml), not the relaxed values of the other tests
RIG_TIMEOUTS = {"drive_heartbeat_timeout": 0.2, "drive_consumer_timeout": 0.2,
                "rpdo_deadline": 0.05, "feedback_timeout": 0.05}


def test_the_clock_holds_the_cycle_and_never_runs_back() -> None:
    clock = LockStepClock()
    t0 = clock.start()
    assert clock.now() == t0  # held: the wall clock goes on, the clock does not
    clock.hold(t0 + 5.0)
    assert clock.now() == t0 + 5.0
    clock.hold(t0 + 1.0)  # earlier: ignored
    assert clock.now() == t0 + 5.0
    clock.release()  # from 5 s on, with the wall clock
    a = clock.now()
    assert t0 + 5.0 <= a < t0 + 5.5
    assert clock.now() >= a


def stall_drives(rig, seconds: float) -> threading.Thread:
    """Block the simulated drives for ``seconds`` (their SYNC handling waits for the drive
    set's lock), as a descheduled devices' process does; returns the stalling thread."""
    held = threading.Event()

    def hold() -> None:
        with rig.sim._lock:
            held.set()
            time.sleep(seconds)  # the stall being simulated

    t = threading.Thread(target=hold, daemon=True)
    t.start()
    assert held.wait(2.0)
    return t


def test_a_starved_simulation_slows_down_with_the_rigs_timeouts(rig_factory, wait):
    rig = rig_factory(pumped=True, lock_step=True, **RIG_TIMEOUTS)
    m = rig.master
    assert "enabled" in m.command(1)
    wait(lambda: len(rig.setpoints) > 50, 3.0, "setpoints")
    clock = m.state.clock
    before_cycles, before_t = m.loop.cycles, clock.now()
    # 0.4 s: twice the heartbeat timeouts, eight times the feedback timeout and RPDO deadline
    stall_drives(rig, 0.4).join()
    assert m.wait_cycles(100)
    snap = m.snapshot()
    assert snap.safety_message == "", snap.safety_message
    assert all(a.enabled and not a.fault for a in snap.axes), snap.axes
    assert all(not d.watch.hb_lost for d in rig.sim.drives)
    # simulated time is the cycles' count, whatever the wall clock did meanwhile
    T = m.config.sync_period
    advanced = clock.now() - before_t
    assert advanced == pytest.approx((m.loop.cycles - before_cycles) * T, abs=2 * T)
    assert m.lost_sync_cycles == 0
    # the stamps never go back; at rest (catch-up bound 0 here) the stall slips them forward
    d = rig.stamp_intervals()
    assert np.all(d > T - 1e-6)
    pacer = m.loop.pacer
    assert pacer is not None and pacer.clock_stops == 0


def test_a_move_through_a_stall_runs_on_plant_time(rig_factory, wait):
    """Lock-stepped, a 0.3 s stall of the drives mid-move is invisible to the plant: it steps one
    period per cycle, the setpoints are stamped one period apart, the move completes with the
    rig's timeouts."""
    rig = rig_factory(pumped=True, lock_step=True, sync_catch_up=1.0,
                      sync_catch_up_in_profile=2.0, **RIG_TIMEOUTS)
    m = rig.master
    run, q1 = rig.moving(wait, 0.2, 0.6, 0.2)
    cycles0, plant0 = m.loop.cycles, rig.plant.t
    stall_drives(rig, 0.3).join()
    assert run.done.wait(5.0)
    assert run.success, run.message
    T = m.config.sync_period
    # read in this order: the loop runs on between the reads (at most a few cycles)
    plant1, cycles1 = rig.plant.t, m.loop.cycles
    assert plant1 - plant0 == pytest.approx((cycles1 - cycles0) * T, abs=5 * T)
    assert (cycles1 - cycles0) * T < 0.6  # (the move's rest, not the stall, in plant time)
    assert np.abs(rig.stamp_intervals() - T).max() < 1e-6
    assert m.snapshot().safety_message == ""
    wait(lambda: abs(rig.axis("actuator_2").position - (q1 + 0.2)) < 1e-3, 2.0, "at the goal")


def test_a_stopped_simulated_clock_is_named(rig_factory, wait):
    rig = rig_factory(pumped=True, lock_step=True, lock_step_guard=0.3, lock_step_straggler=0.05,
                      **RIG_TIMEOUTS)
    m = rig.master
    assert "enabled" in m.command(1)
    wait(lambda: len(rig.setpoints) > 20, 3.0, "setpoints")
    rig.sim.stop()  # the devices' process gone
    wait(lambda: "simulated clock stopped" in m.snapshot().safety_message, 3.0,
         "the stopped clock named")
    # the cycle goes on (on the wall clock), so the stop and the master's other checks run
    cycles = m.loop.cycles
    assert m.wait_cycles(50, timeout=2.0), (cycles, m.loop.cycles)
    assert not m.snapshot().armed


def test_the_real_time_factor_caps_simulated_time(rig_factory, wait):
    rig = rig_factory(pumped=True, lock_step=True, real_time_factor=0.5, **RIG_TIMEOUTS)
    m = rig.master
    wait(lambda: m.loop.cycles > 10, 3.0, "cycles")
    c0, w0 = m.loop.cycles, time.monotonic()
    assert m.wait_cycles(100, timeout=5.0)
    c1, w1 = m.loop.cycles, time.monotonic()
    # at half real time 100 cycles of 1 ms take at least 0.2 s of wall time (less than that,
    # the cap would not hold; the machine may be slower, never faster)
    assert (w1 - w0) >= 0.9 * (c1 - c0) * m.config.sync_period / 0.5


@pytest.fixture
def drives_process(tmp_path) -> Iterator[tuple[str, subprocess.Popen[str]]]:
    """sim_drives in its own process on a point-to-point link: (socket path, process)."""
    sock = str(tmp_path / "can.sock")
    proc = subprocess.Popen([sys.executable, "-c", SIM_DRIVES, "--p2p", "--socket", sock],
                            stdout=subprocess.PIPE, text=True)
    assert "point-to-point" in (proc.stdout.readline() if proc.stdout else "")
    yield sock, proc
    if proc.poll() is None:
        proc.send_signal(signal.SIGCONT)
        proc.terminate()
    proc.wait(timeout=10)


def test_in_the_rigs_layout_a_stalled_devices_process_slows_the_cycle(drives_process):
    sock, proc = drives_process
    # the rig's watchdogs; the SDO path (configuration, state commands) is still on the wall
    # clock (sdo_timeout, state_timeout of test_remote)
    cfg = replace(config(), lock_step=True, **RIG_TIMEOUTS)
    master = CyclicMaster(cfg, BusSpec("unix-p2p", sock), priority=0)
    try:
        master.start()
        wait_for(lambda: master.feedback_sample() is not None, 5.0, "feedback")
        master.command(1)
        cycles = master.snapshot().cycles
        wait_for(lambda: master.snapshot().cycles > cycles + 100, 5.0, "cycles")
        os.kill(proc.pid, signal.SIGSTOP)  # the devices' process descheduled for 0.4 s
        time.sleep(0.4)
        os.kill(proc.pid, signal.SIGCONT)
        cycles = master.snapshot().cycles
        wait_for(lambda: master.snapshot().cycles > cycles + 300, 5.0, "cycles after")
        snap = master.snapshot()
        assert snap.safety_message == "", snap.safety_message
        assert all(a.enabled and not a.fault for a in snap.axes), snap.axes
        # the devices' process hung (stopped longer than the guard): its clock stopped, named
        # as such (a killed one is seen by the link itself: "CAN peer ... gone")
        os.kill(proc.pid, signal.SIGSTOP)
        try:
            wait_for(lambda: "simulated clock stopped" in master.snapshot().safety_message,
                     5.0, "the stopped clock named")
        finally:
            os.kill(proc.pid, signal.SIGCONT)
    finally:
        master.close()
