#!/usr/bin/env python3
"""Fault scenarios of the driver nodes' lives, for benchmarks/fault_injection.py.

Each on a graph of its own, the devices in processes of their own behind UNIX-socket CAN links
(``sim_drives --p2p``, ``sim_daq``), so that drive_node can be killed or started alone:

- ``sc_feedback_never_starts``: drive 2 answers NMT, SDO and heartbeat but never sends a TPDO
  (``sim_drives --mute-tpdos 2``): ENABLE, a profile and an experiment are refused;
- ``sc_drive_node_sigkill``: SIGKILL of drive_node mid-sweep: its cyclic process stops the
  drives and ends, a new drive_node finds them still;
- ``sc_drive_power_cycle``: drive 2 loses its power at rest for 1 s (its heartbeat lost, as in
  an E-stop) and boots with its power-on configuration; drive_node (the same process) is
  recovered by its lifecycle transitions (deactivate, cleanup, configure - retried until the
  drive answers -, activate) and a run then succeeds.
- ``sc_late_hardware``: drive_node and loadcell_node are started before their devices
  (sim_drives, sim_daq --bridge); they configure once the devices appear, and a run succeeds.

The runs of the last two are frequency sweeps (as drive_node_sigkill's): over a bridge the
simulated drives are not lock-stepped with the master, and a 1.6 G profile can exceed the
hardware's 0.05 rad following-error limit on a loaded machine.

Run alone: ``source scripts/env.sh && python benchmarks/fault_scenarios_lifecycle.py [--json]
[NAME ...]``.
"""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path

import psutil

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "benchmarks")]

from fault_bench import Bench, expect_abort, run, scenario  # noqa: E402  (after sys.path)

from tests.harness.lifecycle import state, transition  # noqa: E402
from tests.harness.sim_drives import (  # noqa: E402
    cyclic_processes,
    drive_bus_params,
    sim_drives_args,
)
from tests.harness.sim_graph import SEQ_SLACK, SIM_SLACK  # noqa: E402

#: drive_node on a bridge: the simulation's overrides (the cycle's watchdogs the rig's: it is
#: lock-stepped), quick configure retries
DRIVE_SLACK = [*SIM_SLACK, "-p", "configure_retry_period:=0.5"]


def _lab_side(b: Bench) -> None:
    b.start_recorder()
    b.start("sequencer", "superb_experiments", "sequencer",
            ros_args=["-p", "auto_confirm_locks:=true", "-p", f"bags_root:={b.bags}",
                      *SEQ_SLACK])


@scenario(own_graph=True)
def sc_feedback_never_starts(b: Bench) -> tuple[bool, str]:
    """Drive 2 answers NMT, SDO and heartbeat but never sends a TPDO: ENABLE is refused naming
    it, a profile is refused (not armed), an experiment ends without motion."""
    from builtin_interfaces.msg import Duration
    from rclpy.action import ActionClient
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from superb_msgs.action import RunProfile
    from superb_msgs.srv import DriveCommand
    from tests.harness.ros_graph import resolve_executable

    b.open_graph("feedback_never_starts")
    sock = str(b.workdir / "mute.sock")
    b.start_cmd("drives", [str(resolve_executable("superb_drivers", "sim_drives")),
                           *sim_drives_args(sock, "--mute-tpdos", "2")])
    b.graph.wait_until(lambda: Path(sock).exists(), 30, "the drives' socket")
    b.start("drive_node", "superb_drivers", "drive_node",
            ros_args=[*drive_bus_params(sock), *SIM_SLACK])
    b.start("sim_daq", "superb_drivers", "sim_daq", "--no-drive-state")
    b.start_recorder()
    b.start("sequencer", "superb_experiments", "sequencer",
            ros_args=["-p", "auto_confirm_locks:=true", "-p", f"bags_root:={b.bags}",
                      *SEQ_SLACK])
    b.setup_clients()
    before = b.fresh_drive_state()
    enable = b.drive_command(DriveCommand.Request.ENABLE)
    ok_enable = not enable.success and "no feedback (TPDO) from actuator_2" in enable.message
    client = ActionClient(b.graph.node, RunProfile, "drive/run_profile")
    b.graph.wait_for_action_server(client, timeout=20)
    q1 = before.axes[0].position
    traj = JointTrajectory(joint_names=["actuator_1"], points=[
        JointTrajectoryPoint(positions=[q1], time_from_start=Duration(sec=0)),
        JointTrajectoryPoint(positions=[q1 + 0.01], time_from_start=Duration(sec=1))])
    handle = b.graph.wait_future(client.send_goal_async(RunProfile.Goal(trajectory=traj)), 20,
                                 "profile goal")
    prof = b.graph.wait_future(handle.get_result_async(), 20, "profile result").result
    ok_profile = not prof.success and "refused" in prof.message
    res = b.run(b.experiment("mute-drive", dof=1))
    ok_run = not res.success and "no feedback" in res.message
    ok_rest, rest = b.still_at_rest(1.0)
    after = b.drive[-1]
    disabled = not any(a.enabled for a in after.axes)
    return (ok_enable and ok_profile and ok_run and ok_rest and disabled,
            f"enable: {enable.message}; profile: {prof.message}; experiment: {res.message}; "
            f"afterwards {rest}, both disabled: {disabled}")


