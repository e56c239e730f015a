"""``run_experiment``: run one experiment on the sequencer (action ``experiment/run``).

Shows the progress, forwards Ctrl-C as a cancel (the sequencer quick-stops and closes the bag
with "aborted: cancelled"), and exits non-zero with the reason on failure:
0 done, 1 aborted during the run, 2 refused before any motion or bad arguments, 3 no sequencer.
:class:`ExperimentClient` and :func:`spec_msg` are shared with the ``campaign`` script.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from datetime import datetime
from typing import Any, TextIO

import yaml
from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from superb_common import NodeRunner
from superb_experiments.sequencing.operator import OperatorConsole
from superb_experiments.sequencing.spec import (
    BUILDS,
    CENTRE_DEG,
    THESIS_GOAL_DEG,
    THESIS_START_DEG,
    Experiment,
    SpecError,
    validate,
)
from superb_msgs.action import RunExperiment
from superb_msgs.msg import DriveState, ExperimentSpec, ProfileSpec
from superb_msgs.srv import SetAxisLock

EXIT_OK, EXIT_ABORTED, EXIT_REFUSED, EXIT_NO_SEQUENCER = 0, 1, 2, 3
DRIVE_STATE_WAIT = 10.0  # s to wait for drive/state before automatic lock confirmations


def spec_msg(exp: Experiment) -> ExperimentSpec:
    """core Experiment -> superb_msgs/ExperimentSpec (the plan entry travels in ``notes``)."""
    p = ProfileSpec()
    p.mode = ProfileSpec.MODE_CHIRP if exp.kind == "sweep" else ProfileSpec.MODE_SINGLE_ACTUATOR
    p.dof = exp.dof
    p.start_theta = [float(x) for x in exp.start_theta]
    p.goal_theta = [float(x) for x in (exp.goal_theta or exp.start_theta)]
    p.peak_tip_accel_g = float(exp.peak_tip_accel_g or 0.0)
    p.max_velocity = float(exp.max_velocity or 0.0)
    p.max_acceleration = float(exp.max_acceleration or 0.0)
    p.max_jerk = float(exp.max_jerk or 0.0)
    p.sample_rate = float(exp.sample_rate)
    p.chirp_f0, p.chirp_f1 = float(exp.chirp_f0), float(exp.chirp_f1)
    p.chirp_duration, p.chirp_amplitude = float(exp.chirp_duration), float(exp.chirp_amplitude)
    p.build = exp.build
    notes = exp.notes
    if exp.plan_entry:
        notes = yaml.safe_dump({"plan_entry": exp.plan_entry, "notes": exp.notes},
                               sort_keys=False)
    return ExperimentSpec(campaign=exp.campaign, run_id=exp.run_id, profile=p, build=exp.build,
                          repetitions=exp.repetitions, settle_time=float(exp.settle_time),
                          tare_duration=float(exp.tare_duration), notes=notes)


class ProgressLine:
    """One status line per run: rewritten in place on a terminal, a line per change otherwise."""

    def __init__(self, stream: TextIO = sys.stdout, prefix: str = "") -> None:
        self.stream = stream
        self.prefix = prefix
        self.tty = stream.isatty()
        self._last = ""

    def show(self, state: str, progress: float, repetition: int, message: str) -> None:
        bar_n = 20
        filled = round(progress * bar_n)
        text = (f"{self.prefix}[{'#' * filled}{'.' * (bar_n - filled)}] {100 * progress:5.1f}% "
                f"{state:<15} rep {repetition} {message}")
        key = f"{state}|{message}"
        if self.tty:
            self.stream.write("\r" + text[:150].ljust(150))
            self.stream.flush()
        elif key != self._last:
            self.stream.write(text + "\n")
            self.stream.flush()
        self._last = key

    def end(self, text: str) -> None:
        if self.tty:
            self.stream.write("\r" + " " * 150 + "\r")
        self.stream.write(f"{self.prefix}{text}\n")
        self.stream.flush()


class ExperimentClient:
    """Sends experiments to ``experiment/run`` and waits for them, spinning its own node."""

    def __init__(self, runner: NodeRunner, node: Node) -> None:
        self.runner = runner
        self.node = node
        self.client = ActionClient(node, RunExperiment, "experiment/run")
        self.lock_client = node.create_client(SetAxisLock, "drive/set_lock")
        self._simulated_bus: bool | None = None  # of the newest drive/state (None: none yet)
        node.create_subscription(DriveState, "drive/state", self._on_drive_state, 5)

    def _on_drive_state(self, msg: DriveState) -> None:
        self._simulated_bus = bool(msg.simulated_bus)

    def auto_confirm_refusal(self, what: str, timeout: float = DRIVE_STATE_WAIT) -> str | None:
        """Why ``what`` (an option that confirms locks without asking) is refused: unless
        drive/state (waited for up to ``timeout`` s) says the drive bus is simulated."""
        self.spin_until(lambda: self._simulated_bus is not None, timeout)
        if self._simulated_bus:
            return None
        why = (f"no drive/state within {timeout:g} s, so the drive bus is not known to be "
               "simulated" if self._simulated_bus is None else
               "drive_node's bus is not simulated (drive/state simulated_bus false)")
        return (f"{what} confirms locks without asking, which only the simulation may: {why}; "
                "on a real bus the operator confirms every lock at the prompt")

    def terminal_required(self, timeout: float = DRIVE_STATE_WAIT) -> str | None:
        """Why only an operator at a terminal may answer the lock prompts (None: the drive
        bus is simulated, so a script on standard input may): a real bus, or one whose
        drive/state did not come within ``timeout`` s."""
        self.spin_until(lambda: self._simulated_bus is not None, timeout)
        if self._simulated_bus:
            return None
        return ("the drive bus is not simulated: a mechanical lock is confirmed by an operator "
                "at a terminal, not by a script on standard input")

    @property
    def interrupted(self) -> bool:
        """A Ctrl-C or SIGTERM arrived: cancel the current run cleanly."""
        return self.runner.stop.is_set()

    def close(self) -> None:
        """Shut down the executor, the node and the node's (private) ROS context."""
        self.runner.close()

    def spin_until(self, cond: Callable[[], bool], timeout: float) -> bool:
        return self.runner.spin_until(cond, timeout)

    def wait_for_sequencer(self, timeout: float) -> bool:
        return self.spin_until(self.client.server_is_ready, timeout)

    def confirm_lock(self, joint: str, lock: bool, confirmed_by: str) -> tuple[bool, str]:
        """The operator's confirmation: drive/set_lock with confirmed=true, naming who gave
        it."""
        if not self.spin_until(self.lock_client.service_is_ready, 10.0):
            return False, "drive/set_lock not available"
        fut = self.lock_client.call_async(SetAxisLock.Request(
            joint_name=joint, lock=lock, confirmed=True, confirmed_by=confirmed_by))
        if not self.spin_until(fut.done, 10.0):
            return False, "no answer from drive/set_lock"
        res = fut.result()
        return bool(res.success), res.message

    def run(self, spec: ExperimentSpec, on_feedback: Callable[[Any], None],
            timeout: float, operator: OperatorConsole | None = None
            ) -> tuple[int, RunExperiment.Result]:
        """Run one experiment; returns (exit code, result). Ctrl-C cancels it cleanly, and so
        does an ``operator`` who cannot confirm a lock (closed stdin)."""
        result = RunExperiment.Result()

        def feedback(fb: Any) -> None:
            on_feedback(fb.feedback)
            if operator is not None:
                operator.on_feedback(fb.feedback.message)

        goal_future = self.client.send_goal_async(
            RunExperiment.Goal(spec=spec), feedback_callback=feedback)
        if not self.spin_until(goal_future.done, 10.0):
            result.message = "no answer from the sequencer to the goal"
            return EXIT_NO_SEQUENCER, result
        handle = goal_future.result()
        if not handle.accepted:
            result.message = "goal rejected by the sequencer (busy?)"
            return EXIT_REFUSED, result
        res_future = handle.get_result_async()
        deadline = time.monotonic() + timeout
        cancel_sent = False
        cancel_reason = ""
        while not self.spin_until(res_future.done, 0.05):
            if operator is not None and not cancel_sent and not cancel_reason:
                cancel_reason = operator.poll() or ""  # (outside any callback: may call)
            if (self.interrupted or cancel_reason or time.monotonic() > deadline) \
                    and not cancel_sent:
                if cancel_reason:
                    print(f"\ncancelling the run: {cancel_reason}", file=sys.stderr)
                handle.cancel_goal_async()
                cancel_sent = True
                deadline = time.monotonic() + 30.0  # let it stop safely and close the bag
            elif cancel_sent and time.monotonic() > deadline:
                result.message = "the sequencer did not confirm the cancel within 30 s"
                return EXIT_ABORTED, result
        result = res_future.result().result
        if cancel_reason and not result.success:
            result.message += f" ({cancel_reason})"
        if result.success:
            return EXIT_OK, result
        refused = result.message.startswith("refused")
        return (EXIT_REFUSED if refused else EXIT_ABORTED), result


