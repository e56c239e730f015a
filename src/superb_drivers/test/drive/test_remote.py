"""The drive master in its cyclic process (superb_drivers.drive.remote.CyclicMaster and
superb_drivers.drive.cyclic_process) against simulated drives in a process of their own
(``sim_drives --p2p``): the real protocol across three processes, with the real-rig defaults
(nothing auto-confirmed: the lock is confirmed explicitly)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from superb_drivers.drive.bus import make_bus
from superb_drivers.drive.config import MasterConfig
from superb_drivers.drive.cyclic_messages import BusSpec
from superb_drivers.drive.limits import TrajectoryRejected, model_axis_limits, resample
from superb_drivers.drive.master import DriveMaster
from superb_drivers.drive.remote import CyclicMaster
from superb_drivers.drive.state import DriveError

from tests.harness.ros_graph import wait_until

# generous communication timeouts: the test machine is shared and often overloaded
TIMEOUTS = {"drive_heartbeat_timeout": 1.0, "drive_consumer_timeout": 1.0, "rpdo_deadline": 0.5,
            "feedback_timeout": 0.5, "sdo_timeout": 2.0, "state_timeout": 5.0}


def config() -> MasterConfig:
    from superb_kinematics.params import load_params

    l1, l2 = model_axis_limits(load_params("superb"))
    return MasterConfig(limits={"actuator_1": l1, "actuator_2": l2}, **TIMEOUTS)


def wait(cond, timeout: float, what: str):
    return wait_until(cond, timeout, what, spin=None, poll=0.01)


def move(master, q0: float, delta: float, duration: float = 0.6):
    t = np.linspace(0.0, duration, 61)
    s = 0.5 - 0.5 * np.cos(np.pi * t / duration)
    return resample(["actuator_2"], t, (q0 + delta * s)[:, None], None,
                    master.config.sync_period)


def test_a_profile_runs_in_the_cyclic_process_and_its_results_come_back(drives):
    master = CyclicMaster(config(), BusSpec("unix-p2p", drives), priority=0)
    try:
        master.start()
        assert master.configured and master.active
        wait(lambda: master.feedback_sample() is not None, 5.0, "feedback")
        assert "SCHED_OTHER" in master.realtime  # priority 0: the scheduler left alone
        with pytest.raises(TrajectoryRejected, match="not armed"):  # raised there, seen here
            master.start_profile(move(master, master.snapshot().axes[1].position, 0.1))
        assert "locked" in master.set_lock("actuator_1", True, True)
        with pytest.raises(DriveError):
            master.command(1, ["actuator_1"])  # a locked axis is never enabled
        master.command(1, ["actuator_2"])
        streamed: list[tuple[float, list[float], list[float]]] = []
        master.on_setpoints = lambda stamp, q, tau: streamed.append((stamp, q, tau))
        q0 = master.snapshot().axes[1].position
        traj = move(master, q0, 0.2)
        run = master.start_profile(traj)
        assert run.done.wait(20.0), "profile did not end"
        assert run.success, run.message
        assert run.samples_sent == traj.samples and run.max_tracking_error < 0.01
        wait(lambda: abs(master.snapshot().axes[1].position - (q0 + 0.2)) < 2e-3, 5.0,
             "actuator_2 at the goal")
        # every SYNC's setpoints came out, in order, none twice
        stamps = [s for s, _q, _t in streamed]
        assert len(stamps) >= traj.samples and np.all(np.diff(stamps) > 0)
        reached = max(q[1] for _s, q, _t in streamed)
        assert reached == pytest.approx(q0 + 0.2, abs=1e-9)
        newest = master.feedback_sample()
        older = master.feedback_sample(at=newest.sync - 3)
        assert older is not None and older.sync == newest.sync - 3
        assert master.sync_periods(last=100).size == 100
        assert master.snapshot().axes[0].locked
        # the cyclic process' bus meter saw the master's own frames and the drives'
        bitrate, frames = master.bus_frames(since=time.time() - 0.5)
        ids = {cob for _t, cob, _d in frames}
        assert bitrate == 1e6 and {0x080, 0x202, 0x181, 0x182, 0x281, 0x77F} <= ids, ids
        load = master.bus_load(master.config.sync_period, since=time.time() - 0.5)
        assert load.exact.cycles > 100 and 0.2 < load.exact.mean < 0.5, load
    finally:
        master.close()
    assert master.process.returncode == 0


def test_a_new_configuration_reaches_the_cyclic_process(drives):
    master = CyclicMaster(config(), BusSpec("unix-p2p", drives), priority=0)
    try:
        master.start()
        master.set_lock("actuator_1", True, True)
        master.command(1, ["actuator_2"])
        from dataclasses import replace

        master.config = replace(master.config, start_tolerance=1e-9)
        q0 = master.snapshot().axes[1].position
        with pytest.raises(TrajectoryRejected, match="start"):
            master.start_profile(move(master, q0 + 1e-4, 0.1))
    finally:
        master.close()


def test_no_drives_is_a_clear_error_and_the_process_ends(tmp_path):
    master = CyclicMaster(config(), BusSpec("unix-p2p", str(tmp_path / "none.sock"),
                                            connect_timeout=0.3), priority=0)
    try:
        with pytest.raises(Exception, match="no CAN peer"):
            master.configure()
    finally:
        master.close()
    assert master.process.returncode == 0


NODE = """
import sys, time, numpy as np
from superb_drivers.drive.cyclic_messages import BusSpec
from superb_drivers.drive.limits import resample
from superb_drivers.drive.remote import CyclicMaster
sys.path.insert(0, {test_dir!r})
from test_remote import config
m = CyclicMaster(config(), BusSpec("unix-p2p", {sock!r}), priority=0)
m.start(); m.set_lock("actuator_1", True, True); m.command(1, ["actuator_2"])
q0 = m.snapshot().axes[1].position
t = np.linspace(0.0, 4.0, 401)
q = q0 + 0.4 * (0.5 - 0.5 * np.cos(np.pi * t / 4.0))
run = m.start_profile(resample(["actuator_2"], t, q[:, None], None, 1e-3))
time.sleep(0.8)
print(m.process.pid, run.progress, q0, flush=True)
time.sleep(60)
"""


def test_a_killed_node_leaves_the_drives_stopped_at_rest(drives):
    """drive_node SIGKILLed while the cyclic process runs a profile: the cyclic process stops
    the profile on its controlled stop, disables the drives and exits; a new master then finds
    actuator_2 at rest, short of the goal."""
    test_dir = os.path.dirname(__file__)
    node = subprocess.Popen([sys.executable, "-c", NODE.format(test_dir=test_dir, sock=drives)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = node.stdout.readline().split()
    assert len(line) == 3, node.stderr.read()
    cyclic_pid, progress, start_position = int(line[0]), float(line[1]), float(line[2])
    assert 0.0 < progress < 0.5  # mid-profile
    node.send_signal(signal.SIGKILL)
    node.wait(timeout=10)
    wait(lambda: not _alive(cyclic_pid), 15.0, "the orphaned cyclic process to end")
    assert "drive_node gone: stopping the drives" in node.stderr.read()
    # a new master (the restarted node) reads the drives: at rest, not enabled
    check = DriveMaster(config(), make_bus("unix-p2p", drives))
    try:
        check.start()
        wait(lambda: check.feedback_sample() is not None, 5.0, "feedback")
        # (disabled, the free axis coasts to rest on its friction)
        wait(lambda: abs(check.snapshot().axes[1].velocity) < 1e-3, 5.0, "actuator_2 at rest")
        first = check.snapshot().axes[1]
        time.sleep(0.3)
        later = check.snapshot().axes[1]
        assert abs(later.position - first.position) < 1e-3
        assert not later.enabled
        goal = 0.4  # the profile's travel: it was stopped well short of it
        assert abs(later.position - start_position) < goal - 0.1
    finally:
        check.close()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (its parent, the killed node, is gone: init reaps it) counts as ended
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.parametrize("sig", [signal.SIGSTOP, signal.SIGKILL])
def test_a_hung_or_dead_cyclic_process_is_seen_as_the_master_lost(drives, sig):
    """SIGSTOP (a hang: no report for the watchdog time) or SIGKILL (its end): the master is
    lost, said once through on_event; every snapshot after it is disarmed with every axis
    faulted by the reason, and requests are refused with it."""
    events: list[str] = []
    master = CyclicMaster(config(), BusSpec("unix-p2p", drives), priority=0,
                          on_event=events.append)
    try:
        master.start()
        master.command(1, ["actuator_2"])
        assert master.snapshot().armed and not master.lost
        os.kill(master.process.pid, sig)
        t0 = time.monotonic()
        wait(lambda: master.lost, 5.0, "the master lost")
        seen_after = time.monotonic() - t0
        lost = master.lost
        assert lost.startswith("drive master lost: ")
        assert ("(hung)" in lost) == (sig == signal.SIGSTOP)
        assert ("cyclic process ended" in lost) == (sig == signal.SIGKILL)
        if sig == signal.SIGSTOP:  # the watchdog time (drive_consumer_timeout), not before
            assert seen_after >= master.watchdog * 0.9
        wait(lambda: lost in events, 2.0, "the event")
        snap = master.snapshot()
        assert not snap.armed and snap.master_lost == lost
        assert all(a.nmt_fault == lost for a in snap.axes)
        with pytest.raises(DriveError, match="drive master lost"):
            master.command(1, ["actuator_2"])
        assert events.count(lost) == 1
    finally:
        if master.process.poll() is None:
            os.kill(master.process.pid, signal.SIGCONT)
        master.close()
