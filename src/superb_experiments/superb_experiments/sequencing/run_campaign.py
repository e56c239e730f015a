"""``campaign``: run every experiment of a plan file on the sequencer, with a progress display.

Runs are grouped by build (plans). Before each build, on real hardware the operator is asked
to fit or remove the counter-masses (stdin; ``--yes`` skips the prompt); with ``--sim`` the
simulated plant is reconfigured instead by setting the ``build`` parameter of the sim_rig node
(rcl_interfaces/SetParameters). When the sequencer waits for a lock confirmation (parameter
``auto_confirm_locks`` false) the operator is asked too and confirmed with drive/set_lock,
naming who confirmed (the line typed; empty: the login). ``--yes`` does not confirm locks. On a
real drive bus only a terminal may answer; on a simulated one a scripted operator may answer on
standard input (``scripts/demo_campaign.sh`` does). Only ``--confirm-locks`` confirms them
without asking, and only when drive/state says the drive bus is simulated (else it is refused,
exit 2).
A summary is written to ``<bags>/<campaign>/campaign.yaml``. Exit code 0 when every run
succeeded, 1 otherwise, 2 on a bad plan, 3 without a sequencer.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import yaml
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.utilities import remove_ros_args

from superb_experiments.sequencing.plans import Plan, PlanError, load_plan
from superb_experiments.sequencing.run_experiment import (
    EXIT_ABORTED,
    EXIT_NO_SEQUENCER,
    EXIT_OK,
    EXIT_REFUSED,
    ExperimentClient,
    ProgressLine,
    open_client,
    operator_console,
    spec_msg,
)
from superb_msgs.srv import DriveCommand


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="campaign",
        description="Run a campaign plan (YAML, see docs/experiments.md) on the sequencer. "
        "PLAN is a file or an installed plan name (thesis, demo).")
    ap.add_argument("plan", help="plan file or installed plan name")
    ap.add_argument("--campaign", help="campaign name = bags/<campaign>/ (default: the plan's)")
    ap.add_argument("--sim", action="store_true",
                    help="simulation: reconfigure the plant's build instead of asking the "
                    "operator to swap counter-masses (the locks are still confirmed at the "
                    "prompt, see --confirm-locks)")
    ap.add_argument("--confirm-locks", action="store_true",
                    help="confirm locks without asking, as \"simulation\": refused (exit 2) "
                    "unless drive/state says the drive bus is simulated; without it the "
                    "operator answers each lock prompt on standard input (the line names them; "
                    "on a real bus only at a terminal)")
    ap.add_argument("--sim-node", default="sim_rig",
                    help="node whose parameter selects the simulated build (default sim_rig)")
    ap.add_argument("--sim-build-param", default="build",
                    help="name of that parameter (default build)")
    ap.add_argument("--yes", action="store_true",
                    help="do not prompt for the counter-masses (scripts); a mechanical lock is "
                    "still confirmed by the operator at the terminal, and without a terminal "
                    "the campaign stops when one is asked for")
    ap.add_argument("--keep-going", action="store_true",
                    help="continue after a failed run (default: stop at the first failure)")
    ap.add_argument("--only", nargs="+", metavar="RUN_ID", help="run only these run ids")
    ap.add_argument("--retries", type=int, default=0, metavar="N",
                    help="repeat a failed run up to N times as RUN_ID-retryK (default 0)")
    ap.add_argument("--reset-faults", action="store_true",
                    help="drive/command FAULT_RESET before a retry (always with --sim)")
    ap.add_argument("--builds", nargs="+", choices=("balanced", "unbalanced"),
                    help="run only the runs of these builds")
    ap.add_argument("--list-only", action="store_true",
                    help="print the selected runs and exit (exit code 2 when none)")
    ap.add_argument("--check", action="store_true",
                    help="validate and plan every run (limits) without a rig, then exit")
    ap.add_argument("--timeout", type=float, default=600.0, help="s per run before cancel")
    ap.add_argument("--wait-sequencer", type=float, default=30.0,
                    help="s to wait for the sequencer to appear")
    return ap


def check_plan(plan: Plan) -> list[str]:
    """Plan every run with the model (no rig): the problems, one line each."""
    from superb_experiments.sequencing.planner import PlanError as ProfileError
    from superb_experiments.sequencing.planner import Planner

    planner = Planner()
    problems = []
    for exp in plan.runs:
        try:
            m = planner.plan(exp)
            print(f"  ok  {exp.run_id:<28} {exp.build:<10} {exp.kind:<7} "
                  f"{m.duration:6.3f} s  {m.peak_tip_accel_g:5.2f} G  {m.peak_torque_nm:6.1f} Nm")
        except ProfileError as exc:
            problems.append(f"{exp.run_id}: {exc}")
            print(f"  BAD {exp.run_id}: {exc}")
    return problems


class SimBuild:
    """Sets and reads back the simulated plant's build parameter."""

    def __init__(self, client: ExperimentClient, node_name: str, param: str) -> None:
        self.client = client
        self.param = param
        name = node_name.lstrip("/")
        self.set_cli = client.node.create_client(SetParameters, f"/{name}/set_parameters")
        self.get_cli = client.node.create_client(GetParameters, f"/{name}/get_parameters")
        self.node_name = name

    def set(self, build: str) -> tuple[bool, str]:
        c = self.client
        if not c.spin_until(self.set_cli.service_is_ready, 20.0):
            return False, f"/{self.node_name}/set_parameters not available (is sim_rig running?)"
        value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=build)
        fut = self.set_cli.call_async(SetParameters.Request(
            parameters=[Parameter(name=self.param, value=value)]))
        if not c.spin_until(fut.done, 20.0):
            return False, "no answer from set_parameters"
        res = fut.result().results[0]
        if not res.successful:
            return False, f"{self.node_name} refused {self.param}={build}: {res.reason}"
        fut = self.get_cli.call_async(GetParameters.Request(names=[self.param]))
        if not c.spin_until(fut.done, 10.0) or not fut.result().values:
            return False, "cannot read the build parameter back"
        got = fut.result().values[0].string_value
        if got != build:
            return False, f"{self.node_name}.{self.param} reads {got!r} after setting {build!r}"
        return True, f"{self.node_name}.{self.param} = {build}"


