#!/usr/bin/env python3
"""Fault injection on the simulated rig: each scenario injects one fault and checks the outcome.

    source scripts/env.sh && python benchmarks/fault_injection.py [--json] [--only NAME ...]

Prints {"scenarios": [{"name", "passed", "detail"}]} with --json. Scenarios (docs/experiments.md):
limit_violation, operator_abort, sample_gap, daq_disconnect, malformed_can_frames, disk_full,
recorder_sigkill, truncated_bag, cancel_near_limit, drive_reboot_mid_run,
operator_lock_workflow, feedback_never_starts, drive_node_sigkill, drive_power_cycle,
late_hardware (those two in fault_scenarios_lifecycle.py), auto_confirm_on_real_bus
(fault_scenarios_locks.py).

The rig is sim_rig's own composition (``superb_drivers.sim_rig.build_sim_rig``) hosted by this
script in a child process (``--host-rig``), which adds fault services on top of it:
``fault/daq_gap`` and ``fault/daq_malformed`` (std_srvs/Trigger), ``fault/daq_connected``
(std_srvs/SetBool) on the simulated DAQ, and ``fault/can_malformed`` (Trigger: bad frames on the
drives' virtual CAN bus), ``fault/drive_reboot`` (Trigger: drive 2 resets). drive_node_sigkill
runs drive_node in its own process against ``sim_drives`` (UNIX-socket CAN bridge) with
``sim_daq`` load cells, so drive_node can be killed alone; feedback_never_starts does the same
against ``sim_drives --mute-tpdos 2`` (drive 2's TPDOs muted from power-on). Both use the
point-to-point link (``sim_drives --p2p``), the drives under SCHED_FIFO where permitted.
operator_lock_workflow runs the rig with the real rig's lock defaults (nothing auto-confirmed)
and ``run_experiment`` answered by a scripted operator on its standard input. disk_full uses
the recorder's free-space threshold (``min_free_mb`` raised to just below the free space): no
small file system can be mounted here.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import psutil

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.harness.sim_drives import (  # noqa: E402
    cyclic_processes,
    drive_bus_params,
    sim_drives_args,
)
from tests.harness.sim_graph import SEQ_SLACK, SIM_SLACK  # noqa: E402  (after sys.path)

#: fault_scenarios_stops.py's scenarios (its module imports this one: the names are repeated
#: here, and fault_scenarios_stops checks they match)
STOP_SCENARIOS = ("safety_stop_at_speed", "abort_at_speed", "disable_at_speed",
                  "deactivate_mid_profile", "recovery_with_lock_fitted", "sigterm_mid_profile",
                  "cyclic_process_hang", "cyclic_process_death")

SCENARIOS = ("limit_violation", "operator_abort", "sample_gap", "daq_disconnect",
             "malformed_can_frames", "disk_full", "recorder_sigkill", "truncated_bag",
             "cancel_near_limit",
             # leaves drive 2 rebooted (drive_node must restart): the last one on this graph
             "drive_reboot_mid_run",
             # each on a graph of its own
             "operator_lock_workflow", "feedback_never_starts", "drive_node_sigkill",
             "drive_power_cycle", "late_hardware", "auto_confirm_on_real_bus",
             # the ways motion ends, on the rig's layout (fault_scenarios_stops.py)
             *STOP_SCENARIOS)
#: the scenarios that do not use the shared rig graph (each opens its own)
OWN_GRAPH = ("operator_lock_workflow", "feedback_never_starts", "drive_node_sigkill",
             "drive_power_cycle", "late_hardware", "auto_confirm_on_real_bus", *STOP_SCENARIOS)


# =============================================================================== rig host mode
def host_rig(argv: list[str]) -> int:
    """sim_rig plus fault services, in this process (python-can's virtual bus is per process)."""
    import can
    from rclpy.node import Node
    from std_srvs.srv import SetBool, Trigger
    from superb_drivers.drive.bus import make_bus
    from superb_drivers.sim_rig import serve_rig

    def fault_services(rig: Any) -> list[Node]:
        daq = rig.components[0] if rig.components else None
        bus = make_bus("virtual", rig.channel)

        class Faults(Node):
            def __init__(self) -> None:
                super().__init__("fault_injector")
                self.create_service(Trigger, "fault/daq_gap", self._gap)
                self.create_service(Trigger, "fault/daq_malformed", self._daq_bad)
                self.create_service(SetBool, "fault/daq_connected", self._conn)
                self.create_service(Trigger, "fault/can_malformed", self._can_bad)
                self.create_service(Trigger, "fault/drive_reboot", self._reboot)

            def _reboot(self, _req: Any, res: Any) -> Any:
                rig.drives.drives[1].reboot()  # drive 2 resets on its own: boot-up sent
                res.success, res.message = True, "drive 2 rebooted"
                return res

            def _gap(self, _req: Any, res: Any) -> Any:
                daq.inject_gap(250)
                res.success, res.message = True, "250 samples lost at the DAQ"
                return res

            def _daq_bad(self, _req: Any, res: Any) -> Any:
                from superb_drivers.sim.daq import MALFORMED_KINDS

                for kind in MALFORMED_KINDS:
                    daq.inject_malformed(kind, 3)
                res.success, res.message = True, f"{3 * len(MALFORMED_KINDS)} malformed DAQ frames"
                return res

            def _conn(self, req: Any, res: Any) -> Any:
                (daq.reconnect if req.data else daq.disconnect)()
                res.success, res.message = True, "connected" if req.data else "disconnected"
                return res

            def _can_bad(self, _req: Any, res: Any) -> Any:
                frames = []
                for _ in range(5):  # heartbeat of drive 1 with 3 bytes, error frames: malformed
                    frames.append(can.Message(arbitration_id=0x701, data=[5, 0, 0],
                                              is_extended_id=False))
                    frames.append(can.Message(is_error_frame=True, is_extended_id=False))
                    frames.append(can.Message(arbitration_id=0x6F0, data=[1, 2],  # unexpected
                                              is_extended_id=False))
                for f in frames:
                    bus.send(f)
                res.success, res.message = True, "10 malformed + 5 unexpected frames sent"
                return res

        return [Faults()]

    return serve_rig(argv, num_threads=4, extend=fault_services)


# =============================================================================== the scenarios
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
        self.start_cmd("rig", [sys.executable, str(Path(__file__).resolve()), "--host-rig",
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


def sc_drive_reboot_mid_run(b: Bench) -> tuple[bool, str]:
    """Drive 2 reboots during a profile (boot-up on the bus): the master faults the axis, stops
    the run with "drive rebooted", the bag is closed as aborted."""
    from std_srvs.srv import Trigger

    res = b.run(b.experiment("reboot", dof=2), lambda: (
        b.graph.spin_for(0.05), b.trigger("fault/drive_reboot", Trigger, Trigger.Request())))
    ok, detail = expect_abort(res, "drive rebooted", b)
    axis = b.drive[-1].axes[1]
    return ok and axis.fault, f"{detail}; actuator_2 fault {axis.fault} ({axis.state})"


def sc_limit_violation(b: Bench) -> tuple[bool, str]:
    before = b.drive[-1]
    res = b.run(b.experiment("limit", dof=1, g=40.0))
    ok_rest, rest = b.still_at_rest()
    moved = max(abs(a.position - c.position) for a, c in zip(before.axes, b.drive[-1].axes,
                                                               strict=True))
    ok = (not res.success and res.message.startswith("refused") and not res.bag_paths
          and ok_rest and moved < 1e-4)
    return ok, f"{res.message}; no bag: {not res.bag_paths}; rig {rest}, {moved:.1e} rad since"


def sc_operator_abort(b: Bench) -> tuple[bool, str]:
    res = b.run(b.experiment("abort", kind="sweep"), lambda: (b.graph.spin_for(0.5),
                                                             b.handle.cancel_goal_async()))
    ok, detail = expect_abort(res, "cancelled", b)
    ok_rest, rest = b.still_at_rest()
    reason = b.run_yaml(res.bag_paths[0]).get("stop_reason") if res.bag_paths else None
    return ok and ok_rest and reason == "aborted: cancelled", f"{detail}; after: {rest}"


def sc_sample_gap(b: Bench) -> tuple[bool, str]:
    from std_srvs.srv import Trigger

    res = b.run(b.experiment("gap", kind="sweep"),
                lambda: (b.graph.spin_for(0.5), b.trigger("fault/daq_gap", Trigger,
                                                          Trigger.Request())))
    ok, detail = expect_abort(res, "load-cell gap", b)
    return ok, detail


def sc_daq_disconnect(b: Bench) -> tuple[bool, str]:
    from std_srvs.srv import SetBool

    res = b.run(b.experiment("daq-off", kind="sweep"),
                lambda: (b.graph.spin_for(0.5), b.trigger("fault/daq_connected", SetBool,
                                                          SetBool.Request(data=False))))
    ok, detail = expect_abort(res, "load cells silent", b)
    b.trigger("fault/daq_connected", SetBool, SetBool.Request(data=True))
    n = b.blocks
    b.graph.wait_until(lambda: b.blocks > n + 20, 20, "load cells streaming again")
    return ok, detail + "; streaming again after reconnect"


def sc_malformed_can_frames(b: Bench) -> tuple[bool, str]:
    from diagnostic_msgs.msg import DiagnosticArray
    from std_srvs.srv import Trigger

    diags: list[Any] = []
    b.graph.node.create_subscription(DiagnosticArray, "diagnostics", diags.append, 50)
    m0 = b.drive[-1].malformed_frames
    u0 = b.drive[-1].unexpected_frames
    b.trigger("fault/can_malformed", Trigger, Trigger.Request())
    b.trigger("fault/daq_malformed", Trigger, Trigger.Request())
    b.graph.wait_until(lambda: b.drive[-1].malformed_frames >= m0 + 10, 10,
                       "malformed frames counted by drive_node")
    dm = b.drive[-1].malformed_frames - m0
    du = b.drive[-1].unexpected_frames - u0

    def loadcell_counted() -> str | None:
        for arr in diags:
            for st in arr.status:
                if "malformed" in st.message:
                    return f"{st.name}: {st.message}"
        return None

    lc = b.graph.wait_until(loadcell_counted, 10, "loadcell_node diagnostics counting them")
    res = b.run(b.experiment("after-bad-frames"))   # both nodes still work: a full run
    return (res.success and dm >= 10 and du >= 5,
            f"drive_node: +{dm} malformed, +{du} unexpected; {lc}; run afterwards: "
            f"{res.message}")


def sc_disk_full(b: Bench) -> tuple[bool, str]:
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from superb_experiments.recording.reader import open_run

    first = b.run(b.experiment("before-disk-full"))
    if not first.success:
        return False, f"the run before the fault failed: {first.message}"
    b.completed_bag = Path(first.bag_paths[0])
    with open_run(b.completed_bag) as r:
        n_before = sum(c.msgcount for c in r.connections)
    cli = b.client("/recorder/set_parameters", SetParameters)
    req = SetParameters.Request(parameters=[Parameter(name="min_free_mb", value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE, double_value=0.0))])
    box: dict[str, float] = {}

    def fill_disk() -> None:  # once recording: the disk is "full" in about a second
        box["threshold"] = shutil.disk_usage(b.bags).free / 1e6 - 0.5  # recorder: ~0.5 MB/s
        req.parameters[0].value.double_value = box["threshold"]
        b.graph.call(cli, req)

    res = b.run(b.experiment("disk-full", kind="sweep", duration=12.0), fill_disk)
    threshold = box.get("threshold", float("nan"))
    ok, detail = expect_abort(res, "disk full", b)
    with open_run(b.completed_bag) as r:
        n_after = sum(c.msgcount for c in r.connections)
        complete = r.complete
    req.parameters[0].value.double_value = 50.0
    b.graph.call(cli, req)
    return (ok and n_after == n_before and complete,
            f"{detail}; earlier bag intact: {n_after}/{n_before} messages, complete={complete}"
            f" (threshold min_free_mb={threshold:.0f})")


def sc_recorder_sigkill(b: Bench) -> tuple[bool, str]:
    from superb_experiments.recording.reader import open_run

    from superb_msgs.srv import StartRecording

    cli = b.client("recorder/start", StartRecording)
    res = b.graph.call(cli, StartRecording.Request(campaign="faults", run_id="rec-kill",
                                                   metadata_yaml="scenario: recorder_sigkill"))
    if not res.success:
        return False, f"recorder/start: {res.message}"
    b.graph.spin_for(3.0)
    rec = b.procs["recorder"]
    rec.expected_exit = True  # the later scenarios' waits must not fail on it
    rec.send_signal(signal.SIGKILL)
    kill_ns = time.time_ns()
    rec.wait(10)
    bag = Path(res.bag_path)
    b.start_recorder()   # the graph goes on
    b.recorder_answers()
    try:
        reader = open_run(bag)
        how = "readable as left"
    except Exception as exc:
        out = b.graph.run("superb_experiments", "recover_bag", str(bag), timeout=60)
        if out.returncode != 0:
            return False, f"bag unreadable ({exc}) and recover_bag failed: {out.stderr[-300:]}"
        reader = open_run(bag)
        how = "readable after `recover_bag`"
    with reader:
        last = None
        count = 0
        for _t, msg in reader.read("/loadcell/blocks"):
            count += 1
            s = msg.header.stamp
            last = s.sec * 10**9 + s.nanosec + int(msg.sample_count / msg.sample_rate * 1e9)
    if last is None:
        return False, f"{how}, but no load-cell blocks in it"
    lag = (kill_ns - last) / 1e9
    return lag <= 1.0, f"{how}: {count} blocks, data up to {lag:.2f} s before the kill"


def sc_truncated_bag(b: Bench) -> tuple[bool, str]:
    src = b.completed_bag
    origin = "a recorded bag"
    if src is None:  # no run completed earlier: a synthetic bag written like the recorder's
        from superb_experiments.analysis.synthetic_bags import SyntheticRunSpec, write_run

        src = write_run(b.workdir / "synthetic", SyntheticRunSpec(run_id="complete",
                                                                   campaign="faults")).path
        origin = "a synthetic bag"
    else:  # the recorder merges a cleanly stopped run's segments in the background: copy the
        # run once that is over (a copy taken during the merge mixes the two layouts)
        from tests.harness.recorder_topics import merge_state

        b.graph.wait_until(lambda: merge_state(src) in ("done", "failed"), 60,
                           "the merge of the completed run")
    dst = b.bags / "faults" / "truncated"
    shutil.copytree(src, dst)
    segments = sorted(p for p in dst.iterdir() if p.suffix in (".mcap", ".db3"))
    biggest = max(segments, key=lambda p: p.stat().st_size)
    size = biggest.stat().st_size
    with open(biggest, "r+b") as f:
        f.truncate(size // 2)
    out = b.graph.run("superb_experiments", "analyze", str(dst), "--json", timeout=120)
    text = (out.stdout + out.stderr).lower()
    clear = any(w in text for w in ("truncat", "corrupt", "incomplete", "recover"))
    silent = out.returncode == 0 and not clear
    lines = out.stderr.strip().splitlines() or out.stdout.strip().splitlines() or [""]
    return (clear and not silent,
            f"{origin}: {biggest.name} cut to {size // 2}/{size} bytes; analyze exit "
            f"{out.returncode}: "
            + lines[-1][:200])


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


def _trapezoid(q0: float, goal: float, speed: float, accel: float, period: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """Rest at q0 to rest at goal: ramp at ``accel``, cruise at ``speed`` (times, positions)."""
    ramp = speed / accel
    cruise = abs(goal - q0) / speed - ramp
    t = np.arange(0.0, 2 * ramp + cruise + 1e-12, period)
    v = np.minimum.reduce([accel * t, np.full_like(t, speed), accel * (t[-1] - t)])
    s = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1])) * period))
    q = q0 + np.sign(goal - q0) * s
    q[-1] = goal
    return t, q


