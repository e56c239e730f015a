#!/usr/bin/env python3
"""Fault scenarios of the operator's locks, for benchmarks/fault_injection.py.

``sc_operator_lock_workflow``: the rig graph with the real rig's lock defaults (nothing
auto-confirmed) and ``run_experiment`` answered by a scripted operator on its standard input.

``sc_auto_confirm_on_real_bus``: every way of confirming a lock without a person is refused,
with a reason, when drive_node's bus is not simulated. There is no CAN hardware nor vcan kernel
module here, so the bus is python-can's ``socketcand`` interface (what a CAN adapter behind a
socketcand host is), its far end a socketcand daemon with the simulated drives behind it
(tests/harness/socketcand.py): drive_node, the sequencer and the scripts see a real bus
(drive/state ``simulated_bus`` false) while nothing but the link differs from the simulated rig.
Checked, each by the process that decides:

1. drive_node started with ``auto_confirm_lock:=true``: refuses to start (exit 2);
2. drive_node running: ``auto_confirm_lock`` set to true refused; drive/set_lock
   ``confirmed=true`` without ``confirmed_by``, and with ``confirmed_by: simulation``, refused;
3. sequencer started with ``auto_confirm_locks:=true``: the run is refused in its preflight;
   a change of ``auto_confirm_locks`` to true at run time refused;
4. ``run_experiment --confirm-locks`` and ``campaign --confirm-locks``: refused (exit 2);
5. ``campaign --yes`` (no terminal): the run reaches its lock, nobody confirms it, the campaign
   stops with the reason; actuator_1 was never confirmed as locked.

Run alone: ``source scripts/env.sh && python benchmarks/fault_scenarios_locks.py [--json]
[NAME ...]``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "benchmarks")]

from fault_bench import Bench, run, scenario  # noqa: E402  (after sys.path)

from tests.harness.parameters import set_parameter  # noqa: E402
from tests.harness.sim_graph import SEQ_SLACK  # noqa: E402
from tests.harness.socketcand import (  # noqa: E402
    drive_node_bus_params,
    drive_node_environment,
    start_daemon,
)

#: drive_node on the socketcand link: sim_rig's relaxed timeouts (a shared, loaded CPU) and a
#: 100 Hz SYNC (a text protocol over TCP)
DRIVE_PARAMS = [*drive_node_bus_params(), "-p", "sync_rate:=100.0",
                "-p", "drive_heartbeat_timeout:=1.0", "-p", "drive_consumer_timeout:=1.0",
                "-p", "rpdo_deadline:=0.5", "-p", "feedback_timeout:=0.5",
                "-p", "sdo_timeout:=2.0", "-p", "state_timeout:=5.0",
                "-p", "configure_retry_period:=0.5"]


FIT = "Fit the mechanical lock on actuator_2"
REMOVE = "Remove the mechanical lock on actuator_2"


@scenario(own_graph=True)
def sc_operator_lock_workflow(b: Bench) -> tuple[bool, str]:
    """The real rig's lock defaults (nothing auto-confirmed): run_experiment prompts, a scripted
    operator confirms the fit and the removal of the lock on its standard input; the axis is
    held disabled while the lock is pending and locked until its removal is confirmed."""
    b.rig_graph("operator", operator_timeout=60.0)
    proc = b.start("run_experiment", "superb_experiments", "run_experiment", "--dof", "1",
                   "--accel-g", "1.6", "--build", "balanced", "--campaign", "faults",
                   "--run-id", "operator", "--settle", "0.3", "--wait-sequencer", "60",
                   stdin_pipe=True)
    proc.expected_exit = True
    g = b.graph

    def axis2() -> Any:
        return next(a for a in b.drive[-1].axes if a.joint_name == "actuator_2")

    g.wait_until(lambda: FIT in proc.log_text(), 90, "the prompt to fit the lock")
    b.fresh_drive_state()
    waiting = axis2()
    ok_wait = waiting.lock_pending and not waiting.locked and not waiting.enabled
    proc.write_stdin("\n")
    g.wait_until(lambda: REMOVE in proc.log_text(), 90, "the prompt to remove the lock")
    b.fresh_drive_state()
    ok_locked = axis2().locked
    proc.write_stdin("\n")
    g.wait_until(lambda: not proc.alive(), 60, "run_experiment to exit")
    rc = proc.popen.returncode
    g.wait_until(lambda: not axis2().locked, 10, "actuator_2 unlocked")
    bag = b.bags / "faults" / "operator"
    reason = b.run_yaml(str(bag)).get("stop_reason") if bag.exists() else None
    return (ok_wait and ok_locked and rc == 0 and reason == "completed",
            f"asked to fit the lock: actuator_2 disabled, lock pending {waiting.lock_pending}; "
            f"confirmed: locked {ok_locked}; asked to remove it, confirmed: unlocked; "
            f"run_experiment exit {rc}; bag stop_reason {reason!r}")


def _refused(done: object, expect: str) -> tuple[bool, str]:
    """(exit code 2 and ``expect`` in stderr, the reason's last line) of a completed process."""
    out = f"{getattr(done, 'stdout', '')}{getattr(done, 'stderr', '')}"
    lines = [line for line in str(getattr(done, "stderr", "")).splitlines() if line.strip()]
    return getattr(done, "returncode", None) == 2 and expect in out, (lines[-1] if lines
                                                                      else out[-200:])


@scenario(own_graph=True)
def sc_auto_confirm_on_real_bus(b: Bench) -> tuple[bool, str]:
    from superb_msgs.srv import SetAxisLock

    g = b.open_graph("auto_confirm_on_real_bus")
    checks: list[tuple[str, bool, str]] = []
    # 1. drive_node refuses to start with auto_confirm_lock on a real bus
    done = g.run("superb_drivers", "drive_node", "--ros-args", *DRIVE_PARAMS,
                 "-p", "auto_confirm_lock:=true", timeout=120)
    checks.append(("drive_node auto_confirm_lock:=true",
                   *_refused(done, "auto_confirm_lock is simulation only")))
    # 2. the running drive_node
    _daemon, port = start_daemon(g, b.workdir)
    drive = g.start("superb_drivers", "drive_node", ros_args=DRIVE_PARAMS, name="drive_node",
                    extra_env=drive_node_environment(port))
    b.procs["drive_node"] = drive  # (Bench.start without the environment)
    b.start("sim_daq", "superb_drivers", "sim_daq", "--no-drive-state")
    b.start_recorder()
    b.start("sequencer", "superb_experiments", "sequencer", ros_args=[
        "-p", "auto_confirm_locks:=true", "-p", f"bags_root:={b.bags}",
        "-p", "operator_timeout:=60.0", *SEQ_SLACK])
    b.setup_clients()
    state = b.fresh_drive_state()
    checks.append(("drive/state simulated_bus false", not state.simulated_bus,
                   f"simulated_bus {state.simulated_bus}"))
    res = set_parameter(g, "drive_node", "auto_confirm_lock", True)
    checks.append(("drive_node auto_confirm_lock set to true", not res.successful, res.reason))
    lock_cli = b.client("drive/set_lock", SetAxisLock)
    for who in ("", "simulation"):
        ans = g.call(lock_cli, SetAxisLock.Request(joint_name="actuator_1", lock=True,
                                                   confirmed=True, confirmed_by=who), 20)
        checks.append((f"drive/set_lock confirmed=true confirmed_by={who!r}",
                       not ans.success and ans.message.startswith("refused"), ans.message))
    # 3. the sequencer
    res = b.run(b.experiment("auto-confirm", kind="sweep", duration=2.0))
    checks.append(("sequencer auto_confirm_locks:=true: the run",
                   not res.success and "auto_confirm_locks is simulation only" in res.message,
                   res.message))
    off = set_parameter(g, "sequencer", "auto_confirm_locks", False)
    res = set_parameter(g, "sequencer", "auto_confirm_locks", True)
    checks.append(("sequencer auto_confirm_locks set to true",
                   off.successful and not res.successful
                   and "auto_confirm_locks is simulation only" in res.reason, res.reason))
    # 4. the scripts' automatic confirmations
    done = g.run("superb_experiments", "run_experiment", "--dof", "2", "--sweep",
                 "--confirm-locks", timeout=120)
    checks.append(("run_experiment --confirm-locks", *_refused(done, "not simulated")))
    done = g.run("superb_experiments", "campaign", "demo", "--sim", "--confirm-locks", "--yes",
                 "--only", "sweep-dof2-balanced", timeout=120)
    checks.append(("campaign --confirm-locks", *_refused(done, "not simulated")))
    # 5. campaign --yes: the lock is asked for, nobody at a terminal confirms it (a script's
    # standard input does not count on a real bus)
    done = g.run("superb_experiments", "campaign", "demo", "--yes", "--only",
                 "sweep-dof2-balanced", "--timeout", "180", timeout=300)
    out = f"{done.stdout}{done.stderr}"
    stopped = [line for line in done.stderr.splitlines() if "campaign: stopped:" in line]
    confirmed = [a.lock_confirmed_by for s in b.drive for a in s.axes if a.lock_confirmed_by]
    checks.append(("campaign --yes without a terminal",
                   done.returncode != 0 and bool(stopped)
                   and "not by a script on standard input" in out and not confirmed,
                   (stopped[0] if stopped else out[-300:]) + f"; confirmed by {confirmed}"))
    failed = [name for name, ok, _ in checks if not ok]
    detail = "; ".join(f"{name}: {'ok' if ok else 'FAILED'} ({why})" for name, ok, why in checks)
    return not failed, (f"{len(checks) - len(failed)}/{len(checks)} checks hold on interface "
                        f"socketcand (refused with a reason, nothing confirmed): {detail}")


if __name__ == "__main__":
    sys.exit(run(description=__doc__.splitlines()[0]))
