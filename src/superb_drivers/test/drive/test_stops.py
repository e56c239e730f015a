"""The master's one stop (superb_drivers.drive.stops): every cause, planned in the SYNC cycle.

The unit tests run the :class:`StopController` on a bare :class:`MasterState` and answer its
controlwords as a CiA 402 drive's statusword would (the protocol itself is exercised against the
simulated drives in the rig tests below). The rig tests run the whole master against the
simulated drives on the virtual bus and check every setpoint it sent during the stop against the
position, velocity and acceleration limits.
"""

from __future__ import annotations

import numpy as np
import pytest
from superb_drivers.drive import cia402 as c
from superb_drivers.drive.cia402 import State
from superb_drivers.drive.config import MasterConfig
from superb_drivers.drive.limits import AxisLimits, setpoint_violation
from superb_drivers.drive.state import MasterState
from superb_drivers.drive.stops import REACTIONS, REST_SAMPLES, StopCause, StopController

T = 1e-3
LIM = AxisLimits(-1.0, 1.0, 30.0, 3000.0, 100.0)
CFG = MasterConfig(joint_names=("a1", "a2"), node_ids=(1, 2),
                   limits={"a1": LIM, "a2": LIM}, sync_period=T,
                   cancel_deceleration=200.0, quick_stop_deceleration=1000.0)


def _moving(q: float = 0.0, v: float = 5.0, cfg: MasterConfig = CFG
            ) -> tuple[MasterState, StopController, list[str]]:
    """Axis a1 enabled at ``q`` rad moving at ``v`` rad/s (its last two setpoints), a2 locked."""
    state = MasterState(cfg)
    events: list[str] = []
    stops = StopController(cfg, state, events.append)
    a1, a2 = state.axes
    a1.state, a1.position, a1.position_setpoint, a1.velocity = (State.OPERATION_ENABLED, q, q,
                                                                v)
    a2.locked = True
    state.armed = True
    stops.sent[0] = (q - v * T, q)
    return state, stops, events


def _run(state: MasterState, stops: StopController, cycles: int = 5000
         ) -> tuple[list[float], list[int]]:
    """Cycle until the stop ends, the axis following its setpoints one cycle late as a CSP
    drive does and its statusword answering the controlwords. Returns the setpoints of a1 and
    the controlwords sent to it."""
    axis = state.axes[0]
    setpoints: list[float] = []
    words: list[int] = []
    now = 0.0
    for _ in range(cycles):
        stop = state.stop
        if stop is None:
            break
        before = axis.position_setpoint
        sent = stops.advance(now)
        for k, word in sent:
            assert k == 0
            words.append(word)
            if word == c.CMD_QUICK_STOP and axis.state == State.OPERATION_ENABLED:
                axis.state = State.QUICK_STOP_ACTIVE
            elif word == c.CMD_DISABLE_VOLTAGE:
                axis.state = State.SWITCH_ON_DISABLED
        q = axis.position_setpoint
        setpoints.append(q)
        s = stops.sent[0]
        stops.sent[0] = (s[1], q) if s is not None else (q, q)
        axis.velocity = (before - axis.position) / T  # the position reached: the last setpoint
        axis.position = before
        axis.feedback_sync += 1  # a fresh TPDO1 every cycle
        now += T
    else:
        pytest.fail("the stop did not end")
    return setpoints, words


def _within_limits(setpoints: list[float], start: tuple[float, float]) -> None:
    why = setpoint_violation("a1", LIM, np.array(setpoints), T, start)
    assert why is None, why


