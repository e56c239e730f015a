"""Unit tests of the sequencer core (sequencing/core.py) against a fake rig with simulated time."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np
import pytest
import yaml
from superb_drivers.drive.locks import AxisLock
from superb_drivers.drive.state import DriveError
from superb_experiments.sequencing.core import ExperimentRunner
from superb_experiments.sequencing.planner import Motion, PlanError, Planner
from superb_experiments.sequencing.rig import (
    AxisSnapshot,
    DriveSnapshot,
    LoadCellSnapshot,
    Progress,
    Reply,
    SequencerConfig,
    State,
    auto_confirm_refusal,
)
from superb_experiments.sequencing.spec import (
    CENTRE_DEG,
    JOINTS,
    THESIS_GOAL_DEG,
    THESIS_START_DEG,
    Experiment,
)

STOP_TIME = 0.15  # s the drive master's controlled stop of a cancelled profile takes


class FakeProfile:
    """A profile run; a cancel ends it STOP_TIME later (the master's controlled stop), a quick
    stop at once."""

    def __init__(self, rig: FakeRig, motion: Motion) -> None:
        self.rig, self.motion = rig, motion
        self.t0 = rig.t
        self.cancelled = False
        self.cancelled_at: float | None = None
        self.stuck = False  # cancelled, and its result never comes
        self.fail_with: str | None = None

    def done(self) -> bool:
        if self.stuck and not self.cancelled:
            return False
        stopped = self.cancelled_at is not None and self.rig.t - self.cancelled_at >= STOP_TIME
        return stopped or self.cancelled or self.rig.t - self.t0 >= self.motion.duration

    def result(self) -> tuple[bool, str]:
        if self.fail_with:
            return False, self.fail_with
        cancelled = self.cancelled or self.cancelled_at is not None
        return (not cancelled), "cancelled" if cancelled else "ok"

    def progress(self) -> float:
        return min(1.0, (self.rig.t - self.t0) / max(self.motion.duration, 1e-9))

    def cancel(self) -> None:
        self.stuck = self.rig.stop_never_ends
        if not self.stuck:
            self.cancelled_at = self.rig.t
        self.rig.log.append("profile_cancel")


class FakeRig:
    """Simulated time; the drive follows motions exactly; hooks inject faults at given times."""

    def __init__(self, planner: Planner, start_theta_deg: Sequence[float] = CENTRE_DEG) -> None:
        self.stop_never_ends = False  # a cancel that the master never ends (drive_node gone)
        self.t = 0.0
        self.planner = planner
        self.q = list(planner.q_of(np.radians(start_theta_deg)))
        self.enabled = {j: False for j in JOINTS}
        # the drive master's own lock rules (drive/locks.py): refused and accepted alike
        self.locks = {j: AxisLock(j) for j in JOINTS}
        self.fault: dict[str, int] = {}
        self.fault_reasons: dict[str, str] = {}  # the master's reason beyond the CiA 402 state
        self.drive_alive = True
        self.daq_alive = True
        self.gaps = 0
        self.data_lag = 0.0  # s the load-cell data lag the clock
        self.stop_times: list[float] = []
        self.blocks_t0 = 0.0
        self.recorder_up = True
        self.recording: str | None = None
        self.recorder_self_stop: dict[str, str] = {}
        self.free_mb = 10_000.0
        self.log: list[str] = []
        self.profiles: list[FakeProfile] = []
        self.profile_refusal: str | None = None
        self.operator_confirms = True
        self.simulated_bus = True  # drive/state simulated_bus
        self.hooks: list[tuple[float, Callable[[FakeRig], None]]] = []
        self.recordings: list[tuple[str, str, dict]] = []
        self.stops: list[str] = []

    # time
    def now(self) -> float:
        return self.t

    def wait(self, seconds: float) -> None:
        self.t += max(seconds, 1e-3)
        for hook in [h for h in self.hooks if h[0] <= self.t]:
            self.hooks.remove(hook)
            hook[1](self)
        for p in self.profiles:
            if not p.cancelled:
                idx = min(round((self.t - p.t0) * 1000), p.motion.t.size - 1)
                for c, j in enumerate(p.motion.joint_names):
                    self.q[JOINTS.index(j)] = float(p.motion.q[idx, c])

    def at(self, t: float, fn: Callable[[FakeRig], None]) -> None:
        self.hooks.append((t, fn))

    # snapshots
    def drive_state(self) -> DriveSnapshot | None:
        if not self.drive_alive:
            return DriveSnapshot(received=-100.0, armed=False, running_profile=False, axes={})
        axes = {j: AxisSnapshot(j, enabled=self.enabled[j], locked=self.locks[j].locked,
                                lock_pending=bool(self.locks[j].pending),
                                fault=j in self.fault or j in self.fault_reasons,
                                fault_reason=self.fault_reasons.get(j, ""),
                                last_emcy_code=self.fault.get(j, 0),
                                position=self.q[i]) for i, j in enumerate(JOINTS)}
        running = any(not p.done() for p in self.profiles)
        return DriveSnapshot(received=self.t, armed=True, running_profile=running, axes=axes,
                             simulated_bus=self.simulated_bus)

    def loadcells(self) -> LoadCellSnapshot:
        n = int((self.t - self.blocks_t0) * 100)
        return LoadCellSnapshot(last_block=self.t if self.daq_alive else self.t - 10.0,
                                blocks=n, samples=100 * n, gap_samples=self.gaps,
                                data_until=self.t - self.data_lag)

    def recorder_ready(self) -> bool:
        return self.recorder_up

    def recorder_stop_reason(self, bag_path: str) -> str | None:
        return self.recorder_self_stop.get(bag_path)

    def free_disk_mb(self) -> float:
        return self.free_mb

    # calls
    def drive_command(self, command: str, joints: Sequence[str]) -> Reply:
        self.log.append(f"drive_command {command}")
        if command == "enable":
            for j in joints:
                if not self.locks[j].held:
                    self.enabled[j] = True
        elif command in ("quick_stop", "disable"):
            moving = [p for p in self.profiles if not p.done()]
            if command == "disable" and moving:
                self.log.append("disabled while moving")
            for p in self.profiles:
                p.cancelled = True
            self.enabled = {j: False for j in JOINTS}
        return Reply(True, "ok")

    def set_lock(self, joint: str, lock: bool, confirmed: bool) -> Reply:
        self.log.append(f"set_lock {joint} {lock} {confirmed}")
        # operator_confirms: the drive node's auto_confirm_lock (simulation)
        try:
            change = self.locks[joint].request(lock, confirmed or self.operator_confirms)
        except DriveError as exc:
            return Reply(False, str(exc))
        if change.disable:
            self.enabled[joint] = False
        return Reply(True, change.message)

    def tare(self, duration: float) -> Reply:
        self.log.append("tare")
        if any(self.enabled[j] and p.done() is False for j in JOINTS for p in self.profiles):
            return Reply(False, "moving")
        return Reply(True, "tared", data={"offsets": [0.1, 0.2, 0.3], "samples_used": 5000})

    def start_recording(self, campaign: str, run_id: str, metadata_yaml: str) -> Reply:
        self.log.append(f"start_recording {run_id}")
        if self.recording is not None:
            return Reply(False, "already recording")
        self.recording = f"/bags/{campaign}/{run_id}"
        self.recordings.append((campaign, run_id, yaml.safe_load(metadata_yaml)))
        return Reply(True, "recording", bag_path=self.recording)

    def stop_recording(self, reason: str) -> Reply:
        self.log.append(f"stop_recording {reason}")
        self.stop_times.append(self.t)
        if self.recording is None:
            return Reply(False, "not recording")
        path, self.recording = self.recording, None
        self.stops.append(reason)
        return Reply(True, "stopped", bag_path=path)

    def start_profile(self, motion: Motion) -> FakeProfile:
        self.log.append(f"start_profile {motion.kind} {','.join(motion.joint_names)}")
        for j in motion.joint_names:
            if self.locks[j].held or not self.enabled[j]:
                raise AssertionError(f"profile on a locked/disabled axis {j}")
        p = FakeProfile(self, motion)
        if self.profile_refusal:
            p.fail_with = self.profile_refusal
            p.cancelled = True
        self.profiles.append(p)
        return p


@pytest.fixture(scope="module")
def planner() -> Planner:
    return Planner("superb")


def profile_exp(dof: int = 2, g: float = 1.6, **kw) -> Experiment:
    return Experiment(
        campaign="unit", run_id=f"dof{dof}-{g}g", dof=dof, build=kw.pop("build", "balanced"),
        start_theta=tuple(math.radians(x) for x in THESIS_START_DEG[dof]),
        goal_theta=tuple(math.radians(x) for x in THESIS_GOAL_DEG[dof]),
        peak_tip_accel_g=g, settle_time=0.5, **kw)


def run(rig: FakeRig, planner: Planner, exp: Experiment, cfg: SequencerConfig | None = None,
        cancel_at: float | None = None) -> tuple[object, list[Progress]]:
    fb: list[Progress] = []
    runner = ExperimentRunner(rig, planner, cfg or SequencerConfig(), fb.append,
                              cancelled=lambda: cancel_at is not None and rig.t >= cancel_at)
    return runner.run(exp), fb


def test_full_run_sequence_and_metadata(planner: Planner) -> None:
    rig = FakeRig(planner)
    out, fb = run(rig, planner, profile_exp(2, 1.6))
    assert out.success, out.message
    assert out.repetitions_done == 1 and out.bag_paths == ["/bags/unit/dof2-1.6g"]
    order = [e.split()[0] + (" " + e.split()[1] if e.startswith("drive") else "")
             for e in rig.log]
    expected = ["drive_command enable", "start_profile", "set_lock", "tare", "start_recording",
                "start_profile", "stop_recording", "set_lock"]
    assert order == expected, rig.log
    assert rig.log[2] == "set_lock actuator_1 True True"       # the idle axis of a DoF-2 run
    assert rig.log[-1] == "set_lock actuator_1 False True"
    assert rig.stops == ["completed"]
    states = [p.state for p in fb]
    for s in (State.PREFLIGHT, State.MOVING_TO_START, State.LOCKING, State.TARING,
              State.RECORDING, State.RUNNING, State.SETTLING, State.STOPPING, State.UNLOCKING,
              State.DONE):
        assert s in states
    progress = [p.progress for p in fb]
    assert progress == sorted(progress) and progress[-1] == 1.0
    _, _run_id, meta = rig.recordings[0]
    assert meta["dof"] == 2 and meta["build"] == "balanced" and meta["kind"] == "profile"
    assert meta["peak_tip_accel_g"] == 1.6 and meta["profile"]["peak_tip_accel_g"] == 1.6
    assert meta["profile"]["start_theta_deg"] == pytest.approx([45.0, 150.0])
    assert meta["planned"]["planned_peak_tip_accel_g"] == pytest.approx(1.6, abs=0.01)
    assert meta["tare"]["samples_used"] == 5000
    # the rig ended at the goal of the profile, still on the start pose of the locked axis
    goal_q = planner.q_of(np.radians(THESIS_GOAL_DEG[2]))
    assert rig.q[1] == pytest.approx(goal_q[1], abs=1e-6)


def test_repetitions_one_bag_each_and_return_moves(planner: Planner) -> None:
    rig = FakeRig(planner)
    out, _ = run(rig, planner, profile_exp(1, 3.1, repetitions=3))
    assert out.success, out.message
    assert out.repetitions_done == 3
    assert [r[1] for r in rig.recordings] == ["dof1-3.1g-r01", "dof1-3.1g-r02", "dof1-3.1g-r03"]
    assert [r[2]["repetition"] for r in rig.recordings] == [1, 2, 3]
    kinds = [e for e in rig.log if e.startswith("start_profile")]
    # move to start (both axes), then profile / return / profile / return / profile
    assert kinds[0] == "start_profile positioning actuator_1,actuator_2"
    assert kinds[1:] == ["start_profile profile actuator_1", "start_profile positioning "
                         "actuator_1"] * 2 + ["start_profile profile actuator_1"]
    assert rig.stops == ["completed"] * 3


def test_sweep_plans_a_chirp(planner: Planner) -> None:
    rig = FakeRig(planner, start_theta_deg=(30.0, 135.0))
    exp = Experiment(campaign="unit", run_id="sweep1", dof=1, kind="sweep",
                     start_theta=tuple(math.radians(x) for x in CENTRE_DEG), chirp_f0=10,
                     chirp_f1=100, chirp_duration=1.0, chirp_amplitude=1e-4, settle_time=0.2)
    out, _ = run(rig, planner, exp)
    assert out.success, out.message
    meta = rig.recordings[0][2]
    assert meta["kind"] == "sweep" and meta["profile"]["mode"] == "chirp"
    assert meta["profile"]["chirp_f1"] == 100
    assert meta["planned"]["duration_s"] == pytest.approx(1.0, abs=2e-3)


def test_limit_violation_refused_before_motion(planner: Planner) -> None:
    rig = FakeRig(planner)
    out, fb = run(rig, planner, profile_exp(2, 40.0))   # far beyond the 131 Nm drives
    assert not out.success and out.refused
    assert "torque" in out.message and out.message.startswith("refused")
    assert not any(e.startswith(("start_profile", "drive_command", "start_recording"))
                   for e in rig.log), rig.log
    assert fb[-1].state == State.ABORTED


def test_workspace_violation_refused(planner: Planner) -> None:
    rig = FakeRig(planner)
    exp = replace(profile_exp(2, 1.6), goal_theta=(math.radians(45), math.radians(100)))
    out, _ = run(rig, planner, exp)
    assert out.refused and "workspace" in out.message
    assert rig.log == []


def test_planner_refuses_a_profile_without_goal(planner: Planner) -> None:
    # the sequencer validates the spec first; the planner does not rely on it
    with pytest.raises(PlanError, match="goal_theta") as info:
        planner.plan(replace(profile_exp(), goal_theta=None))
    assert info.value.limit == "input"


@pytest.mark.parametrize("field,value,needle", [
    ("build", "half", "build"), ("dof", 3, "dof"), ("repetitions", 0, "repetitions"),
    ("run_id", "bad/name", "run_id")])
def test_bad_spec_refused(planner: Planner, field: str, value: object, needle: str) -> None:
    rig = FakeRig(planner)
    out, _ = run(rig, planner, replace(profile_exp(), **{field: value}))
    assert out.refused and needle in out.message and rig.log == []


def test_preflight_refusals(planner: Planner) -> None:
    rig = FakeRig(planner)
    rig.free_mb = 10.0
    out, _ = run(rig, planner, profile_exp())
    assert out.refused and "MB free" in out.message
    rig = FakeRig(planner)
    rig.recorder_up = False
    out, _ = run(rig, planner, profile_exp())
    assert out.refused and "recorder" in out.message
    rig = FakeRig(planner)
    rig.daq_alive = False
    out, _ = run(rig, planner, profile_exp())
    assert out.refused and "load cells silent" in out.message
    rig = FakeRig(planner)
    rig.fault["actuator_2"] = 0x8611
    out, _ = run(rig, planner, profile_exp())
    assert out.refused and "0x8611" in out.message
    rig = FakeRig(planner)
    rig.at(0.2, lambda r: setattr(r, "gaps", 30))   # a gap during the preflight window
    out, _ = run(rig, planner, profile_exp())
    assert out.refused and "gap" in out.message
    assert not any(e.startswith("start_profile") for e in rig.log)


def state_times(planner: Planner) -> dict[str, float]:
    """Rig time at which each state is first entered, from an undisturbed run."""
    probe = FakeRig(planner)
    times: dict[str, float] = {}
    ExperimentRunner(probe, planner, SequencerConfig(),
                     lambda p: times.setdefault(p.state.value, probe.t)).run(profile_exp())
    return times


def _stopped_then_disabled(rig: FakeRig) -> None:
    """The abort cancelled the profile, waited for its controlled stop, then disabled (no quick
    stop cutting the ramp short)."""
    log = rig.log
    assert "profile_cancel" in log and "drive_command disable" in log
    assert log.index("profile_cancel") < log.index("drive_command disable")
    assert "disabled while moving" not in log and "drive_command quick_stop" not in log


def fault_during_run(planner: Planner, inject: Callable[[FakeRig], None]):
    """Run once to learn when the profile runs, then again injecting the fault mid-profile."""
    times = state_times(planner)
    rig = FakeRig(planner)
    rig.at(times["RUNNING"] + 0.05, inject)
    out, fb = run(rig, planner, profile_exp())
    return rig, out, fb


@pytest.mark.parametrize("inject,needle", [
    (lambda r: r.fault.__setitem__("actuator_2", 0x8611), "drive fault on actuator_2"),
    # a reboot: the drive reports OPERATION_ENABLED (its last TPDO) but the master distrusts it
    (lambda r: r.fault_reasons.__setitem__("actuator_2", "drive rebooted: node 2 sent a boot-up"),
     "drive fault on actuator_2 (OPERATION_ENABLED, EMCY 0x0000): drive rebooted"),
    (lambda r: setattr(r, "drive_alive", False), "drive_node lost"),
    (lambda r: setattr(r, "daq_alive", False), "load cells silent"),
    (lambda r: setattr(r, "gaps", 12), "load-cell gap: 12 samples"),
])
def test_fault_mid_profile_aborts_safely(planner: Planner, inject, needle: str) -> None:
    rig, out, fb = fault_during_run(planner, inject)
    assert not out.success and not out.refused
    assert needle in out.message
    _stopped_then_disabled(rig)
    assert rig.stops == [f"aborted: {out.message.removeprefix('aborted: ')}"]
    assert rig.stops[0].startswith("aborted: ") and needle in rig.stops[0]
    assert out.bag_paths == ["/bags/unit/dof2-1.6g"]
    assert fb[-1].state == State.ABORTED
    assert not any(e.startswith("set_lock actuator_1 False") for e in rig.log)


def test_recorder_self_stop_aborts_without_second_stop(planner: Planner) -> None:
    def disk_full(r: FakeRig) -> None:
        r.recorder_self_stop[r.recording] = "disk full: 3 MB free"
        r.recording = None

    rig, out, _ = fault_during_run(planner, disk_full)
    assert not out.success and "recorder stopped the run: disk full" in out.message
    assert rig.stops == []                       # the recorder had closed the bag itself
    assert out.bag_paths == ["/bags/unit/dof2-1.6g"]
    _stopped_then_disabled(rig)


def test_cancel_mid_profile(planner: Planner) -> None:
    times = state_times(planner)
    rig = FakeRig(planner)
    out, fb = run(rig, planner, profile_exp(), cancel_at=times["RUNNING"] + 0.05)
    assert not out.success and out.message == "aborted: cancelled"
    assert rig.stops == ["aborted: cancelled"]
    _stopped_then_disabled(rig)
    assert fb[-1].state == State.ABORTED


def test_an_abort_whose_stop_does_not_end_quick_stops(planner: Planner) -> None:
    """A cancel that the drive master does not end (drive_node gone, say) is followed by a
    quick stop after STOP_WAIT_S."""
    from superb_experiments.sequencing.rig import STOP_WAIT_S

    times = state_times(planner)
    rig = FakeRig(planner)
    rig.stop_never_ends = True
    out, _fb = run(rig, planner, profile_exp(), cancel_at=times["RUNNING"] + 0.05)
    assert "drive_command quick_stop" in rig.log and "drive_command disable" not in rig.log
    assert f"the controlled stop did not end in {STOP_WAIT_S:g} s" in out.message


def test_drive_refuses_profile(planner: Planner) -> None:
    times = state_times(planner)
    rig = FakeRig(planner)
    rig.at(times["RECORDING"] + 0.01, lambda r: setattr(r, "profile_refusal",
                                                         "limit: velocity"))
    out, _ = run(rig, planner, profile_exp())
    assert not out.success and "failed: limit: velocity" in out.message
    assert rig.stops and rig.stops[0].startswith("aborted: ")


def test_operator_lock_confirmation(planner: Planner) -> None:
    rig = FakeRig(planner)
    rig.operator_confirms = False
    cfg = SequencerConfig(auto_confirm_locks=False, operator_timeout=2.0)
    out, fb = run(rig, planner, profile_exp(), cfg)
    assert not out.success and "operator to confirm" in out.message
    assert any("waiting for the operator" in p.message for p in fb)
    # the operator confirms (drive/set_lock confirmed=true from the campaign script) after 1 s
    rig = FakeRig(planner)
    rig.operator_confirms = False
    hold: dict[str, float] = {}

    def confirm_later(p: Progress) -> None:
        if "waiting for the operator" in p.message and "t" not in hold:
            hold["t"] = rig.t
            joint = "actuator_1"
            lock = "fitted" in p.message
            # the operator's drive/set_lock confirmed=true
            rig.at(rig.t + 1.0, lambda r: r.set_lock(joint, lock, True))
        elif "waiting for the operator" not in p.message:
            hold.pop("t", None)

    runner = ExperimentRunner(rig, planner, cfg, confirm_later)
    out = runner.run(profile_exp())
    assert out.success, out.message
    assert "set_lock actuator_1 True False" in rig.log


def test_auto_confirm_locks_is_refused_on_a_real_bus(planner: Planner) -> None:
    """drive/state says the bus is not simulated: a run with auto_confirm_locks is refused
    before anything moves or locks; without it the operator confirms as usual."""
    rig = FakeRig(planner)
    rig.simulated_bus = False
    out, _ = run(rig, planner, profile_exp(), SequencerConfig(auto_confirm_locks=True))
    assert out.refused and not out.success
    assert out.message.startswith("refused: auto_confirm_locks is simulation only")
    assert "drive_node's bus is not simulated" in out.message
    assert not any(e.startswith(("set_lock", "drive_command", "start_recording"))
                   for e in rig.log), rig.log
    out, _ = run(rig, planner, profile_exp(), SequencerConfig(auto_confirm_locks=False))
    assert out.success, out.message  # (rig.operator_confirms: the operator at the drive)


def test_auto_confirm_refusal_needs_a_simulated_drive_state() -> None:
    assert auto_confirm_refusal(None) is not None and "no drive/state" in str(
        auto_confirm_refusal(None))
    snap = DriveSnapshot(received=0.0, armed=False, running_profile=False, axes={})
    assert "not simulated" in str(auto_confirm_refusal(snap))  # the default: a real bus
    assert auto_confirm_refusal(replace(snap, simulated_bus=True)) is None


def test_locked_axis_released_before_move(planner: Planner) -> None:
    rig = FakeRig(planner)
    rig.locks["actuator_2"].locked = True
    out, _ = run(rig, planner, profile_exp(2, 1.6))
    assert out.success, out.message
    assert rig.log[0] == "set_lock actuator_2 False True"


def test_enable_retried_then_aborts(planner: Planner) -> None:
    class Flaky(FakeRig):
        failures = 1

        def drive_command(self, command: str, joints: Sequence[str]) -> Reply:
            if command == "enable" and self.failures > 0:
                self.failures -= 1
                self.log.append("drive_command enable-failed")
                return Reply(False, "node 1: no SDO response")
            return super().drive_command(command, joints)

    rig = Flaky(planner)
    out, _ = run(rig, planner, profile_exp())
    assert out.success, out.message
    rig = Flaky(planner)
    rig.failures = 3
    out, _ = run(rig, planner, profile_exp())
    assert not out.success and "enable drives failed: node 1: no SDO response" in out.message
    assert rig.log.count("drive_command enable-failed") == 3


def test_tare_refusal_retried_then_aborts(planner: Planner) -> None:
    class Moving(FakeRig):
        refusals = 2

        def tare(self, duration: float) -> Reply:
            if self.refusals > 0:
                self.refusals -= 1
                self.log.append("tare-refused")
                return Reply(False, "refused: the rig is moving")
            return super().tare(duration)

    rig = Moving(planner)
    out, _ = run(rig, planner, profile_exp())
    assert out.success, out.message
    rig = Moving(planner)
    rig.refusals = 5
    out, _ = run(rig, planner, profile_exp())
    assert not out.success and out.message == "aborted: tare failed: refused: the rig is moving"
    assert rig.log.count("tare-refused") == 3 and "start_recording" not in " ".join(rig.log)


@pytest.mark.parametrize("lag", [0.0, 0.4])
def test_bag_closed_only_when_the_load_cell_data_caught_up(planner: Planner, lag: float) -> None:
    """The DAQ stream lags its stamps: the settle period is in the bag before it is closed."""
    rig = FakeRig(planner)
    rig.data_lag = lag
    ends: list[float] = []
    orig = rig.start_profile

    def start_profile(motion: Motion) -> FakeProfile:
        p = orig(motion)
        ends.append(rig.t + motion.duration)
        return p

    rig.start_profile = start_profile  # type: ignore[method-assign]
    cfg = SequencerConfig()
    result, _fb = run(rig, planner, profile_exp(), cfg)
    assert result.success, result.message
    settle_end = ends[-1] + 0.5 + cfg.flush_time  # the last profile is the experiment's
    # the data up to the end of the settle period had arrived when the bag was closed
    assert rig.stop_times[0] - lag >= settle_end - cfg.flush_time - 0.01
    assert rig.stop_times[0] < settle_end + lag + 0.1  # ... and not much later


def test_lagging_load_cell_data_waited_for_boundedly(planner: Planner) -> None:
    rig = FakeRig(planner)
    rig.data_lag = 100.0  # never catches up
    cfg = SequencerConfig(data_catchup_timeout=0.7)
    t0 = rig.t
    result, fb = run(rig, planner, profile_exp(), cfg)
    assert result.success, result.message
    assert any("still" in p.message and "behind" in p.message for p in fb)
    assert rig.stop_times[0] - t0 < 60.0
