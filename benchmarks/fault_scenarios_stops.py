#!/usr/bin/env python3
"""Fault scenarios of the ways motion ends, for benchmarks/fault_injection.py (issue 21).

Every scenario runs on the rig's layout: drive_node with its cyclic process against
``sim_drives`` on the point-to-point link, the load cells from ``sim_daq``, the recorder and the
sequencer (one graph for all of them, opened again after a scenario that ends drive_node). Each
stops a profile at speed in its own way and then reads ``drive/setpoints`` from the run's bag:
every setpoint is checked against the actuator ranges, the velocity and the acceleration limits
(:func:`check_bag_setpoints`).

- ``safety_stop_at_speed``: actuator_2's mechanism jams at speed (``sim_drives --jam``): the
  following error trips the drive's own quick stop, the setpoints on the same ramp;
- ``abort_at_speed``: the operator cancels the experiment (the sequencer's cancel and stop);
- ``sigterm_mid_profile``: SIGTERM to drive_node: it stops the drives before it exits;
- ``deactivate_mid_profile``: the lifecycle transition deactivate;
- ``disable_at_speed``: DriveCommand DISABLE;
- ``cyclic_process_hang``: SIGSTOP of the cyclic process: the drives' heartbeat consumer stops
  them, drive_node reports the master lost, the sequencer aborts "drive master lost";
- ``cyclic_process_death``: SIGKILL of the cyclic process: the same, from the process' end;
- ``recovery_with_lock_fitted``: actuator_2 locked (confirmed), drive_node recovered by its
  lifecycle transitions: the new master still holds it locked, ENABLE leaves it disabled and it
  does not move.

The timeouts are those of the other bridge scenarios (``tests.harness.sim_graph.SIM_SLACK``: the
simulation's overrides): the cycle's watchdogs are the real rig's (lock-stepped with the
simulated drives), the SYNC the rig's 1 kHz.

Run alone: ``source scripts/env.sh && python benchmarks/fault_scenarios_stops.py [--json]
[NAME ...]``.
"""

from __future__ import annotations

import math
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "benchmarks")]

from fault_bench import Bench, ScenarioFunc, expect_abort, register, run  # noqa: E402

from tests.harness.lifecycle import state, transition  # noqa: E402
from tests.harness.sim_drives import (  # noqa: E402
    cyclic_processes,
    drive_bus_params,
    sim_drives_args,
)
from tests.harness.sim_graph import SEQ_SLACK, SIM_SLACK  # noqa: E402

AT_SPEED = 1.0  # rad/s: a joint speed past this, then falling, is "the peak"
JAM_SPEED = 1.5  # rad/s on the way up at which a fault mid-profile is injected
OPERATOR = "fault_injection"  # who confirms the locks of recovery_with_lock_fitted


def stops_graph(b: Bench, name: str = "stops") -> None:
    """The rig's layout (module docstring) on a private domain."""
    from tests.harness.ros_graph import resolve_executable

    b.open_graph(name)
    sock = str(b.workdir / f"{name}.sock")
    b.start_cmd("sim_drives", [str(resolve_executable("superb_drivers", "sim_drives")),
                               *sim_drives_args(sock, "--jam", "actuator_2")])
    b.graph.wait_until(lambda: Path(sock).exists(), 30, "the sim_drives socket")
    b.drive_args = [*drive_bus_params(sock), *SIM_SLACK]  # type: ignore[attr-defined]
    b.start("drive_node", "superb_drivers", "drive_node", ros_args=b.drive_args)  # type: ignore[attr-defined]
    b.start("sim_daq", "superb_drivers", "sim_daq", "--no-drive-state")
    b.start_recorder()
    b.start("sequencer", "superb_experiments", "sequencer",
            ros_args=["-p", "auto_confirm_locks:=true", "-p", f"bags_root:={b.bags}",
                      *SEQ_SLACK])
    b.setup_clients()
    _watch_speed(b)
    b.stops_graph = b.graph


def _watch_speed(b: Bench) -> None:
    """b.speed: the fastest joint speed of the newest joint_states (250 Hz, one message per
    sample); b.top: the fastest since :func:`_arm_peak`."""
    from sensor_msgs.msg import JointState

    b.speed = 0.0  # type: ignore[attr-defined]
    b.top = 0.0  # type: ignore[attr-defined]

    b.armed_at = 0.0  # type: ignore[attr-defined]

    def on_js(msg: Any) -> None:
        st = msg.header.stamp
        if st.sec + st.nanosec * 1e-9 < b.armed_at:  # type: ignore[attr-defined]
            return  # (queued before the trigger was armed)
        v = max((abs(x) for x in msg.velocity), default=0.0)
        b.speed = v  # type: ignore[attr-defined]
        b.top = max(b.top, v)  # type: ignore[attr-defined]

    b.graph.node.create_subscription(JointState, "joint_states", on_js, 1000)