@pytest.mark.parametrize("cause", list(StopCause))
def test_every_cause_stops_on_its_ramp_inside_the_limits(cause: StopCause) -> None:
    state, stops, _events = _moving()
    start = stops.sent[0]
    assert start is not None
    stop = stops.begin(cause, "test")
    assert stop is not None and state.stop is stop
    reaction = REACTIONS[cause]
    (a,) = stop.axes  # the locked axis is not part of it
    assert a.deceleration == (1000.0 if reaction.quick_ramp else 200.0)
    assert a.drive_quick_stop == reaction.drive_quick_stop and not a.follow_position
    assert state.armed == (not reaction.disarm)
    setpoints, words = _run(state, stops)
    _within_limits(setpoints, start)
    v = np.diff(setpoints) / T
    assert abs(v[-1]) < 1e-9 and np.all(np.abs(v) <= 5.0 + 1e-9)  # it decelerated to rest
    assert stop.done.is_set() and state.stop is None
    expect = ([c.CMD_QUICK_STOP] if reaction.drive_quick_stop else []) + (
        [c.CMD_DISABLE_VOLTAGE] if reaction.disable else [])
    assert list(dict.fromkeys(words)) == expect
    enabled = state.axes[0].state == State.OPERATION_ENABLED
    assert enabled == (not reaction.disable)
    assert "held at rest" in stop.outcome or "disabled at rest" in stop.outcome
    # the axis stood still for REST_SAMPLES fresh samples before the stop ended
    assert len(setpoints) >= a.plan.size + REST_SAMPLES


def test_a_stop_ends_the_running_profile_and_says_how() -> None:
    from superb_drivers.drive.limits import SampledTrajectory
    from superb_drivers.drive.profile import ProfileRun

    state, stops, _events = _moving()
    traj = SampledTrajectory(("a1",), T, np.zeros((3, 1)), np.zeros((3, 1)))
    state.run = run = ProfileRun(traj, (0,))
    stops.begin(StopCause.DRIVE_REACTION, "following error +0.0600 rad on a1")
    assert not run.done.is_set()  # the run ends with the stop, not before
    _run(state, stops)
    assert run.done.is_set() and not run.success
    assert run.message.startswith("aborted: following error +0.0600 rad on a1 (a1: drive quick "
                                  "stop (the fault needs the drive's own reaction)")
    assert "disabled at rest" in run.message


def test_no_ramp_in_range_is_the_drives_quick_stop_with_setpoints_kept_in_range() -> None:
    # 0.004 rad before the end at 5 rad/s: even 1000 rad/s^2 needs 0.0125 rad
    state, stops, events = _moving(q=LIM.position_max - 0.004)
    stop = stops.begin(StopCause.CANCEL, "profile cancelled")
    assert stop is not None
    (a,) = stop.axes
    assert a.follow_position and a.drive_quick_stop
    assert stop.reaction.disable and not state.armed  # it ends disabled, the master disarmed
    assert "no controlled stop of a1" in stop.how and "drive quick stop" in stop.how
    assert events and "no controlled stop of a1" in events[0]
    assert "no controlled stop of a1" in state.safety_message
    axis = state.axes[0]
    setpoints: list[float] = []
    for i in range(400):  # the drive ramps down on its own past the end of the range
        words = stops.advance(i * T)
        if any(w == c.CMD_QUICK_STOP for _k, w in words):
            axis.state = State.QUICK_STOP_ACTIVE
        if any(w == c.CMD_DISABLE_VOLTAGE for _k, w in words):
            axis.state = State.SWITCH_ON_DISABLED
        v = max(0.0, 5.0 - 1000.0 * i * T)
        axis.position += v * T
        axis.velocity = v
        axis.feedback_sync += 1
        setpoints.append(axis.position_setpoint)
        if state.stop is None:
            break
    assert state.stop is None and axis.state == State.SWITCH_ON_DISABLED
    assert max(setpoints) <= LIM.position_max  # the position itself went past it