def open_client(node_name: str, argv: Sequence[str] | None, interrupt_message: str
                ) -> ExperimentClient:
    """An ExperimentClient on a private ROS context, node and executor for a command-line
    script (:meth:`ExperimentClient.close` ends all three).

    The first Ctrl-C (or SIGTERM) only flags ``client.interrupted`` so that the current run is
    cancelled cleanly; a second Ctrl-C leaves at once (KeyboardInterrupt).
    """
    runner = NodeRunner(argv, executor="single", private_context=True,
                        on_first_signal=lambda _name: print(f"\n{interrupt_message}",
                                                            file=sys.stderr)).open()
    node = runner.add(Node(node_name, context=runner.context))
    return ExperimentClient(runner, node)


def _theta(deg: Sequence[float]) -> tuple[float, float]:
    return math.radians(deg[0]), math.radians(deg[1])


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="run_experiment",
        description="Run one experiment on the sequencer (experiment/run): lock the idle "
        "actuator, move to the start pose, tare, record, run the profile, settle, unlock. "
        "Exit codes: 0 done, 1 aborted, 2 refused, 3 no sequencer.")
    ap.add_argument("--dof", type=int, choices=(1, 2), required=True, help="moving actuator")
    ap.add_argument("--build", choices=BUILDS, default="balanced",
                    help="counter-masses fitted (balanced) or removed (unbalanced)")
    ap.add_argument("--accel-g", type=float, help="target peak tip acceleration, G")
    ap.add_argument("--max-velocity", type=float, help="rad/s limit of the moving actuator")
    ap.add_argument("--max-acceleration", type=float, help="rad/s^2 limit")
    ap.add_argument("--max-jerk", type=float, help="rad/s^3 limit")
    ap.add_argument("--start-theta", type=float, nargs=2, metavar=("T1", "T2"),
                    help="start pose, deg (default: the thesis start pose of the DoF; a sweep's "
                    "centre (45, 135))")
    ap.add_argument("--goal-theta", type=float, nargs=2, metavar=("T1", "T2"),
                    help="goal pose, deg (default: the thesis goal pose of the DoF)")
    ap.add_argument("--sweep", action="store_true", help="a chirp about the start pose")
    ap.add_argument("--f0", type=float, default=10.0, help="sweep start frequency, Hz")
    ap.add_argument("--f1", type=float, default=200.0, help="sweep end frequency, Hz")
    ap.add_argument("--sweep-duration", type=float, default=4.0, help="sweep duration, s")
    ap.add_argument("--amplitude", type=float, default=1e-4, help="sweep amplitude, rad")
    ap.add_argument("--repetitions", type=int, default=1, help="repetitions (one bag each)")
    ap.add_argument("--settle", type=float, default=0.5, help="s recorded after the motion")
    ap.add_argument("--tare-duration", type=float, default=0.0, help="s; 0 = node default")
    ap.add_argument("--sample-rate", type=float, default=1000.0, help="trajectory rate, Hz")
    ap.add_argument("--campaign", default="manual", help="bags/<campaign>/ (default: manual)")
    ap.add_argument("--run-id", help="run name (default: from the profile and the time)")
    ap.add_argument("--notes", default="", help="free text stored in the metadata")
    ap.add_argument("--timeout", type=float, default=600.0,
                    help="s before the run is cancelled (default 600)")
    ap.add_argument("--wait-sequencer", type=float, default=20.0,
                    help="s to wait for the sequencer to appear")
    ap.add_argument("--confirm-locks", action="store_true",
                    help="when the sequencer waits for the operator's lock confirmation, "
                    "confirm without asking, as \"simulation\": refused (exit 2) unless "
                    "drive/state says the drive bus is simulated; without it the operator is "
                    "prompted and the line typed names them in the confirmation (empty: the "
                    "login), a closed stdin cancels the run, and on a real bus only a terminal "
                    "may answer (a scripted operator on a pipe is for the simulation)")
    return ap


