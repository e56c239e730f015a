#!/usr/bin/env python3
"""The fault-injection harness: the bench, the scenario registry and the runner.

Every scenario is a function ``(bench) -> (passed, detail)`` registered with :func:`scenario`
in one of the ``fault_scenarios_*.py`` modules, the one place to add it:

    @scenario()                    # on the shared rig graph (fault_rig_host.py)
    def sc_sample_gap(b: Bench) -> tuple[bool, str]: ...

    @scenario(own_graph=True)      # opens a graph of its own (Bench.open_graph / rig_graph)
    def sc_late_hardware(b: Bench) -> tuple[bool, str]: ...

The name is the function's without ``sc_``. :func:`run` runs the registered scenarios (all, or
those named), the shared-graph ones first in the order they were registered (those registered
with ``last=True`` after the others: they leave the graph changed), then the ones with a graph
of their own, and prints the results (one JSON object with ``--json``). fault_injection.py
imports every scenario module and calls it; a scenario module run as a script calls it with its
own scenarios only.

This module imports no other module of benchmarks/ (the scenario modules import it).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.harness.sim_graph import SEQ_SLACK, SIM_SLACK  # noqa: E402  (after sys.path)

#: the script hosting the shared rig graph with its fault services
RIG_HOST = Path(__file__).resolve().with_name("fault_rig_host.py")

ScenarioFunc = Callable[["Bench"], tuple[bool, str]]


@dataclass(frozen=True)
class Scenario:
    """A registered scenario: its name, function, and the graph it runs on."""

    name: str
    func: ScenarioFunc
    own_graph: bool = False  # opens its own graph (else: the shared rig graph)
    last: bool = False  # on the shared graph, after the others (it leaves the graph changed)

    @property
    def order(self) -> int:
        """0: shared graph, 1: shared graph, last; 2: own graph."""
        return 2 if self.own_graph else int(self.last)


#: every registered scenario, by name, in the order of registration
SCENARIOS: dict[str, Scenario] = {}


def register(name: str, func: ScenarioFunc, *, own_graph: bool = False,
             last: bool = False) -> Scenario:
    """Add a scenario; raises ValueError if ``name`` is taken (a module loaded twice)."""
    if name in SCENARIOS:
        raise ValueError(f"fault scenario {name!r} registered twice ({func.__module__} and "
                         f"{SCENARIOS[name].func.__module__})")
    SCENARIOS[name] = entry = Scenario(name, func, own_graph, last)
    return entry


def scenario(*, own_graph: bool = False, last: bool = False
             ) -> Callable[[ScenarioFunc], ScenarioFunc]:
    """Decorator: register ``sc_<name>`` as the scenario ``<name>`` (see :func:`register`)."""

    def add(func: ScenarioFunc) -> ScenarioFunc:
        register(func.__name__.removeprefix("sc_"), func, own_graph=own_graph, last=last)
        return func

    return add


class Bench:
    """One private graph at a time; helpers to talk to it."""

    def __init__(self, workdir: Path, verbose: bool) -> None:
        self.workdir = workdir
        self.verbose = verbose
        self.graph: Any = None
        self.bags = workdir / "bags"
        self.bags.mkdir(parents=True, exist_ok=True)
        self.completed_bag: Path | None = None
        self.procs: dict[str, Any] = {}
        self._clients: dict[str, Any] = {}  # of the current graph
        #: the graph the stop scenarios share while it has its drive_node (fault_scenarios_stops)
        self.stops_graph: Any = None

    def log(self, text: str) -> None:
        if self.verbose:
            print(f"[fault_injection] {text}", file=sys.stderr, flush=True)

    # --- graphs --------------------------------------------------------------------------------
    def open_graph(self, name: str) -> Any:
        from tests.harness.ros_graph import RosGraph, allocate_domain_id, graph_environment

        self.close_graph()
        log_dir = ROOT / "log" / "fault_injection" / name
        (log_dir / "ros").mkdir(parents=True, exist_ok=True)
        domain = allocate_domain_id()
        self.graph = RosGraph(domain_id=domain, log_dir=log_dir,
                              env=graph_environment(domain, log_dir))
        self.procs = {}
        self._clients = {}
        return self.graph

    def close_graph(self) -> None:
        if self.graph is not None:
            self.graph.close()
            self.graph = None

    def start_cmd(self, label: str, cmd: list[str]) -> Any:
        from tests.harness.ros_graph import ManagedProcess

        g = self.graph
        log_path = g.log_dir / f"{len(g.processes):02d}-{label}.log"
        with open(log_path, "wb") as log_file:
            popen = subprocess.Popen(cmd, stdout=log_file, stderr=subprocess.STDOUT, env=g.env,
                                     start_new_session=True, stdin=subprocess.DEVNULL)
        proc = ManagedProcess(label, popen, log_path)
        g.processes.append(proc)
        self.procs[label] = proc
        return proc

    def start(self, label: str, pkg: str, exe: str, *args: str, ros_args: list[str] | None = None,
              stdin_pipe: bool = False) -> Any:
        proc = self.graph.start(pkg, exe, *args, ros_args=ros_args, name=label,
                                stdin_pipe=stdin_pipe)
        self.procs[label] = proc
        return proc

    def rig_graph(self, name: str, recorder_params: list[str] | None = None,
                  operator_timeout: float | None = None) -> None:
        """The simulated rig graph; with ``operator_timeout`` the real rig's lock defaults
        (neither drive_node nor the sequencer confirms a lock: an operator must, in time)."""
        self.open_graph(name)
        operator = operator_timeout is not None
        self.start_cmd("rig", [sys.executable, str(RIG_HOST),
                               "--ros-args", *SIM_SLACK, "-p",
                               f"auto_confirm_lock:={'false' if operator else 'true'}"])
        self.start("kinematics", "superb_kinematics", "kinematics_node")
        self.start_recorder(recorder_params)
        locks = (["-p", "auto_confirm_locks:=false", "-p", f"operator_timeout:={operator_timeout}"]
                 if operator else ["-p", "auto_confirm_locks:=true"])
        self.start("sequencer", "superb_experiments", "sequencer",
                   ros_args=[*locks, "-p", f"bags_root:={self.bags}", *SEQ_SLACK])
        self.setup_clients()

    def start_recorder(self, params: list[str] | None = None) -> None:
        self.start("recorder", "superb_experiments", "recorder",
                   ros_args=["-p", f"bags_root:={self.bags}", "-p", "min_free_mb:=50.0",
                             *(params or [])])

    def setup_clients(self) -> None:
        from rcl_interfaces.srv import SetParameters
        from rclpy.action import ActionClient

        from superb_msgs.action import RunExperiment
        from superb_msgs.msg import DriveState, LoadCellBlock
        from superb_msgs.srv import DriveCommand, StartRecording, StopRecording

        node = self.graph.node
        for name, srv_type in (("recorder/start", StartRecording), ("recorder/stop",
                               StopRecording), ("drive/command", DriveCommand),
                               ("/drive_node/set_parameters", SetParameters),
                               ("/recorder/set_parameters", SetParameters)):
            self.client(name, srv_type)  # discovered while the graph comes up
        self.action = ActionClient(node, RunExperiment, "experiment/run")
        self.drive: list[Any] = []
        self.drive_count = 0
        self.blocks = 0
        node.create_subscription(DriveState, "drive/state", self._on_drive, 10)

        def on_block(_m: Any) -> None:
            self.blocks += 1

        node.create_subscription(LoadCellBlock, "loadcell/blocks", on_block, 100)
        self.graph.wait_for_action_server(self.action, timeout=60)
        self.graph.wait_until(lambda: len(self.drive) > 2 and self.blocks > 10, 60,
                              "drive/state and load-cell blocks")

    def _on_drive(self, msg: Any) -> None:
        self.drive.append(msg)
        self.drive_count += 1
        del self.drive[:-50]

    def recorder_answers(self, timeout: float = 30.0) -> None:
        """After a restart of the recorder: wait until the new process answers (recorder/stop
        while nothing records: refused, harmless). Until it is discovered, a request goes only
        to the killed recorder's stale endpoint and is lost."""
        from superb_msgs.srv import StopRecording
        from tests.harness.ros_graph import WaitTimeout

        deadline = time.monotonic() + timeout
        node = self.graph.node
        while True:
            ping = node.create_client(StopRecording, "recorder/stop")
            try:
                self.graph.call(ping, StopRecording.Request(reason="ping"), timeout=2.0)
                return
            except WaitTimeout:
                if time.monotonic() > deadline:
                    raise
            finally:
                node.destroy_client(ping)

    def client(self, name: str, srv_type: Any) -> Any:
        """One client per service and graph, made early (setup_clients) where possible: the
        first request of a client made just before it can lose its answer (the server answers
        before it has discovered the client's response reader; rmw_fastrtps: "failed to send
        response (timeout)"), and a recorder/start must not be sent twice."""
        if name not in self._clients:
            self._clients[name] = self.graph.node.create_client(srv_type, name)
        return self._clients[name]

    def trigger(self, name: str, srv_type: Any, req: Any) -> Any:
        return self.graph.call(self.client(name, srv_type), req, timeout=20)

    def drive_command(self, command: int) -> Any:
        from superb_msgs.srv import DriveCommand

        return self.trigger("drive/command", DriveCommand, DriveCommand.Request(command=command))

    def set_parameter(self, node: str, name: str, value: float) -> Any:
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters

        req = SetParameters.Request(parameters=[Parameter(name=name, value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=float(value)))])
        res = self.trigger(f"/{node}/set_parameters", SetParameters, req)
        if not res.results[0].successful:
            raise AssertionError(f"{node} {name}:={value} refused: {res.results[0].reason}")
        return res

    def fresh_drive_state(self) -> Any:
        n = self.drive_count
        self.graph.wait_until(lambda: self.drive_count >= n + 2, 10, "fresh drive/state")
        return self.drive[-1]

    # --- experiments -----------------------------------------------------------------------------
    def experiment(self, run_id: str, kind: str = "profile", dof: int = 2, g: float = 1.6,
                   duration: float = 5.0) -> Any:
        from superb_experiments.sequencing.spec import (
            CENTRE_DEG,
            THESIS_GOAL_DEG,
            THESIS_START_DEG,
            Experiment,
        )

        rad = lambda d: tuple(math.radians(x) for x in d)  # noqa: E731
        if kind == "sweep":
            return Experiment(campaign="faults", run_id=run_id, dof=dof, kind="sweep",
                              start_theta=rad(CENTRE_DEG), chirp_f0=10, chirp_f1=80,
                              chirp_duration=duration, chirp_amplitude=1e-4, settle_time=0.2)
        return Experiment(campaign="faults", run_id=run_id, dof=dof,
                          start_theta=rad(THESIS_START_DEG[dof]),
                          goal_theta=rad(THESIS_GOAL_DEG[dof]), peak_tip_accel_g=g,
                          settle_time=0.3)

    def run(self, exp: Any, during: Callable[[], None] | None = None,
            when: str = "RUNNING", timeout: float = 90.0) -> Any:
        """Send one experiment; call ``during`` once the sequencer reports ``when``."""
        from superb_experiments.sequencing.run_experiment import spec_msg

        from superb_msgs.action import RunExperiment

        fb: list[Any] = []
        g = self.graph
        fut = self.action.send_goal_async(RunExperiment.Goal(spec=spec_msg(exp)),
                                          feedback_callback=lambda f: fb.append(f.feedback))
        handle = g.wait_future(fut, 20, "goal response")
        if not handle.accepted:
            raise AssertionError("goal rejected")
        res_fut = handle.get_result_async()
        self.handle = handle
        if during is not None:
            g.wait_until(lambda: res_fut.done() or any(f.state == when for f in fb), 60,
                         f"state {when}")
            if res_fut.done():
                return res_fut.result().result
            during()
        return g.wait_future(res_fut, timeout, "experiment result").result

    def run_yaml(self, bag: str) -> dict[str, Any]:
        import yaml

        return yaml.safe_load((Path(bag) / "run.yaml").read_text()) or {}

    def still_at_rest(self, seconds: float = 0.5) -> tuple[bool, str]:
        n = self.drive_count
        self.graph.wait_until(lambda: self.drive_count >= n + 3, 10, "fresh drive/state")
        first = self.drive[-1]
        self.graph.spin_for(seconds)
        last = self.drive[-1]
        moved = max(abs(a.position - b.position) for a, b in zip(first.axes, last.axes,
                                                                  strict=True))
        return (moved < 1e-4 and not last.running_profile,
                f"moved {moved:.2e} rad over {seconds} s, running_profile={last.running_profile}")