def test_a_harder_cause_joins_and_replans_from_the_last_setpoints() -> None:
    state, stops, _events = _moving()
    start = stops.sent[0]
    assert start is not None
    stop = stops.begin(StopCause.CANCEL, "profile cancelled")
    assert stop is not None
    setpoints = []
    for i in range(5):  # five cycles of the gentle ramp
        stops.advance(i * T)
        q = state.axes[0].position_setpoint
        s = stops.sent[0]
        assert s is not None
        stops.sent[0] = (s[1], q)
        setpoints.append(q)
    joined = stops.begin(StopCause.DRIVE_REACTION, "no feedback (TPDO) from a1 for 0.060 s")
    assert joined is stop and stop.causes == [StopCause.CANCEL, StopCause.DRIVE_REACTION]
    assert stop.axes[0].drive_quick_stop and stop.axes[0].deceleration == 1000.0
    assert stop.reaction.disable and not state.armed
    more, words = _run(state, stops)
    _within_limits(setpoints + more, start)
    assert words[0] == c.CMD_QUICK_STOP and words[-1] == c.CMD_DISABLE_VOLTAGE


def test_an_axis_that_lags_its_setpoints_is_held_until_it_is_at_rest() -> None:
    """The plan is over but the axis still moves (it lags its setpoints): no disable until its
    positions say it is at rest next to the held setpoint."""
    state, stops, _events = _moving()
    stop = stops.begin(StopCause.DISABLE, "DISABLE requested")
    assert stop is not None
    axis = state.axes[0]
    q = axis.position
    disabled_while_moving = False
    for i in range(2000):
        words = stops.advance(i * T)
        v = max(0.0, 5.0 - 20.0 * i * T)  # the axis coasts down far more slowly than planned
        q += v * T
        axis.position, axis.feedback_sync = q, axis.feedback_sync + 1
        if any(w == c.CMD_DISABLE_VOLTAGE for _k, w in words):
            disabled_while_moving = disabled_while_moving or v > 0.05
            axis.state = State.SWITCH_ON_DISABLED
        if state.stop is None:
            break
    assert state.stop is None and not disabled_while_moving


def test_nothing_enabled_is_nothing_to_stop() -> None:
    state, stops, _events = _moving()
    state.axes[0].state = State.SWITCH_ON_DISABLED
    assert stops.begin(StopCause.OPERATOR, "QUICK_STOP requested") is None
    assert not state.armed and state.stop is None


def test_a_quick_stop_ramp_that_cannot_stop_in_the_range_is_refused() -> None:
    with pytest.raises(ValueError, match="too gentle"):
        MasterConfig(joint_names=("a1",), node_ids=(1,), limits={"a1": LIM},
                     cancel_deceleration=100.0, quick_stop_deceleration=200.0)
    with pytest.raises(ValueError, match="harder ramp"):
        MasterConfig(joint_names=("a1",), node_ids=(1,), limits={"a1": LIM},
                     cancel_deceleration=1500.0, quick_stop_deceleration=1000.0)
    with pytest.raises(ValueError, match="exceeds the acceleration limit"):
        MasterConfig(joint_names=("a1",), node_ids=(1,), limits={"a1": LIM},
                     quick_stop_deceleration=5000.0)


# --- the whole master against the simulated drives ------------------------------------------------
def _at_speed(rig, wait, duration: float = 0.25):
    """Enable and start a fast cosine move of actuator_2 over 80 % of the room left in its range;
    returns (run, peak velocity rad/s) once the setpoints are within 10 % of the peak."""
    m = rig.master
    m.command(1)
    lim = rig.limits["actuator_2"]
    q1 = rig.axis("actuator_2").position_setpoint
    room = (lim.position_max - q1, lim.position_min - q1)
    delta = 0.8 * max(room, key=abs)
    peak = abs(delta) * np.pi / (2 * duration)
    run = m.start_profile(rig.cosine_move("actuator_2", q1, delta, duration))

    def near_peak() -> bool:
        q = [p[1] for _s, p in rig.setpoints[-2:]]
        return run.done.is_set() or (len(q) == 2 and abs(q[1] - q[0]) / T > 0.9 * peak)

    wait(near_peak, 3.0, "actuator_2 near its peak velocity")
    assert not run.done.is_set(), run.message
    return run, peak


