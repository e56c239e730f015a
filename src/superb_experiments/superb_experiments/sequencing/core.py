"""The experiment state machine: preflight, move to start, lock, tare, record, run, settle, unlock.

ROS-free: every effect on the rig goes through a ``rig.Rig`` (the node implements it with
services, actions and topics; tests with a fake). The core polls (``monitor.RigMonitor``):
between steps and while a motion or the settle time runs it checks for cancel and for faults
and aborts safely on the first one: cancel the motion, quick stop, close the bag with the
reason ("aborted: ...").
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict
from typing import Any

import yaml

from superb_experiments.sequencing.monitor import RigMonitor
from superb_experiments.sequencing.planner import Motion, PlanError, Planner
from superb_experiments.sequencing.rig import (
    OPERATOR_FEEDBACK_PERIOD,
    OPERATOR_WAIT,
    STOP_WAIT_S,
    Aborted,
    DriveSnapshot,
    Outcome,
    ProfileHandle,
    Progress,
    Rig,
    SequencerConfig,
    State,
    auto_confirm_refusal,
)
from superb_experiments.sequencing.spec import JOINTS, Experiment, SpecError, validate

__all__ = ["ExperimentRunner"]

# fractions of the overall progress reached at the end of each phase
_P_PREFLIGHT, _P_MOVE, _P_LOCK, _P_TARE, _P_REPS = 0.03, 0.15, 0.2, 0.25, 0.95


class ExperimentRunner(RigMonitor):
    """Runs one :class:`Experiment` on a :class:`Rig`; one instance per run."""

    def __init__(self, rig: Rig, planner: Planner, config: SequencerConfig | None = None,
                 feedback: Callable[[Progress], None] | None = None,
                 cancelled: Callable[[], bool] | None = None,
                 extra_metadata: Callable[[], dict[str, Any] | None] | None = None) -> None:
        """``extra_metadata()``, asked once per run, adds to every bag's metadata (the
        simulated plant's as-built parameters: ``simulated_plant``)."""
        super().__init__(rig, config, feedback, cancelled)
        self._extra_metadata = extra_metadata
        self._extra: dict[str, Any] | None = None
        self.planner = planner
        self._profile: ProfileHandle | None = None
        self._moved = False                  # a motion was commanded (quick stop on abort)

    # --- steps -------------------------------------------------------------------------------
    def _preflight(self, exp: Experiment) -> Motion:
        self._emit(State.PREFLIGHT, "planning the profile", 0.0)
        try:
            validate(exp)
            motion = self.planner.plan(exp)
        except (SpecError, PlanError) as exc:
            raise Aborted(f"refused: {exc}") from exc
        self._emit(message="checking the drives, load cells, recorder and disk")
        deadline = self.rig.now() + self.cfg.startup_wait
        while (self.rig.drive_state() is None or self.rig.loadcells().last_block is None) \
                and self.rig.now() < deadline:  # a rig just started: wait for its first data
            if self._cancelled():
                raise Aborted("cancelled")
            self._refuse_auto_confirm(self.rig.drive_state())  # (no need to wait for the DAQ)
            self.rig.wait(self.cfg.poll_period)
        snap = self._drive()
        self._refuse_auto_confirm(snap)
        deadline = self.rig.now() + self.cfg.settle_timeout
        while snap.running_profile and self.rig.now() < deadline:  # e.g. ending a stopped run
            self.rig.wait(self.cfg.poll_period)
            snap = self._drive()
        if snap.running_profile:
            raise Aborted("refused: drive_node is already running a profile")
        if not self.rig.recorder_ready():
            raise Aborted("refused: recorder not available (recorder/start)")
        free = self.rig.free_disk_mb()
        if free < self.cfg.min_free_mb:
            raise Aborted(f"refused: only {free:.0f} MB free for bags, below "
                          f"{self.cfg.min_free_mb:.0f} MB")
        lc0 = self.rig.loadcells()
        self._gap_mark = lc0.gap_samples
        self._watch_loadcells = True
        self._wait(self.cfg.preflight_window, "checking the load-cell stream", 0.0, _P_PREFLIGHT)
        deadline = self.rig.now() + self.cfg.loadcell_timeout
        while self._loadcells().blocks <= lc0.blocks:  # blocks may come in bursts under load
            if self.rig.now() > deadline:
                raise Aborted("refused: load cells not streaming")
            self.rig.wait(self.cfg.poll_period)
        return motion

    def _refuse_auto_confirm(self, snap: DriveSnapshot | None) -> None:
        """Refuse the run (before any motion) if ``auto_confirm_locks`` is set and ``snap``
        says the drive bus is not simulated."""
        if self.cfg.auto_confirm_locks and snap is not None:
            refusal = auto_confirm_refusal(snap)
            if refusal is not None:
                raise Aborted(f"refused: {refusal}")

    def _run_motion(self, motion: Motion, what: str, p0: float, p1: float) -> None:
        self._moved = True
        handle = self.rig.start_profile(motion)
        self._profile = handle
        start = self.rig.now()
        deadline = motion.duration + self.cfg.motion_margin
        while not handle.done():
            self.check()
            if self.rig.now() - start > deadline:
                raise Aborted(f"{what} did not finish within {deadline:.1f} s")
            self._emit(message=what, progress=p0 + (p1 - p0) * handle.progress())
            self.rig.wait(self.cfg.poll_period)
        self._profile = None
        ok, message = handle.result()
        if not ok:
            raise Aborted(f"{what} failed: {message}")
        self.check()

    def _positions(self) -> list[float]:
        snap = self._drive()
        return [snap.axes[j].position for j in JOINTS]

    def _set_lock(self, joint: str, lock: bool) -> None:
        """Lock or unlock ``joint``: with ``auto_confirm_locks`` (a simulated bus only, else
        aborted with the reason) at once; otherwise the drive is asked (it disables the axis
        for a lock), then the operator fits or removes the lock and confirms it with
        ``drive/set_lock confirmed=true``. The wait is bounded by ``operator_timeout``,
        cancellable, and repeated in the feedback with the time left."""
        auto = self.cfg.auto_confirm_locks
        if auto:  # (checked in the preflight too: a drive_node restarted on a real bus since)
            refusal = auto_confirm_refusal(self._drive())
            if refusal is not None:
                raise Aborted(refusal)
        verb = "lock" if lock else "unlock"
        self._call(self.rig.set_lock(joint, lock, auto), f"{verb} {joint}")

        def is_done(snap: DriveSnapshot) -> bool:  # confirmed: nothing left pending
            axis = snap.axes[joint]
            return axis.locked == lock and not axis.lock_pending

        if auto:
            self._wait_for(is_done, self.cfg.lock_timeout,
                           f"{joint} to show {'locked' if lock else 'unlocked'}")
            return
        timeout = self.cfg.operator_timeout
        wait = OPERATOR_WAIT.format(joint=joint, what="fitted" if lock else "removed")
        start = self.rig.now()
        next_feedback = start
        while True:
            self.check()
            if is_done(self._drive()):
                return
            now = self.rig.now()
            if now - start > timeout:
                raise Aborted(f"timed out after {timeout:g} s {wait.split(' (')[0]}")
            if now >= next_feedback:
                self._emit(message=f"{wait}: {timeout - (now - start):.0f} s left")
                next_feedback = now + OPERATOR_FEEDBACK_PERIOD
            self.rig.wait(self.cfg.poll_period)

    def _move_to_start(self, exp: Experiment, motion: Motion) -> None:
        self._emit(State.MOVING_TO_START, "releasing locks and enabling the drives", _P_PREFLIGHT)
        snap = self._drive()
        for joint in JOINTS:
            # (a pending request, e.g. a fit the operator never confirmed: the lock may be on)
            if snap.axes[joint].locked or snap.axes[joint].lock_pending:
                self._set_lock(joint, False)
        for attempt in range(1, self.cfg.enable_attempts + 1):
            # retried: a transient bus error (an SDO timeout on a loaded machine) leaves the
            # axis part-way along the CiA 402 state machine; ENABLE again continues from there
            snap = self._drive()
            need = [j for j in JOINTS if not snap.axes[j].enabled]
            if not need:
                break
            reply = self.rig.drive_command("enable", need)
            if reply.ok:
                break
            if attempt == self.cfg.enable_attempts:
                raise Aborted(f"enable drives failed: {reply.message}")
            self._emit(message=f"enable failed ({reply.message}); retrying")
            self._wait(0.5, "waiting before retrying ENABLE", _P_PREFLIGHT, _P_PREFLIGHT)
        self._wait_for(lambda s: all(s.axes[j].enabled for j in JOINTS),
                       self.cfg.enable_timeout, "both drives enabled")
        try:
            move = self.planner.move_to(self._positions(), exp.start_theta, exp.build,
                                        exp.sample_rate)
        except PlanError as exc:
            raise Aborted(str(exc)) from exc
        if move is not None:
            self._run_motion(move, "moving to the start pose", _P_PREFLIGHT, _P_MOVE)
        start_q = self.planner.q_of(exp.start_theta)
        moved_at = self.rig.now()

        def error(s: DriveSnapshot) -> float:
            return max(abs(s.axes[j].position - float(q)) for j, q in zip(JOINTS, start_q,
                                                                          strict=True))

        # drive/state is 20 Hz and may lag under load: wait for a fresh one within tolerance
        try:
            self._wait_for(lambda s: s.received > moved_at
                           and error(s) <= self.cfg.position_tolerance,
                           self.cfg.settle_timeout, "the start pose")
        except Aborted as exc:
            if not exc.reason.startswith("timed out"):
                raise
            raise Aborted(f"start pose not reached: {error(self._drive()):.4f} rad off "
                          f"(tolerance {self.cfg.position_tolerance:g} rad)") from exc
        k = exp.dof - 1
        if abs(float(motion.q[0, 0]) - float(start_q[k])) > 1e-6:
            raise Aborted("internal: the planned profile does not start at the start pose")

    def _tare(self, exp: Experiment) -> dict[str, Any]:
        self._emit(State.TARING, "waiting for the rig to be at rest", _P_LOCK)
        # the load-cell node refuses to tare while joint_states show motion
        self._wait_for(lambda s: all(abs(s.axes[j].velocity) < self.cfg.rest_velocity
                                     for j in JOINTS), self.cfg.settle_timeout,
                       f"the rig at rest (|velocity| < {self.cfg.rest_velocity:g} rad/s)")
        # the tare averages the newest window of samples, which lies in the past: let it fill
        # at rest first (else it holds the end of the move and its ringing), and give every
        # retry a fresh window
        window = exp.tare_duration or self.cfg.default_tare_window
        self._wait(window, "letting the tare window fill at rest", _P_LOCK, _P_LOCK)
        for attempt in range(1, self.cfg.tare_attempts + 1):
            self._emit(message="taring the load cells")
            reply = self.rig.tare(exp.tare_duration)
            if reply.ok:
                break
            if attempt == self.cfg.tare_attempts:  # e.g. "refused: the rig is moving"
                raise Aborted(f"tare failed: {reply.message}")
            self._wait(window, f"tare refused ({reply.message}); retrying", _P_LOCK, _P_LOCK)
        self.check()
        return {"message": reply.message, **reply.data}

    def metadata(self, exp: Experiment, motion: Motion, run_id: str, rep: int,
                 tare: dict[str, Any]) -> dict[str, Any]:
        """What the recorder stores with the bag (the analysis reads dof, build, kind, profile)."""
        profile: dict[str, Any] = {
            "mode": "chirp" if exp.kind == "sweep" else "single_actuator",
            "dof": exp.dof,
            "build": exp.build,
            "start_theta": [float(x) for x in exp.start_theta],
            "start_theta_deg": [round(math.degrees(x), 6) for x in exp.start_theta],
            "sample_rate": exp.sample_rate,
            "start_time_s": self.cfg.pre_roll,
        }
        if exp.kind == "sweep":
            profile.update(chirp_f0=exp.chirp_f0, chirp_f1=exp.chirp_f1,
                           chirp_duration=exp.chirp_duration,
                           chirp_amplitude=exp.chirp_amplitude)
            target = None
        else:
            assert exp.goal_theta is not None
            profile.update(goal_theta=[float(x) for x in exp.goal_theta],
                           goal_theta_deg=[round(math.degrees(x), 6) for x in exp.goal_theta],
                           max_velocity=exp.max_velocity, max_acceleration=exp.max_acceleration,
                           max_jerk=exp.max_jerk)
            target = exp.peak_tip_accel_g
        profile["peak_tip_accel_g"] = (float(target) if target is not None
                                       else round(motion.peak_tip_accel_g, 4))
        return {
            "campaign": exp.campaign,
            "run_id": run_id,
            "experiment": exp.run_id,
            "dof": exp.dof,
            "build": exp.build,
            "kind": exp.kind,
            "peak_tip_accel_g": profile["peak_tip_accel_g"],
            "repetition": rep,
            "repetitions": exp.repetitions,
            "moving_joint": exp.moving_joint,
            "locked_joint": exp.idle_joint,
            "settle_time": exp.settle_time,
            "profile": profile,
            "planned": motion.summary(),
            "tare": tare,
            "plan_entry": exp.plan_entry,
            "notes": exp.notes,
            "sequencer": asdict(self.cfg),
            **({"simulated_plant": self._extra} if self._extra else {}),
        }

    def _repetition(self, exp: Experiment, motion: Motion, rep: int, run_id: str,
                    tare: dict[str, Any]) -> None:
        span = (_P_REPS - _P_TARE) / exp.repetitions
        p0 = _P_TARE + span * (rep - 1)
        total = self.cfg.pre_roll + motion.duration + exp.settle_time + self.cfg.flush_time
        f_pre = self.cfg.pre_roll / total
        f_run = (self.cfg.pre_roll + motion.duration) / total
        self.repetition = rep
        self._emit(State.RECORDING, f"starting the recording {run_id}", p0)
        meta = yaml.safe_dump(self.metadata(exp, motion, run_id, rep, tare), sort_keys=False)
        reply = self._call(self.rig.start_recording(exp.campaign, run_id, meta),
                           "recorder/start")
        self._recording = reply.bag_path or run_id
        self._wait(self.cfg.pre_roll, "recording at rest before the motion", p0,
                   p0 + span * f_pre)
        self._emit(State.RUNNING, f"running the {exp.kind} on {exp.moving_joint}")
        self._run_motion(motion, f"the {exp.kind} on {exp.moving_joint}", p0 + span * f_pre,
                         p0 + span * f_run)
        self._emit(State.SETTLING, f"settling {exp.settle_time:g} s")
        self._wait(exp.settle_time + self.cfg.flush_time, "settling", p0 + span * f_run,
                   p0 + span)
        self._await_loadcell_data(self.rig.now() - self.cfg.flush_time)
        self._emit(State.STOPPING, "closing the bag")
        bag = self._recording
        self.check()
        self._recording = None
        self._call(self.rig.stop_recording("completed"), "recorder/stop")
        self.bag_paths.append(bag)
        if rep < exp.repetitions:
            try:
                back = self.planner.return_move(exp, self._positions(), exp.sample_rate)
            except PlanError as exc:
                raise Aborted(str(exc)) from exc
            if back is not None:
                self._run_motion(back, "returning to the start pose", p0 + span, p0 + span)

    # --- the run -----------------------------------------------------------------------------
    def run(self, exp: Experiment) -> Outcome:
        """Execute ``exp``; never raises for rig faults (they give an aborted :class:`Outcome`)."""
        self.repetitions = max(1, int(exp.repetitions or 1))
        done = 0
        try:
            self._extra = self._extra_metadata() if self._extra_metadata else None
            motion = self._preflight(exp)
            self._move_to_start(exp, motion)
            self._emit(State.LOCKING, f"locking {exp.idle_joint}", _P_MOVE)
            self._set_lock(exp.idle_joint, True)
            tare = self._tare(exp)
            self._emit(progress=_P_TARE)
            for rep, run_id in enumerate(exp.run_ids(), start=1):
                self._repetition(exp, motion, rep, run_id, tare)
                done = rep
            self._emit(State.UNLOCKING, f"unlocking {exp.idle_joint}", _P_REPS)
            self._set_lock(exp.idle_joint, False)
        except Aborted as exc:
            return self._abort(exc.reason, done)
        self._emit(State.DONE, f"done: {done} repetition(s)", 1.0)
        return Outcome(True, f"completed {done} repetition(s) of {exp.run_id}",
                       list(self.bag_paths), done, State.DONE)

    def _abort(self, reason: str, done: int) -> Outcome:
        """Safe stop: cancel the motion and wait for the drive master's controlled stop to end
        it (a planned ramp to rest), then disable; a quick stop only when the cancel could not
        be sent or did not end in :data:`STOP_WAIT_S`. Then the bag is closed with the
        reason."""
        notes = []
        stopped = True
        if self._profile is not None:
            handle, self._profile = self._profile, None
            try:
                handle.cancel()
                until = self.rig.now() + STOP_WAIT_S
                while not handle.done() and self.rig.now() < until:
                    self.rig.wait(self.cfg.poll_period)
                stopped = handle.done()
                if not stopped:
                    notes.append(f"the controlled stop did not end in {STOP_WAIT_S:g} s")
            except Exception as exc:
                notes.append(f"profile cancel failed: {exc}")
                stopped = False
        if self._moved:
            command = "disable" if stopped else "quick_stop"
            try:
                reply = self.rig.drive_command(command, list(JOINTS))
                if not reply.ok:
                    notes.append(f"{command.replace('_', ' ')} failed: {reply.message}")
            except Exception as exc:
                notes.append(f"{command.replace('_', ' ')} failed: {exc}")
        if self._recording is not None:
            bag, self._recording = self._recording, None
            try:
                reply = self.rig.stop_recording(f"aborted: {reason}")
                if not reply.ok:
                    notes.append(f"recorder/stop failed: {reply.message}")
            except Exception as exc:
                notes.append(f"recorder/stop failed: {exc}")
            self.bag_paths.append(bag)
        refused = not self._moved
        message = reason if reason.startswith("refused") else f"aborted: {reason}"
        message += f" ({'; '.join(notes)})" if notes else ""
        self._emit(State.ABORTED, message)
        return Outcome(False, message, list(self.bag_paths), done, State.ABORTED, refused)