def _arm_peak(b: Bench) -> Callable[[], bool]:
    """True once the joint speed passed AT_SPEED and fell 2 % below its top: just past the
    peak of the profile."""
    b.top = 0.0  # type: ignore[attr-defined]
    b.armed_at = time.time()  # type: ignore[attr-defined]
    return lambda: (b.top > AT_SPEED  # type: ignore[attr-defined]
                    and b.speed < 0.98 * b.top)  # type: ignore[attr-defined]


def _at_peak(b: Bench, action: Callable[[], None], rising: float | None = JAM_SPEED
             ) -> Callable[[], None]:
    """A ``during`` for :meth:`Bench.run` (called once the sequencer runs the profile): wait
    for the peak velocity (with ``rising``: for the speed to pass ``rising`` rad/s on its way
    up; the default: the injection then lands near the peak, after the latency of joint_states
    and of the injection itself), then ``action``."""
    def during() -> None:
        peaked = _arm_peak(b)
        if rising is not None:
            peaked = lambda: b.top > rising  # type: ignore[attr-defined]  # noqa: E731
        b.graph.wait_until(peaked, 30, "the profile's peak velocity")
        b.speed_at_fault = b.speed  # type: ignore[attr-defined]
        action()
    return during


def check_bag_setpoints(bag: str | Path, margin: float = 0.0, acceleration: float = 3000.0,
                        ends_at_rest: bool = False) -> tuple[bool, str]:
    """Every drive/setpoints sample of the run's bag within the actuator ranges (the model's,
    shrunk by ``margin``), the velocity and the acceleration limits; checked per stretch of
    consecutive SYNC cycles (between them the axes were disabled: none was sent). With
    ``ends_at_rest``: the last setpoints recorded are at rest too (the end of the stop is in
    the bag)."""
    from superb_drivers.drive.limits import model_axis_limits, setpoint_violation
    from superb_experiments.analysis.bagsource import open_run
    from superb_kinematics.params import load_params

    lims = model_axis_limits(load_params("superb"), acceleration=acceleration, margin=margin)
    src = open_run(bag)
    rows: list[tuple[float, list[float]]] = []
    for _rel, _t, msg in src.messages(["drive/setpoints"]):
        st = msg.header.stamp
        rows.append((st.sec + st.nanosec * 1e-9, list(msg.position)))
    if len(rows) < 10:
        return False, f"{len(rows)} setpoints in the bag"
    t = np.array([r[0] for r in rows])
    q = np.array([r[1] for r in rows])
    dt = np.diff(t)
    period = float(np.median(dt))
    breaks = np.flatnonzero(dt > 1.5 * period) + 1
    worst_v = worst_a = 0.0
    for seg_t, seg in zip(np.split(t, breaks), np.split(q, breaks), strict=True):
        if seg_t.size < 3:
            continue
        for j, lim in enumerate(lims):
            why = setpoint_violation(f"actuator_{j + 1}", lim, seg[:, j], period)
            if why is not None:
                return False, f"{why} ({len(rows)} setpoints, period {period * 1e3:.1f} ms)"
            v = np.diff(seg[:, j]) / period
            worst_v = max(worst_v, float(np.max(np.abs(v))))
            if v.size > 1:
                worst_a = max(worst_a, float(np.max(np.abs(np.diff(v)))) / period)
    last_v = float(np.max(np.abs(q[-1] - q[-2]))) / period
    if ends_at_rest and last_v > 1e-6:
        return False, (f"the bag's last setpoints move at {last_v:.3f} rad/s: the end of the "
                       "stop is missing")
    return True, (f"{len(rows)} setpoints within the limits (max {worst_v:.2f} rad/s, "
                  f"{worst_a:.0f} rad/s^2), the last at {last_v:.1e} rad/s")


def _stopped(b: Bench, res: Any, needle: str) -> tuple[bool, str]:
    """The run aborted with ``needle``, its bag's setpoints within the limits, at rest after."""
    ok, detail = expect_abort(res, needle, b)
    speed = getattr(b, "speed_at_fault", float("nan"))
    detail = f"fault at {speed:.2f} rad/s; {detail}"
    if not res.bag_paths:
        return False, detail
    ok_sp, sp = check_bag_setpoints(res.bag_paths[-1], ends_at_rest=True)
    return ok and ok_sp, f"{detail}; {sp}"