def _all_setpoints_within_limits(rig) -> np.ndarray:
    q = np.array([p[1] for _s, p in rig.setpoints])
    why = setpoint_violation("actuator_2", rig.limits["actuator_2"], q, T)
    assert why is None, why
    return q


def _disabled_at_rest(rig, wait) -> None:
    wait(lambda: rig.sim.drives[1].state == State.SWITCH_ON_DISABLED, 3.0, "drive 2 disabled")
    assert abs(rig.plant.velocity(1)) < 0.05


def test_following_error_trip_at_speed_is_the_drives_quick_stop_on_the_planned_ramp(
        rig, wait) -> None:
    from dataclasses import replace

    m = rig.master
    run, peak = _at_speed(rig, wait)
    assert peak > 4.0
    seen = []
    m.on_setpoints = lambda stamp, q, _tau: (rig.setpoints.append((stamp, q)),
                                             seen.append(rig.sim.drives[1].state))
    m.config = replace(m.config, following_error_limit=1e-7)  # the next cycle trips
    assert run.done.wait(3.0)
    assert not run.success and run.message.startswith("aborted: following error"), run.message
    assert "drive quick stop" in run.message and "disabled at rest" in run.message
    assert State.QUICK_STOP_ACTIVE in seen  # the drive's own quick stop (RPDO2 controlword)
    _all_setpoints_within_limits(rig)
    _disabled_at_rest(rig, wait)
    assert not m.snapshot().armed


def test_quick_stop_command_at_speed_ramps_down_then_disables(rig, wait) -> None:
    run, _peak = _at_speed(rig, wait)
    message = rig.master.command(3)
    assert "planned ramp at 1000 rad/s^2" in message and "disabled at rest" in message, message
    assert run.done.is_set() and "QUICK_STOP requested" in run.message
    _all_setpoints_within_limits(rig)
    _disabled_at_rest(rig, wait)


def test_disable_at_speed_is_a_stop_first(rig, wait) -> None:
    run, _peak = _at_speed(rig, wait)
    message = rig.master.command(2)
    assert "planned ramp at 200 rad/s^2" in message, message
    assert run.done.is_set() and not run.success
    q = _all_setpoints_within_limits(rig)
    assert abs(q[-1] - q[-2]) < 1e-9  # the last setpoint sent was at rest
    _disabled_at_rest(rig, wait)


@pytest.mark.parametrize("end", ["deactivate", "close"])
def test_deactivate_or_close_mid_profile_stops_on_the_ramp(rig, wait, end: str) -> None:
    run, _peak = _at_speed(rig, wait)
    getattr(rig.master, end)()
    assert run.done.is_set() and run.message.startswith("aborted: drive_node deactivated")
    _all_setpoints_within_limits(rig)
    _disabled_at_rest(rig, wait)


def test_an_enable_in_progress_gives_way_to_a_stop(rig, wait) -> None:
    """A QUICK_STOP that arrives while an ENABLE walks the state machine is not undone by it."""
    import threading

    m = rig.master
    commands = m.commands
    reached = threading.Event()
    go_on = threading.Event()
    drive_to = commands.drive_to

    def slow_drive_to(k: int, goal: State) -> None:
        if goal == State.OPERATION_ENABLED and not reached.is_set():
            reached.set()
            assert go_on.wait(3.0)
        drive_to(k, goal)

    commands.drive_to = slow_drive_to  # type: ignore[method-assign]
    errors: list[BaseException] = []

    def enable() -> None:
        try:
            m.command(1)
        except Exception as exc:
            errors.append(exc)

    t = threading.Thread(target=enable)
    t.start()
    assert reached.wait(3.0)
    with m.state.lock:
        m.state.safety_message = "QUICK_STOP requested"
    m.stops.begin(StopCause.OPERATOR, "QUICK_STOP requested")
    go_on.set()
    t.join(5.0)
    assert errors and "ENABLE abandoned" in str(errors[0])
    snap = m.snapshot()
    assert not snap.armed and not any(a.enabled for a in snap.axes)
