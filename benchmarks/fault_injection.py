#!/usr/bin/env python3
"""Fault injection on the simulated rig: each scenario injects one fault and checks the outcome.

    source scripts/env.sh && python benchmarks/fault_injection.py [--json] [--only NAME ...]

Prints {"scenarios": [{"name", "passed", "detail"}]} with --json. Scenarios (docs/experiments.md):
recorder_sigkill, drive_node_sigkill, daq_disconnect, sample_gap, malformed_can_frames,
disk_full, limit_violation, operator_abort, truncated_bag.

The rig is sim_rig's own composition (``superb_drivers.sim_rig.build_sim_rig``) hosted by this
script in a child process (``--host-rig``), which adds fault services on top of it:
``fault/daq_gap`` and ``fault/daq_malformed`` (std_srvs/Trigger), ``fault/daq_connected``
(std_srvs/SetBool) on the simulated DAQ, and ``fault/can_malformed`` (Trigger: bad frames on the
drives' virtual CAN bus). drive_node_sigkill runs drive_node in its own process against
``sim_drives`` (UNIX-socket CAN bridge) with ``sim_daq`` load cells, so drive_node can be killed
alone. disk_full uses the recorder's free-space threshold (``min_free_mb`` raised to just below
the free space): no small file system can be mounted here.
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
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.harness.sim_graph import SEQ_SLACK, SIM_SLACK  # noqa: E402  (after sys.path)

SCENARIOS = ("limit_violation", "operator_abort", "sample_gap", "daq_disconnect",
             "malformed_can_frames", "disk_full", "recorder_sigkill", "truncated_bag",
             # leaves drive 2 rebooted (drive_node must restart): the last one on this graph
             "drive_reboot_mid_run",
             "drive_node_sigkill")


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

    def start(self, label: str, pkg: str, exe: str, *args: str, ros_args: list[str] | None = None
              ) -> Any:
        proc = self.graph.start(pkg, exe, *args, ros_args=ros_args, name=label)
        self.procs[label] = proc
        return proc

    def rig_graph(self, name: str, recorder_params: list[str] | None = None) -> None:
        self.open_graph(name)
        self.start_cmd("rig", [sys.executable, str(Path(__file__).resolve()), "--host-rig",
                               "--ros-args", *SIM_SLACK])
        self.start("kinematics", "superb_kinematics", "kinematics_node")
        self.start_recorder(recorder_params)
        self.start("sequencer", "superb_experiments", "sequencer",
                   ros_args=["-p", "auto_confirm_locks:=true", "-p", f"bags_root:={self.bags}",
                             *SEQ_SLACK])
        self.setup_clients()

    def start_recorder(self, params: list[str] | None = None) -> None:
        self.start("recorder", "superb_experiments", "recorder",
                   ros_args=["-p", f"bags_root:={self.bags}", "-p", "min_free_mb:=50.0",
                             *(params or [])])

    def setup_clients(self) -> None:
        from rclpy.action import ActionClient

        from superb_msgs.action import RunExperiment
        from superb_msgs.msg import DriveState, LoadCellBlock

        node = self.graph.node
        self.client = ActionClient(node, RunExperiment, "experiment/run")
        self.drive: list[Any] = []
        self.drive_count = 0
        self.blocks = 0
        node.create_subscription(DriveState, "drive/state", self._on_drive, 10)

        def on_block(_m: Any) -> None:
            self.blocks += 1

        node.create_subscription(LoadCellBlock, "loadcell/blocks", on_block, 100)
        self.graph.wait_for_action_server(self.client, timeout=60)
        self.graph.wait_until(lambda: len(self.drive) > 2 and self.blocks > 10, 60,
                              "drive/state and load-cell blocks")

    def _on_drive(self, msg: Any) -> None:
        self.drive.append(msg)
        self.drive_count += 1
        del self.drive[:-50]

    def trigger(self, name: str, srv_type: Any, req: Any) -> Any:
        cli = self.graph.node.create_client(srv_type, name)
        return self.graph.call(cli, req, timeout=20)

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
        fut = self.client.send_goal_async(RunExperiment.Goal(spec=spec_msg(exp)),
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
    cli = b.graph.node.create_client(SetParameters, "/recorder/set_parameters")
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

    cli = b.graph.node.create_client(StartRecording, "recorder/start")
    res = b.graph.call(cli, StartRecording.Request(campaign="faults", run_id="rec-kill",
                                                   metadata_yaml="scenario: recorder_sigkill"))
    if not res.success:
        return False, f"recorder/start: {res.message}"
    b.graph.spin_for(3.0)
    rec = b.procs["recorder"]
    rec.send_signal(signal.SIGKILL)
    kill_ns = time.time_ns()
    rec.wait(10)
    bag = Path(res.bag_path)
    b.start_recorder()   # the graph goes on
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
                               "--socket", sock])
    b.graph.wait_until(lambda: Path(sock).exists(), 30, "the sim_drives socket")
    drive_args = ["-p", "interface:=unix", "-p", f"channel:={sock}", *SIM_SLACK]
    b.start("drive_node", "superb_drivers", "drive_node", ros_args=drive_args)
    # the real drive_node publishes drive/state here: sim_daq must not stand in for it
    b.start("sim_daq", "superb_drivers", "sim_daq", "--no-drive-state")
    b.start_recorder()
    b.start("sequencer", "superb_experiments", "sequencer",
            ros_args=["-p", "auto_confirm_locks:=true", "-p", f"bags_root:={b.bags}",
                      *SEQ_SLACK])
    b.setup_clients()
    b.graph._expect_exit = True
    q_start = None

    def kill() -> None:
        nonlocal q_start
        b.graph.spin_for(0.5)
        q_start = [a.position for a in b.drive[-1].axes]
        b.procs["drive_node"].send_signal(signal.SIGKILL)

    res = b.run(b.experiment("drive-kill", kind="sweep", duration=6.0), kill)
    ok, detail = expect_abort(res, "drive_node lost", b)
    # a new drive_node on the same drives: they stopped (heartbeat lost) and stay still
    b.drive.clear()
    b.start("drive_node2", "superb_drivers", "drive_node", ros_args=drive_args)
    b.graph.wait_until(lambda: len(b.drive) > 3, 60, "drive/state from the new drive_node")
    ok_rest, rest = b.still_at_rest(1.0)
    states = ", ".join(f"{a.joint_name} {a.state}" for a in b.drive[-1].axes)
    return ok and ok_rest, f"{detail}; drives after the kill: {rest} ({states})"


FUNCS: dict[str, Callable[[Bench], tuple[bool, str]]] = {
    "limit_violation": sc_limit_violation, "operator_abort": sc_operator_abort,
    "sample_gap": sc_sample_gap, "daq_disconnect": sc_daq_disconnect,
    "malformed_can_frames": sc_malformed_can_frames, "disk_full": sc_disk_full,
    "recorder_sigkill": sc_recorder_sigkill, "truncated_bag": sc_truncated_bag,
    "drive_reboot_mid_run": sc_drive_reboot_mid_run, "drive_node_sigkill": sc_drive_node_sigkill,
}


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
    workdir = Path(tempfile.mkdtemp(prefix="superb_faults_"))
    bench = Bench(workdir, args.verbose)
    results: list[dict[str, Any]] = []
    try:
        rig_needed = [s for s in wanted if s != "drive_node_sigkill"]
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