def sc_cancel_near_limit(b: Bench) -> tuple[bool, str]:
    """actuator_2 cruises at 1 rad/s towards the end of its range and is cancelled 0.1-0.2 rad
    before it, with ``cancel_deceleration`` 2 rad/s^2 (a 0.25 rad stop): the master plans a
    harder ramp (or quick-stops at once and says so); every setpoint sent stays in the range.

    The setpoints are read from a recording of the recorder (drive/setpoints, every SYNC):
    this process could not take 500 JointState messages a second itself (its own callbacks fell
    seconds behind). The cancel is sent on the action feedback (20 Hz) that says the profile has
    passed the point 0.2 rad before the end."""
    from builtin_interfaces.msg import Duration
    from rclpy.action import ActionClient
    from superb_drivers.drive.limits import model_axis_limits
    from superb_experiments.recording.reader import open_run
    from superb_kinematics.params import load_params
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from superb_msgs.action import RunProfile
    from superb_msgs.srv import DriveCommand, StartRecording, StopRecording

    speed, decel, trigger, period = 1.0, 2.0, 0.2, 1e-3
    g = b.graph
    _lim1, lim = model_axis_limits(load_params("superb"))  # drive_node's (range_margin 0)
    rec = b.trigger("recorder/start", StartRecording, StartRecording.Request(
        campaign="faults", run_id="cancel-near-limit", metadata_yaml="scenario: cancel"))
    if not rec.success:
        return False, f"recorder/start: {rec.message}"
    b.set_parameter("drive_node", "cancel_deceleration", decel)
    try:
        res = b.drive_command(DriveCommand.Request.ENABLE)
        if not res.success:
            return False, f"enable refused: {res.message}"
        q0 = next(a for a in b.fresh_drive_state().axes
                  if a.joint_name == "actuator_2").position_setpoint
        up = lim.position_max - q0 >= q0 - lim.position_min
        end = lim.position_max if up else lim.position_min
        goal = end - 0.005 if up else end + 0.005
        if abs(goal - q0) < trigger + 0.1:
            return False, f"actuator_2 at {q0:.3f} rad: too close to its range's end {end:.3f}"
        t, q = _trapezoid(q0, goal, speed, 1000.0, period)
        traj = JointTrajectory(joint_names=["actuator_2"])
        for ti, qi in zip(t, q, strict=True):
            sec = int(ti)
            stamp = Duration(sec=sec, nanosec=round((ti - sec) * 1e9))
            traj.points.append(JointTrajectoryPoint(positions=[float(qi)],
                                                    time_from_start=stamp))
        # the progress (samples sent / samples) past which the profile is `trigger` from the end
        cancel_at = float(np.argmax(np.abs(end - q) < trigger)) / q.size
        box: dict[str, Any] = {}

        def on_feedback(fb: Any) -> None:
            handle = box.get("handle")
            if handle is not None and "cancel" not in box and fb.feedback.progress >= cancel_at:
                box["cancel"] = handle.cancel_goal_async()

        client = ActionClient(g.node, RunProfile, "drive/run_profile")
        g.wait_for_action_server(client, timeout=20)
        handle = g.wait_future(client.send_goal_async(RunProfile.Goal(trajectory=traj),
                                                      feedback_callback=on_feedback), 20,
                               "profile goal")
        if not handle.accepted:
            return False, "profile goal rejected"
        box["handle"] = handle
        result = g.wait_future(handle.get_result_async(), 30, "profile result").result
        final = next(a for a in b.fresh_drive_state().axes if a.joint_name == "actuator_2")
    finally:
        b.set_parameter("drive_node", "cancel_deceleration", 200.0)
        b.drive_command(DriveCommand.Request.DISABLE)
        b.graph.spin_for(0.5)  # the last drive/setpoints burst (50 cycles) reaches the recorder
        stop = b.trigger("recorder/stop", StopRecording, StopRecording.Request(reason="completed"))
    with open_run(Path(stop.bag_path)) as reader:
        sent = [(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec,
                 m.position[list(m.name).index("actuator_2")])
                for _t, m in reader.read("/drive/setpoints") if "actuator_2" in m.name]
    stamps, qs = (np.array(c) for c in zip(*sent, strict=True)) if sent else (np.zeros(0),) * 2
    # velocity per SYNC cycle (the sim's SYNC period, from the setpoints' stamps)
    v = np.abs(np.diff(qs)) / np.maximum(np.diff(stamps), 1e-6)
    cruising = np.flatnonzero(v >= 0.99 * speed)
    if result.success or cruising.size == 0:
        return False, f"the cancel came too late: {result.message} ({qs.size} setpoints)"
    q_cancel = float(qs[cruising[-1] + 1])  # the last setpoint at cruise speed
    gentle_end = q_cancel + (1 if up else -1) * speed ** 2 / (2 * decel)
    past = (gentle_end - end) if up else (end - gentle_end)
    inside = bool(np.all((qs >= lim.position_min) & (qs <= lim.position_max)))
    final_in = lim.position_min <= final.position <= lim.position_max
    said = ("controlled stop done" in result.message or "quick stop" in result.message)
    furthest = abs(end - (qs.max() if up else qs.min()))
    return (inside and final_in and said and past > 0,
            f"{result.message}; cancelled {abs(end - q_cancel):.3f} rad before the end "
            f"({end:.3f} rad) at {speed} rad/s: at cancel_deceleration {decel} rad/s^2 the stop "
            f"would have ended {past:.3f} rad past it; {qs.size} setpoints recorded, all inside "
            f"the range: {inside}; the furthest {furthest:.4f} rad before the end; at rest "
            f"{abs(end - final.position):.4f} rad before it")