@scenario(own_graph=True)
def sc_drive_node_sigkill(b: Bench) -> tuple[bool, str]:
    from tests.harness.ros_graph import resolve_executable

    b.open_graph("drive_node_sigkill")
    sock = str(b.workdir / "can.sock")
    b.start_cmd("sim_drives", [str(resolve_executable("superb_drivers", "sim_drives")),
                               *sim_drives_args(sock)])
    b.graph.wait_until(lambda: Path(sock).exists(), 30, "the sim_drives socket")
    drive_args = [*drive_bus_params(sock), *SIM_SLACK]
    b.start("drive_node", "superb_drivers", "drive_node", ros_args=drive_args)
    # the real drive_node publishes drive/state here: sim_daq must not stand in for it
    b.start("sim_daq", "superb_drivers", "sim_daq", "--no-drive-state")
    b.start_recorder()
    b.start("sequencer", "superb_experiments", "sequencer",
            ros_args=["-p", "auto_confirm_locks:=true", "-p", f"bags_root:={b.bags}",
                      *SEQ_SLACK])
    b.setup_clients()
    b.procs["drive_node"].expected_exit = True
    q_start = None

    cyclic: list[psutil.Process] = []

    def kill() -> None:
        nonlocal q_start
        b.graph.spin_for(0.5)
        q_start = [a.position for a in b.drive[-1].axes]
        # drive_node's cyclic process (superb_drivers.drive.cyclic_process), mid-profile
        cyclic.extend(cyclic_processes(b.procs["drive_node"].popen.pid))
        b.procs["drive_node"].send_signal(signal.SIGKILL)

    res = b.run(b.experiment("drive-kill", kind="sweep", duration=6.0), kill)
    ok, detail = expect_abort(res, "drive_node lost", b)
    if not cyclic:
        return False, f"{detail}; drive_node had no cyclic process"
    _gone, alive = psutil.wait_procs(cyclic, timeout=15.0)
    orphan_stop = "drive_node gone: stopping the drives" in b.procs["drive_node"].log_text()
    ok = ok and not alive and orphan_stop
    detail += (f"; its cyclic process (pid {cyclic[0].pid}) "
               + ("stopped the drives and ended" if not alive and orphan_stop
                  else f"alive={bool(alive)}, stop logged={orphan_stop}"))
    # a new drive_node on the same drives: they stopped (heartbeat lost) and stay still
    b.drive.clear()
    b.start("drive_node2", "superb_drivers", "drive_node", ros_args=drive_args)
    b.graph.wait_until(lambda: len(b.drive) > 3, 60, "drive/state from the new drive_node")
    ok_rest, rest = b.still_at_rest(1.0)
    states = ", ".join(f"{a.joint_name} {a.state}" for a in b.drive[-1].axes)
    return ok and ok_rest, f"{detail}; drives after the kill: {rest} ({states})"