def experiment_from_args(args: argparse.Namespace) -> Experiment:
    kind = "sweep" if args.sweep else "profile"
    if kind == "sweep":
        start = _theta(args.start_theta or CENTRE_DEG)
        goal = None
    else:
        start = _theta(args.start_theta or THESIS_START_DEG[args.dof])
        goal = _theta(args.goal_theta or THESIS_GOAL_DEG[args.dof])
    run_id = args.run_id or (
        f"dof{args.dof}-" + ("sweep" if args.sweep else f"{args.accel_g:g}g"
                             if args.accel_g else "limits")
        + f"-{args.build}-{datetime.now().strftime('%Y%m%d-%H%M%S')}")
    exp = Experiment(
        campaign=args.campaign, run_id=run_id, dof=args.dof, build=args.build, kind=kind,
        start_theta=start, goal_theta=goal, peak_tip_accel_g=args.accel_g,
        max_velocity=args.max_velocity, max_acceleration=args.max_acceleration,
        max_jerk=args.max_jerk, sample_rate=args.sample_rate, chirp_f0=args.f0,
        chirp_f1=args.f1, chirp_duration=args.sweep_duration, chirp_amplitude=args.amplitude,
        repetitions=args.repetitions, settle_time=args.settle,
        tare_duration=args.tare_duration, notes=args.notes)
    return validate(exp)