def _sweep(b: Bench, run_id: str) -> Any:
    """A 4 s chirp of actuator_2, 0.03 rad at 5 to 10 Hz (1 to 1.9 rad/s, up to 120 rad/s^2):
    motion at speed long enough for a service call to land in it."""
    from dataclasses import replace

    return replace(b.experiment(run_id, kind="sweep", dof=2, duration=4.0), chirp_f0=5.0,
                   chirp_f1=10.0, chirp_amplitude=0.03)


def _profile(b: Bench, run_id: str) -> Any:
    """The thesis' DoF 2 profile at 1.6 G (peak about 3.5 rad/s, 0.25 s)."""
    return b.experiment(run_id, dof=2, g=1.6)


# --- the scenarios -------------------------------------------------------------------------------
def stop_scenario(*, shared: bool = True, ends_drive_node: bool = False
                  ) -> Callable[[ScenarioFunc], ScenarioFunc]:
    """Decorator: register ``sc_<name>`` as the fault scenario ``<name>`` (a graph of its own
    for the harness), run on the stop scenarios' graph (:func:`stops_graph`, opened unless it is
    the bench's graph now and still has its drive_node); ``shared=False``: the scenario opens
    its own; ``ends_drive_node``: the graph is not shared after it."""

    def add(func: ScenarioFunc) -> ScenarioFunc:
        def on_stops_graph(b: Bench) -> tuple[bool, str]:
            if shared and (b.graph is None or b.stops_graph is not b.graph):
                stops_graph(b)
            try:
                return func(b)
            finally:
                if ends_drive_node or not shared:
                    b.stops_graph = None

        on_stops_graph.__doc__ = func.__doc__
        register(func.__name__.removeprefix("sc_"), on_stops_graph, own_graph=True)
        return func

    return add


@stop_scenario()
def sc_safety_stop_at_speed(b: Bench) -> tuple[bool, str]:
    """actuator_2's mechanism jams at peak velocity (sim_drives --jam): the following error
    trips the master's stop, the drive's own quick stop with the setpoints on its ramp."""
    drives = b.procs["sim_drives"]
    try:
        # jammed on the way up: the following error reaches its limit while the setpoints run
        # on at about the peak velocity
        res = b.run(_profile(b, "stop-fe-trip"), _at_peak(
            b, lambda: drives.popen.send_signal(signal.SIGRTMIN), rising=JAM_SPEED))
    finally:
        drives.popen.send_signal(signal.SIGRTMIN + 1)
    ok, detail = _stopped(b, res, "following error")
    quick = "drive quick stop" in res.message
    b.drive_command(4)  # FAULT_RESET: the next scenario enables again
    return ok and quick, detail + ("" if quick else "; not the drive's own quick stop")


@stop_scenario()
def sc_abort_at_speed(b: Bench) -> tuple[bool, str]:
    res = b.run(_profile(b, "stop-abort"),
                _at_peak(b, lambda: b.handle.cancel_goal_async()))  # noqa: PLW0108 (set by run)
    return _stopped(b, res, "cancel")


@stop_scenario()
def sc_disable_at_speed(b: Bench) -> tuple[bool, str]:
    box: dict[str, Any] = {}

    def disable() -> None:
        box["reply"] = b.drive_command(2)

    res = b.run(_sweep(b, "stop-disable"), _at_peak(b, disable))
    ok, detail = _stopped(b, res, "DISABLE")
    reply = box.get("reply")
    said = reply is not None and reply.success and "planned ramp" in reply.message
    return ok and said, f"{detail}; DISABLE said: {getattr(reply, 'message', None)!r}"


@stop_scenario()
def sc_deactivate_mid_profile(b: Bench) -> tuple[bool, str]:
    def deactivate() -> None:
        transition(b.graph, "drive_node", "deactivate", timeout=20)

    res = b.run(_sweep(b, "stop-deactivate"), _at_peak(b, deactivate))
    ok, detail = _stopped(b, res, "drive_node")
    transition(b.graph, "drive_node", "activate", timeout=20)
    return ok, detail