FIT = "Fit the mechanical lock on actuator_2"
REMOVE = "Remove the mechanical lock on actuator_2"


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


def sc_drive_power_cycle(b: Bench) -> tuple[bool, str]:
    """The managed drive_node recovers a drive power-cycled at rest (fault_scenarios_lifecycle)."""
    from fault_scenarios_lifecycle import sc_drive_power_cycle as scenario

    return scenario(b)


def sc_late_hardware(b: Bench) -> tuple[bool, str]:
    """The driver nodes started before their devices (fault_scenarios_lifecycle)."""
    from fault_scenarios_lifecycle import sc_late_hardware as scenario

    return scenario(b)


def sc_auto_confirm_on_real_bus(b: Bench) -> tuple[bool, str]:
    """Nothing but an operator confirms a lock on a real bus (fault_scenarios_locks)."""
    from fault_scenarios_locks import sc_auto_confirm_on_real_bus as scenario

    return scenario(b)


FUNCS: dict[str, Callable[[Bench], tuple[bool, str]]] = {
    "limit_violation": sc_limit_violation, "operator_abort": sc_operator_abort,
    "sample_gap": sc_sample_gap, "daq_disconnect": sc_daq_disconnect,
    "malformed_can_frames": sc_malformed_can_frames, "disk_full": sc_disk_full,
    "recorder_sigkill": sc_recorder_sigkill, "truncated_bag": sc_truncated_bag,
    "drive_reboot_mid_run": sc_drive_reboot_mid_run, "drive_node_sigkill": sc_drive_node_sigkill,
    "cancel_near_limit": sc_cancel_near_limit, "operator_lock_workflow": sc_operator_lock_workflow,
    "feedback_never_starts": sc_feedback_never_starts,
    "drive_power_cycle": sc_drive_power_cycle, "late_hardware": sc_late_hardware,
    "auto_confirm_on_real_bus": sc_auto_confirm_on_real_bus,
    **{name: (lambda b, name=name: _stop_scenario(b, name)) for name in STOP_SCENARIOS},
}