@scenario(own_graph=True)
def sc_drive_power_cycle(b: Bench) -> tuple[bool, str]:
    from tests.harness.ros_graph import resolve_executable

    b.open_graph("drive_power_cycle")
    sock = str(b.workdir / "power_cycle.sock")
    sim = b.start_cmd("sim_drives", [str(resolve_executable("superb_drivers", "sim_drives")),
                                     *sim_drives_args(sock, "--power-off-time", "1.0")])
    b.graph.wait_until(lambda: Path(sock).exists(), 30, "the sim_drives socket")
    drive = b.start("drive_node", "superb_drivers", "drive_node",
                    ros_args=[*drive_bus_params(sock), *DRIVE_SLACK])
    b.start("sim_daq", "superb_drivers", "sim_daq", "--no-drive-state")
    _lab_side(b)
    b.setup_clients()
    pid = drive.popen.pid
    sim.send_signal(signal.SIGUSR1)  # drive 2: off for 1 s, then its power-on configuration
    b.graph.wait_until(lambda: "actuator_2 must be configured again" in drive.log_text(), 30,
                       "drive_node seeing the lost drive")
    t0 = time.monotonic()
    steps = [f"{label} {'ok' if transition(b.graph, 'drive_node', label) else 'FAILED'}"
             for label in ("deactivate", "cleanup")]
    attempts = 1  # configure until the drive answers again (it may still be off)
    while not transition(b.graph, "drive_node", "configure"):
        attempts += 1
        if time.monotonic() - t0 > 30:
            break
        b.graph.spin_for(0.5)
    steps.append(f"configure in {attempts} attempt(s)")
    steps.append(f"activate {'ok' if transition(b.graph, 'drive_node', 'activate') else 'FAILED'}")
    took = time.monotonic() - t0
    recovered = state(b.graph, "drive_node") == "active" and drive.alive()
    n = b.drive_count
    b.graph.wait_until(lambda: b.drive_count > n + 2, 20, "drive/state after the recovery")
    disabled = not any(a.enabled for a in b.drive[-1].axes)
    res = b.run(b.experiment("after-power-cycle", kind="sweep", duration=3.0))
    same = drive.popen.pid == pid and drive.alive()
    ok = recovered and disabled and same and res.success
    return ok, (f"recovered without a restart ({', '.join(steps)}; {took:.1f} s; same pid "
                f"{same}); axes disabled after it: {disabled}; run: {res.message}")


@scenario(own_graph=True)
def sc_late_hardware(b: Bench) -> tuple[bool, str]:
    from tests.harness.ros_graph import resolve_executable

    b.open_graph("late_hardware")
    drive_sock = str(b.workdir / "late_drives.sock")
    daq_sock = str(b.workdir / "late_daq.sock")
    drive = b.start("drive_node", "superb_drivers", "drive_node",
                    ros_args=[*drive_bus_params(drive_sock), *DRIVE_SLACK])
    loadcell = b.start("loadcell_node", "superb_drivers", "loadcell_node",
                       ros_args=["-p", "interface:=unix", "-p", f"channel:={daq_sock}",
                                 "-p", "configure_retry_period:=0.5", "-p", "link_timeout:=1.0",
                                 "-p", "drive_state_timeout:=1.0"])
    _lab_side(b)
    for name, proc in (("drive_node", drive), ("loadcell_node", loadcell)):
        b.graph.wait_until(lambda p=proc: "configure attempt 2 failed" in p.log_text(), 60,
                           f"{name} retrying while its device is absent")
    waiting = {n: state(b.graph, n) for n in ("drive_node", "loadcell_node")}
    b.start_cmd("sim_drives", [str(resolve_executable("superb_drivers", "sim_drives")),
                               *sim_drives_args(drive_sock)])
    b.start("sim_daq", "superb_drivers", "sim_daq", "--bridge", daq_sock, "--no-drive-state")
    b.setup_clients()  # drive/state and load-cell blocks: both nodes configured and active
    up = {n: state(b.graph, n) for n in ("drive_node", "loadcell_node")}
    res = b.run(b.experiment("late-hardware", kind="sweep", duration=3.0))
    # not configured: between two attempts (unconfigured) or during one (configuring)
    ok = (all(s in ("unconfigured", "configuring") for s in waiting.values())
          and all(s == "active" for s in up.values()) and res.success)
    return ok, f"before the devices {waiting}, after {up}; run: {res.message}"


if __name__ == "__main__":
    sys.exit(run(description=__doc__.splitlines()[0]))