def reset_faults(client: ExperimentClient) -> tuple[bool, str]:
    """drive/command FAULT_RESET on all axes (before repeating a failed run)."""
    cli = client.node.create_client(DriveCommand, "drive/command")
    try:
        if not client.spin_until(cli.service_is_ready, 10.0):
            return False, "drive/command not available"
        fut = cli.call_async(DriveCommand.Request(command=DriveCommand.Request.FAULT_RESET))
        if not client.spin_until(fut.done, 15.0):
            return False, "no answer"
        return bool(fut.result().success), fut.result().message
    finally:
        client.node.destroy_client(cli)


def _prompt(text: str) -> bool:
    sys.stdout.write(f">>> {text} Press Enter when done (Ctrl-D to stop) ")
    sys.stdout.flush()
    return bool(sys.stdin.readline())


def write_summary(rows: list[dict[str, Any]], plan: Plan, campaign: str,
                  started: str) -> Path | None:
    """campaign.yaml beside the runs (in the folder of the first bag)."""
    folders = [Path(b).parent for r in rows for b in r["bags"]]
    if not folders:
        return None
    path = folders[0] / "campaign.yaml"
    earlier: list[dict[str, Any]] = []
    try:  # a campaign run in parts (e.g. one build at a time) keeps one summary
        old = yaml.safe_load(path.read_text(encoding="utf-8")) if path.is_file() else None
        if isinstance(old, dict) and isinstance(old.get("runs"), list):
            mine = {r["run_id"] for r in rows}
            earlier = [r for r in old["runs"] if r.get("run_id") not in mine]
            started = str(old.get("started", started))
    except (OSError, yaml.YAMLError):
        pass
    doc = {"campaign": campaign, "plan": plan.source, "description": plan.description,
           "started": started, "finished": datetime.now(UTC).isoformat(),
           "runs": earlier + rows}
    try:
        path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    except OSError as exc:
        print(f"campaign: cannot write {path}: {exc}", file=sys.stderr)
        return None
    return path


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    args = build_parser().parse_args(remove_ros_args(argv)[1:])
    try:
        plan = load_plan(args.plan, campaign=args.campaign)
    except PlanError as exc:
        print(f"campaign: invalid plan: {exc}", file=sys.stderr)
        return EXIT_REFUSED
    runs = plan.runs
    if args.only:
        unknown = sorted(set(args.only) - {e.run_id for e in runs})
        if unknown:
            print(f"campaign: --only: no such run id(s) {unknown}", file=sys.stderr)
            return EXIT_REFUSED
        runs = [e for e in runs if e.run_id in args.only]
    if args.builds:
        runs = [e for e in runs if e.build in args.builds]
    print(f"campaign {plan.name}: {len(runs)} runs from {plan.source}")
    if args.list_only:
        for exp in runs:
            print(f"  {exp.run_id:<28} dof {exp.dof} {exp.build:<10} {exp.kind}")
        return EXIT_OK if runs else EXIT_REFUSED
    if args.check:
        return EXIT_REFUSED if check_plan(plan) else EXIT_OK

    client = open_client(
        "campaign", argv, "campaign: cancelling the current run and stopping ...")
    rows: list[dict[str, Any]] = []
    started = datetime.now(UTC).isoformat()
    t_start = time.monotonic()
    try:
        if not client.wait_for_sequencer(args.wait_sequencer):
            print("campaign: no sequencer (experiment/run) on this ROS domain", file=sys.stderr)
            return EXIT_NO_SEQUENCER
        sim = SimBuild(client, args.sim_node, args.sim_build_param) if args.sim else None
        if sim is not None and len({e.build for e in runs}) > 1:
            print("campaign: note: sim_rig builds its plant at start-up; unless it applies "
                  f"'{args.sim_build_param}' at run time, run one build per sim_rig start "
                  "(--builds; scripts/demo_campaign.sh does)", file=sys.stderr)
        if args.confirm_locks:
            refusal = client.auto_confirm_refusal("--confirm-locks")
            if refusal is not None:
                print(f"campaign: refused: {refusal}", file=sys.stderr)
                return EXIT_REFUSED
        operator = operator_console(
            client, auto=args.confirm_locks,
            require_terminal=None if args.confirm_locks else client.terminal_required())
        build = None
        failed = 0
        for i, exp in enumerate(runs, start=1):
            if client.interrupted:
                break
            if exp.build != build:
                if sim is not None:
                    ok, msg = sim.set(exp.build)
                    print(f"[build] {msg}")
                    if not ok:
                        print(f"campaign: {msg}", file=sys.stderr)
                        return EXIT_ABORTED
                elif not args.yes:
                    what = ("FIT the counter-masses (and beams L3*, L4*)"
                            if exp.build == "balanced" else
                            "REMOVE the counter-masses (and beams L3*, L4*)")
                    if not _prompt(f"Next runs are {exp.build}: {what}."):
                        print("campaign: stopped by the operator", file=sys.stderr)
                        break
                build = exp.build
            lines = [ProgressLine(prefix=f"[{i}/{len(runs)}] {exp.run_id:<24} ")]

            def on_fb(fb: Any, lines: list[ProgressLine] = lines) -> None:
                lines[-1].show(fb.state, fb.progress, fb.repetition, fb.message)

            attempt_exp = exp
            for attempt in range(args.retries + 1):
                if attempt:  # a failed run is repeated under a new id (its bag is kept)
                    if client.interrupted:
                        break
                    if args.sim or args.reset_faults:
                        print(f"[retry] drive/command FAULT_RESET: {reset_faults(client)[1]}")
                    attempt_exp = replace(exp, run_id=f"{exp.run_id}-retry{attempt}")
                    lines.append(ProgressLine(
                        prefix=f"[{i}/{len(runs)}] {attempt_exp.run_id:<24} "))
                t0 = time.monotonic()
                code, result = client.run(spec_msg(attempt_exp), on_fb, args.timeout, operator)
                ok = code == EXIT_OK
                lines[-1].end(f"{'ok' if ok else 'FAILED'} in {time.monotonic() - t0:.1f} s: "
                              f"{result.message}")
                rows.append({"run_id": attempt_exp.run_id, "build": exp.build, "dof": exp.dof,
                             "kind": exp.kind, "success": ok, "message": result.message,
                             "bags": list(result.bag_paths), "attempt": attempt + 1,
                             "duration_s": round(time.monotonic() - t0, 2)})
                pointless = (code == EXIT_NO_SEQUENCER
                             or result.message.startswith("refused: profile"))
                if ok or pointless or operator.stop_reason is not None:
                    break
            if not ok:
                failed += 1
                if operator.stop_reason is not None:
                    print(f"campaign: stopped: {operator.stop_reason}", file=sys.stderr)
                    break
                if code == EXIT_NO_SEQUENCER or not args.keep_going:
                    break
        done = len({r["run_id"].split("-retry")[0] for r in rows if r["success"]})
        print(f"campaign {plan.name}: {done}/{len(runs)} runs ok, {failed} failed, "
              f"{time.monotonic() - t_start:.0f} s")
        summary = write_summary(rows, plan, plan.name, started)
        if summary:
            print(f"summary: {summary}")
        return EXIT_OK if done == len(runs) else EXIT_ABORTED
    except KeyboardInterrupt:
        return EXIT_ABORTED
    finally:
        client.close()


if __name__ == "__main__":
    sys.exit(main())