@stop_scenario()
def sc_recovery_with_lock_fitted(b: Bench) -> tuple[bool, str]:
    from superb_msgs.srv import SetAxisLock

    free = b.trigger("drive/set_lock", SetAxisLock,  # (an aborted run may have left it on)
                     SetAxisLock.Request(joint_name="actuator_1", lock=False, confirmed=True,
                                         confirmed_by=OPERATOR))
    if not free.success:
        return False, f"unlocking actuator_1 refused: {free.message}"
    lock = b.trigger("drive/set_lock", SetAxisLock,
                     SetAxisLock.Request(joint_name="actuator_2", lock=True, confirmed=True,
                                         confirmed_by=OPERATOR))
    if not lock.success:
        return False, f"lock refused: {lock.message}"
    for label in ("deactivate", "cleanup", "configure", "activate"):
        transition(b.graph, "drive_node", label, timeout=30)
    now = state(b.graph, "drive_node", timeout=10)
    if now != "active":
        return False, f"drive_node {now} after the recovery"
    axis2 = next(a for a in b.fresh_drive_state().axes if a.joint_name == "actuator_2")
    if not axis2.locked:
        return False, "the new master forgot the lock on actuator_2"
    from tests.harness.ros_graph import WaitTimeout

    try:  # (judged by drive/state below: a lost answer of the service does not decide it)
        said = b.drive_command(1).message
    except WaitTimeout:
        said = "no answer"
    b.graph.wait_until(lambda: any(a.enabled for a in b.drive[-1].axes), 10,
                       "an axis enabled")
    snap = b.fresh_drive_state()
    axes = {a.joint_name: a for a in snap.axes}
    ok_rest, rest = b.still_at_rest(0.5)
    ok = (axes["actuator_1"].enabled and axes["actuator_2"].locked
          and not axes["actuator_2"].enabled and ok_rest)
    b.drive_command(2)
    unlock = b.trigger("drive/set_lock", SetAxisLock,
                       SetAxisLock.Request(joint_name="actuator_2", lock=False, confirmed=True,
                                           confirmed_by=OPERATOR))
    return ok and unlock.success, (
        f"after the recovery actuator_2 locked={axes['actuator_2'].locked} "
        f"enabled={axes['actuator_2'].enabled}, actuator_1 enabled="
        f"{axes['actuator_1'].enabled}; ENABLE: {said}; {rest}")


@stop_scenario(ends_drive_node=True)
def sc_sigterm_mid_profile(b: Bench) -> tuple[bool, str]:
    b.procs["drive_node"].expected_exit = True  # it exits on its SIGTERM
    res = b.run(_profile(b, "stop-sigterm"), _at_peak(
        b, lambda: b.procs["drive_node"].send_signal(signal.SIGTERM)))
    ok, detail = _stopped(b, res, "drive_node lost")
    log = b.procs["drive_node"].log_text()
    said = "stop (deactivate)" in log or "drive_node deactivated" in log
    return ok and said, detail + ("" if said else "; drive_node's log shows no stop")


def _cyclic_fault(b: Bench, sig: int, needle: str) -> tuple[bool, str]:
    stops_graph(b, f"cyclic_{int(sig)}")
    procs = cyclic_processes(b.procs["drive_node"].popen.pid)  # (found before the motion)

    def hit() -> None:
        for p in procs:
            p.send_signal(sig)

    try:
        # on the way up: the profile is still under way when drive_node notices
        res = b.run(_profile(b, f"stop-cyclic-{int(sig)}"), _at_peak(b, hit, rising=JAM_SPEED))
        ok, detail = expect_abort(res, "drive master lost", b)
        reason = res.message.split(" (")[0]
        if "drive master lost" not in reason:
            ok, detail = False, f"the run's reason does not name the lost master: {detail}"
        detail = f"fault at {getattr(b, 'speed_at_fault', math.nan):.2f} rad/s; {detail}"
        lost_said = needle in b.procs["drive_node"].log_text()

        def consumer_fired() -> bool:
            return "heartbeat of node 127 lost" in b.procs["sim_drives"].log_text()

        b.graph.wait_until(consumer_fired, 10, "the drives' heartbeat consumer")
        consumer = consumer_fired()
        ok_sp, sp = check_bag_setpoints(res.bag_paths[-1]) if res.bag_paths else (False, "")
        return (ok and bool(procs) and consumer and lost_said and ok_sp,
                f"{detail}; drives' heartbeat consumer fired: {consumer}; drive_node said "
                f"{needle!r}: {lost_said}; {sp}")
    finally:
        for p in procs:
            if p.is_running():
                p.send_signal(signal.SIGKILL)


@stop_scenario(shared=False)
def sc_cyclic_process_hang(b: Bench) -> tuple[bool, str]:
    return _cyclic_fault(b, signal.SIGSTOP, "(hung)")


@stop_scenario(shared=False)
def sc_cyclic_process_death(b: Bench) -> tuple[bool, str]:
    return _cyclic_fault(b, signal.SIGKILL, "cyclic process ended")


if __name__ == "__main__":
    sys.exit(run(description=__doc__.splitlines()[0]))