def operator_console(client: ExperimentClient, auto: bool,
                     require_terminal: str | None = None) -> OperatorConsole:
    """The operator's prompts for this client: confirmed over ``drive/set_lock``."""
    return OperatorConsole(client.confirm_lock, auto=auto, require_terminal=require_terminal)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(remove_ros_args(argv)[1:])
    try:
        exp = experiment_from_args(args)
    except SpecError as exc:
        print(f"run_experiment: refused: {exc}", file=sys.stderr)
        return EXIT_REFUSED
    client = open_client(
        "run_experiment", argv, "cancelling (Ctrl-C again to leave at once) ...")
    try:
        if not client.wait_for_sequencer(args.wait_sequencer):
            print("run_experiment: no sequencer (experiment/run) on this ROS domain",
                  file=sys.stderr)
            return EXIT_NO_SEQUENCER
        if args.confirm_locks:
            refusal = client.auto_confirm_refusal("--confirm-locks")
            if refusal is not None:
                print(f"run_experiment: refused: {refusal}", file=sys.stderr)
                return EXIT_REFUSED
        line = ProgressLine(prefix=f"{exp.run_id} ")

        def on_fb(fb: Any) -> None:
            line.show(fb.state, fb.progress, fb.repetition, fb.message)

        operator = operator_console(
            client, args.confirm_locks,
            require_terminal=None if args.confirm_locks else client.terminal_required())
        code, result = client.run(spec_msg(exp), on_fb, args.timeout, operator)
        line.end(("done: " if code == EXIT_OK else "FAILED: ") + result.message)
        for path in result.bag_paths:
            print(f"  bag: {path}")
        if code != EXIT_OK:
            print(f"run_experiment: {result.message}", file=sys.stderr)
        return code
    except KeyboardInterrupt:
        return EXIT_ABORTED
    finally:
        client.close()


if __name__ == "__main__":
    sys.exit(main())
