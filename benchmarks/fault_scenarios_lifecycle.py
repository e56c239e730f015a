#!/usr/bin/env python3
"""Fault scenarios of the managed (lifecycle) driver nodes, for benchmarks/fault_injection.py.

- ``sc_drive_power_cycle``: drive 2 loses its power at rest for 1 s (its heartbeat lost, as in
  an E-stop) and boots with its power-on configuration; drive_node (the same process) is
  recovered by its lifecycle transitions (deactivate, cleanup, configure - retried until the
  drive answers -, activate) and a run then succeeds.
- ``sc_late_hardware``: drive_node and loadcell_node are started before their devices
  (sim_drives, sim_daq --bridge); they configure once the devices appear, and a run succeeds.

The runs are frequency sweeps (as drive_node_sigkill's): over a bridge the simulated drives are
not lock-stepped with the master, and a 1.6 G profile can exceed the hardware's 0.05 rad
following-error limit on a loaded machine.

Both build a graph of their own like ``sc_drive_node_sigkill`` (the devices in processes of
their own behind UNIX-socket CAN bridges). To wire them in, fault_injection.py imports them,
adds "drive_power_cycle" and "late_hardware" to SCENARIOS (after "drive_node_sigkill", and to
the scenarios that need no shared rig: ``rig_needed`` excludes them) and to FUNCS.

Run alone: ``source scripts/env.sh && python benchmarks/fault_scenarios_lifecycle.py [--json]
[drive_power_cycle] [late_hardware]``.
"""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from fault_injection import Bench  # noqa: E402  (after sys.path)

from tests.harness.lifecycle import state, transition  # noqa: E402
from tests.harness.sim_drives import drive_bus_params, sim_drives_args  # noqa: E402
from tests.harness.sim_graph import SEQ_SLACK  # noqa: E402

#: drive_node on a bridge: sim_rig's relaxed_timeouts (a shared, loaded CPU: heartbeats 1 s,
#: RPDO deadline and feedback 0.5 s), quick configure retries
DRIVE_SLACK = ["-p", "drive_heartbeat_timeout:=1.0", "-p", "drive_consumer_timeout:=1.0",
               "-p", "rpdo_deadline:=0.5", "-p", "feedback_timeout:=0.5",
               "-p", "sdo_timeout:=2.0", "-p", "state_timeout:=5.0",
               "-p", "configure_retry_period:=0.5"]


def _lab_side(b: Bench) -> None:
    b.start_recorder()
    b.start("sequencer", "superb_experiments", "sequencer",
            ros_args=["-p", "auto_confirm_locks:=true", "-p", f"bags_root:={b.bags}",
                      *SEQ_SLACK])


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


FUNCS = {"drive_power_cycle": sc_drive_power_cycle, "late_hardware": sc_late_hardware}


def main(argv: list[str] | None = None) -> int:
    """These scenarios alone, through fault_injection's runner (same options and output)."""
    import fault_injection

    return fault_injection.run_alone(list(FUNCS), argv)


if __name__ == "__main__":
    sys.exit(main())