def expect_abort(res: Any, needle: str, bench: Bench) -> tuple[bool, str]:
    """The run failed with ``needle`` in the reason and its bag was closed as aborted."""
    if res.success:
        return False, f"run succeeded although the fault was injected: {res.message}"
    if needle not in res.message:
        return False, f"unexpected reason: {res.message}"
    if not res.bag_paths:
        return False, f"no bag: {res.message}"
    meta = bench.run_yaml(res.bag_paths[-1])
    reason = str(meta.get("stop_reason", ""))
    if not (reason.startswith("aborted") or reason.startswith("disk full")):
        return False, f"bag stop_reason {reason!r}"
    return True, f"{res.message}; bag stop_reason {reason!r}"


def run(argv: list[str] | None = None, description: str | None = None) -> int:
    """Run the registered scenarios named in ``argv`` (all without names) and print the
    results; 0 if every one passed, else 1. Options: ``--json``, ``--only NAME ...`` (or the
    names as arguments), ``--keep`` (the bags folder), ``-v``."""
    names = list(SCENARIOS)
    ap = argparse.ArgumentParser(description=description or __doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", metavar="NAME",
                    help=f"run only these scenarios (of: {', '.join(names)})")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--only", nargs="+", choices=names, default=[], metavar="NAME",
                    help="run only these scenarios (as the names)")
    ap.add_argument("--keep", action="store_true", help="keep the bags folder")
    ap.add_argument("-v", "--verbose", action="store_true", help="log each step on stderr")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    unknown = [n for n in args.names if n not in SCENARIOS]
    if unknown:
        ap.error(f"unknown scenario(s) {', '.join(unknown)} (of: {', '.join(names)})")
    only = set(args.names) | set(args.only)
    wanted = sorted((s for s in SCENARIOS.values() if not only or s.name in only),
                    key=lambda s: s.order)
    (ROOT / "log").mkdir(exist_ok=True)
    workdir = Path(tempfile.mkdtemp(prefix="superb_faults_", dir=ROOT / "log"))
    bench = Bench(workdir, args.verbose)
    results: list[dict[str, Any]] = []
    try:
        if any(not s.own_graph for s in wanted):
            bench.rig_graph("rig")
        for entry in wanted:
            t0 = time.monotonic()
            bench.log(f"{entry.name} ...")
            try:
                passed, detail = entry.func(bench)
            except Exception as exc:
                passed, detail = False, f"{type(exc).__name__}: {exc}"
            bench.log(f"{entry.name}: {'PASS' if passed else 'FAIL'} {detail}")
            results.append({"name": entry.name, "passed": bool(passed), "detail": detail,
                            "seconds": round(time.monotonic() - t0, 1)})
    finally:
        bench.close_graph()
        if not args.keep:
            shutil.rmtree(workdir, ignore_errors=True)
    if args.json:
        print(json.dumps({"scenarios": results}, indent=1))
    else:
        for r in results:
            print(f"{'PASS' if r['passed'] else 'FAIL'}  {r['name']:<22} {r['detail']}")
    return 0 if all(r["passed"] for r in results) else 1