def _stop_scenario(b: Bench, name: str) -> tuple[bool, str]:
    """A scenario of fault_scenarios_stops.py."""
    from fault_scenarios_stops import run_stop_scenario

    return run_stop_scenario(b, name)


def run_alone(names: Sequence[str], argv: list[str] | None = None) -> int:
    """The scenarios ``names`` alone (those of them named in ``argv``, else all), through
    :func:`main`'s runner: the same options and output (the scenario modules' own mains)."""
    args = list(sys.argv[1:] if argv is None else argv)
    wanted = [a for a in args if a in names] or list(names)
    rest = [a for a in args if a not in names]
    return main([*rest, "--only", *wanted])


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--host-rig" in argv:
        return host_rig([sys.argv[0], *[a for a in argv if a != "--host-rig"]])
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--only", nargs="+", choices=SCENARIOS, help="run only these scenarios")
    ap.add_argument("--keep", action="store_true", help="keep the bags folder")
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args(argv)
    wanted = [s for s in SCENARIOS if not args.only or s in args.only]
    (ROOT / "log").mkdir(exist_ok=True)
    workdir = Path(tempfile.mkdtemp(prefix="superb_faults_", dir=ROOT / "log"))
    bench = Bench(workdir, args.verbose)
    results: list[dict[str, Any]] = []
    try:
        rig_needed = [s for s in wanted if s not in OWN_GRAPH]
        if rig_needed:
            bench.rig_graph("rig")
        for name in wanted:
            t0 = time.monotonic()
            bench.log(f"{name} ...")
            try:
                passed, detail = FUNCS[name](bench)
            except Exception as exc:
                passed, detail = False, f"{type(exc).__name__}: {exc}"
            bench.log(f"{name}: {'PASS' if passed else 'FAIL'} {detail}")
            results.append({"name": name, "passed": bool(passed), "detail": detail,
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


if __name__ == "__main__":
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    sys.exit(main())
