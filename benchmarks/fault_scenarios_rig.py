#!/usr/bin/env python3
"""Fault scenarios on the shared rig graph (fault_rig_host.py), for fault_injection.py.

Each injects one fault into the running simulated rig (sim_rig with its fault services, the
kinematics node, the recorder, the sequencer) and checks the outcome: limit_violation,
operator_abort, sample_gap, daq_disconnect, malformed_can_frames, disk_full, recorder_sigkill,
truncated_bag, cancel_near_limit, and drive_reboot_mid_run, which leaves drive 2 rebooted and
runs after the others (docs/experiments.md). disk_full uses the recorder's free-space threshold
(``min_free_mb`` raised to just below the free space): no small file system can be mounted here.

Run alone: ``source scripts/env.sh && python benchmarks/fault_scenarios_rig.py [--json]
[NAME ...]``.
"""

from __future__ import annotations

import shutil
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "benchmarks")]

from fault_bench import Bench, expect_abort, run, scenario  # noqa: E402  (after sys.path)


@scenario()
def sc_limit_violation(b: Bench) -> tuple[bool, str]:
    before = b.drive[-1]
    res = b.run(b.experiment("limit", dof=1, g=40.0))
    ok_rest, rest = b.still_at_rest()
    moved = max(abs(a.position - c.position) for a, c in zip(before.axes, b.drive[-1].axes,
                                                               strict=True))
    ok = (not res.success and res.message.startswith("refused") and not res.bag_paths
          and ok_rest and moved < 1e-4)
    return ok, f"{res.message}; no bag: {not res.bag_paths}; rig {rest}, {moved:.1e} rad since"


@scenario()
def sc_operator_abort(b: Bench) -> tuple[bool, str]:
    res = b.run(b.experiment("abort", kind="sweep"), lambda: (b.graph.spin_for(0.5),
                                                             b.handle.cancel_goal_async()))
    ok, detail = expect_abort(res, "cancelled", b)
    ok_rest, rest = b.still_at_rest()
    reason = b.run_yaml(res.bag_paths[0]).get("stop_reason") if res.bag_paths else None
    return ok and ok_rest and reason == "aborted: cancelled", f"{detail}; after: {rest}"


@scenario()
def sc_sample_gap(b: Bench) -> tuple[bool, str]:
    from std_srvs.srv import Trigger

    res = b.run(b.experiment("gap", kind="sweep"),
                lambda: (b.graph.spin_for(0.5), b.trigger("fault/daq_gap", Trigger,
                                                          Trigger.Request())))
    ok, detail = expect_abort(res, "load-cell gap", b)
    return ok, detail


@scenario()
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


@scenario()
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


@scenario()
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


@scenario()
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


@scenario()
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


@scenario()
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
    from tests.harness.parameters import get_parameter

    speed, decel, trigger, period = 1.0, 2.0, 0.2, 1e-3
    g = b.graph
    # drive_node's ranges: the model's, less its range_margin (the rig's file: 0.02 rad)
    margin = float(get_parameter(g, "drive_node", "range_margin"))
    _lim1, lim = model_axis_limits(load_params("superb"), margin=margin)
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


@scenario(last=True)  # drive 2 rebooted: drive_node must restart
def sc_drive_reboot_mid_run(b: Bench) -> tuple[bool, str]:
    """Drive 2 reboots during a profile (boot-up on the bus): the master faults the axis, stops
    the run with "drive rebooted", the bag is closed as aborted."""
    from std_srvs.srv import Trigger

    res = b.run(b.experiment("reboot", dof=2), lambda: (
        b.graph.spin_for(0.05), b.trigger("fault/drive_reboot", Trigger, Trigger.Request())))
    ok, detail = expect_abort(res, "drive rebooted", b)
    axis = b.drive[-1].axes[1]
    return ok and axis.fault, f"{detail}; actuator_2 fault {axis.fault} ({axis.state})"


if __name__ == "__main__":
    sys.exit(run(description=__doc__.splitlines()[0]))
