"""drive_node's requests: the ``drive/command`` and ``drive/set_lock`` services and the
``drive/run_profile`` action, each refused with the reason unless the node is active.

:class:`DriveRequests` is a mixin of :class:`superb_drivers.drive_node.node.DriveNode`: it reads
the node's master, lifecycle refusal and lock settings (declared below) and converts the
requests for the master (``DriveMasterFront``); the safety checks are the master's.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from superb_drivers.drive.confirmation import SIMULATION_CONFIRMER, lock_refusal
from superb_drivers.drive.front import DriveMasterFront
from superb_drivers.drive.limits import TrajectoryRejected, resample
from superb_drivers.drive.master import DriveError
from superb_msgs.action import RunProfile
from superb_msgs.srv import DriveCommand, SetAxisLock

__all__ = ["DriveRequests"]


class DriveRequests:
    """The service and action callbacks of drive_node (mixed into the node class)."""

    master: DriveMasterFront | None
    period: float  # s, one SYNC cycle
    auto_confirm: bool
    simulated_bus: bool
    lock_confirmed_by: dict[str, str]

    if TYPE_CHECKING:  # provided by the node (ManagedDriver, rclpy Node), not defined here
        def refusal(self) -> str | None: ...
        def get_name(self) -> str: ...
        def get_logger(self) -> Any: ...
        def _remember_locks(self) -> None: ...
    def _active_master(self) -> tuple[DriveMasterFront | None, str]:
        """The master while active, else None and why the request is refused."""
        refusal = self.refusal()
        master = self.master
        if refusal is None and master is not None:
            return master, ""
        return None, refusal or f"refused: {self.get_name()} has no configured drives"

    def _on_command(self, req: DriveCommand.Request, res: DriveCommand.Response
                    ) -> DriveCommand.Response:
        master, refusal = self._active_master()
        if master is None:
            res.success, res.message = False, refusal
            self.get_logger().warning(f"drive/command {req.command} {refusal}")
            return res
        try:
            res.message = master.command(int(req.command), list(req.joint_names))
            res.success = True
        except DriveError as exc:
            res.success, res.message = False, str(exc)
        self.get_logger().info(f"drive/command {req.command}: {res.message}")
        return res

    def _on_lock(self, req: SetAxisLock.Request, res: SetAxisLock.Response
                 ) -> SetAxisLock.Response:
        master, refusal = self._active_master()
        if master is None:
            res.success, res.message = False, refusal
            self.get_logger().warning(f"drive/set_lock {req.joint_name} {refusal}")
            return res
        confirmed = bool(req.confirmed) or self.auto_confirm
        who = str(req.confirmed_by).strip() if req.confirmed else (
            SIMULATION_CONFIRMER if confirmed else "")
        unconfirmed = lock_refusal(self.simulated_bus, confirmed, who)
        if unconfirmed is not None:
            res.success, res.message = False, unconfirmed
            self.get_logger().warning(f"drive/set_lock {req.joint_name} {req.lock}: "
                                      f"{unconfirmed}")
            return res
        who = who or ("(not named)" if confirmed else "")  # (a simulated bus)
        try:
            res.message = master.set_lock(req.joint_name, bool(req.lock), confirmed)
            res.success = True
        except DriveError as exc:
            res.success, res.message = False, str(exc)
        self._remember_locks()
        what = "lock" if req.lock else "unlock"
        if res.success and confirmed:
            self.lock_confirmed_by[req.joint_name] = who
            self.get_logger().info(f"drive/set_lock {req.joint_name} {what} confirmed by "
                                   f"{who}: {res.message}")
        else:
            self.get_logger().info(f"drive/set_lock {req.joint_name} {what}: {res.message}")
        return res

    def _execute(self, goal_handle: Any) -> RunProfile.Result:
        traj_msg = goal_handle.request.trajectory
        result = RunProfile.Result()
        master, refusal = self._active_master()
        if master is None:
            self.get_logger().warning(f"profile {refusal}")
            goal_handle.abort()
            result.success, result.message = False, refusal
            return result
        try:
            names = list(traj_msg.joint_names)
            pts = traj_msg.points
            times = [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in pts]
            if any(len(p.positions) != len(names) for p in pts):
                raise TrajectoryRejected("every point needs one position per joint name")
            efforts = [list(p.effort) for p in pts]
            has_ff = any(efforts)
            if has_ff and any(len(e) != len(names) for e in efforts):
                raise TrajectoryRejected("effort must be empty or one value per joint in every "
                                         "point")
            traj = resample(names, times, np.array([list(p.positions) for p in pts]),
                            np.array(efforts) if has_ff else None, self.period)
            run = master.start_profile(traj)
        except (TrajectoryRejected, ValueError) as exc:
            self.get_logger().warning(f"profile refused: {exc}")
            goal_handle.abort()
            result.success, result.message = False, f"refused: {exc}"
            return result
        self.get_logger().info(f"profile started: {traj.samples} samples on {names}")
        feedback = RunProfile.Feedback()
        while not run.done.wait(0.05):
            if goal_handle.is_cancel_requested:
                master.cancel_profile(run)
            feedback.progress = float(run.progress)
            feedback.tracking_error = float(run.tracking_error)
            feedback.samples_sent = int(run.samples_sent)
            goal_handle.publish_feedback(feedback)
        result.success = run.success
        result.message = run.message
        result.max_tracking_error = float(run.max_tracking_error)
        result.samples_sent = int(run.samples_sent)
        if goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif run.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        self.get_logger().info(f"profile finished: {run.message} (max tracking error "
                               f"{run.max_tracking_error:.2e} rad)")
        return result
