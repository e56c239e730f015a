"""The lifecycle (managed node) machinery shared by drive_node and loadcell_node.

:class:`ManagedDriver` is an ``rclpy.lifecycle`` node with three additions:

- **Serialised, checked transitions.** Every transition (a request on the standard
  ``<node>/change_state`` service, or one the node triggers itself) runs under one lock; a
  request for a transition that the current state does not have is refused with a log line
  (rclpy would raise in the service callback). The lifecycle services are in a reentrant
  callback group, so ``get_state`` answers while a transition runs (it reports e.g.
  ``configuring``).
- **Bring-up with retries** (:meth:`ManagedDriver.bring_up`): a thread of its own, never the
  executor, configures and activates the node, retrying ``configure`` every
  ``retry_period`` s while the hardware is absent (each attempt is bounded by the driver's own
  timeouts and logs why it failed). Between attempts the node is ``unconfigured``: a
  ``shutdown`` (or any other external transition request, which hands the node over to its
  manager) ends the retrying.
- **Recovery** (:meth:`ManagedDriver.recover`): deactivate, cleanup, then the bring-up (configure
  with retries, activate), the same transitions an operator or the bring-up command sends.

Subclasses implement :meth:`configure_hardware` and friends (below) instead of the raw
``on_*`` callbacks; an exception in one is logged and counts as a failure, which leaves the node
unconfigured with the hardware released.

The transitions themselves run through rclpy's public API (``trigger_*`` and the ``on_*``
hooks). What rclpy does not offer publicly (the current state, the available transitions, a
say in its ``change_state`` service) is taken in one function, :func:`take_over_change_state`,
the only use of rclpy's private lifecycle members; ``test/lifecycle/test_managed.py`` pins it
to the rclpy versions in :data:`RCLPY_TESTED`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import lifecycle_msgs.srv
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.lifecycle import LifecycleNodeMixin, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE
#: s an external transition request waits for a running one (a configure attempt) to end
TRANSITION_WAIT_S = 30.0
#: rclpy versions whose private lifecycle members :func:`take_over_change_state` is tested with
RCLPY_TESTED = ("7.1.5",)

ChangeStateHandler = Callable[[lifecycle_msgs.srv.ChangeState.Request,
                               lifecycle_msgs.srv.ChangeState.Response],
                              lifecycle_msgs.srv.ChangeState.Response]


@dataclass(frozen=True)
class StateMachineView:
    """Read access to a lifecycle node's state machine, and rclpy's own change_state handler.

    ``current()``: (id, label) of the current state; ``transitions()``: (id, label) of the
    transitions it has; ``serve_change_state``: rclpy's handler of the ``change_state`` service
    (runs the requested transition)."""

    current: Callable[[], tuple[int, str]]
    transitions: Callable[[], list[tuple[int, str]]]
    serve_change_state: ChangeStateHandler


def take_over_change_state(node: LifecycleNodeMixin, handler: ChangeStateHandler
                           ) -> StateMachineView:
    """Route ``node``'s ``change_state`` service to ``handler`` and return a view of its state
    machine; the one place that uses rclpy's private lifecycle members.

    Why: ``rclpy.lifecycle.LifecycleNodeMixin`` (rclpy 7.1, Jazzy) has no public read of the
    current state or of the available transitions, and its ``change_state`` service runs a
    request at once on the executor thread: a request for a transition the state does not have
    (e.g. ``activate`` while the node's own bring-up is ``configuring``) raises ``RCLError``
    out of the service callback, and a valid one would run beside a transition of the node's
    own. ``handler`` serialises and checks the request, then calls ``serve_change_state``.
    Raises AttributeError when rclpy's members are not there (an rclpy version this was not
    written for: see :data:`RCLPY_TESTED`).
    """
    machine = node._state_machine
    service = node._service_change_state
    serve: ChangeStateHandler = service.callback
    service.callback = handler

    def current() -> tuple[int, str]:
        state_id, label = machine.current_state
        return int(state_id), str(label)

    def transitions() -> list[tuple[int, str]]:
        return [(int(t[0]), str(t[1])) for t in machine.available_transitions]

    return StateMachineView(current, transitions, serve)


class ManagedDriver(LifecycleNodeMixin, Node):
    """A lifecycle node whose transitions are serialised, checked, and may be retried."""

    def __init__(self, node_name: str, **kwargs: Any) -> None:
        Node.__init__(self, node_name, **kwargs)
        LifecycleNodeMixin.__init__(self, callback_group=ReentrantCallbackGroup())
        self._transition_lock = threading.Lock()
        self._machine = take_over_change_state(self, self._on_change_state)
        self._bringup_stop = threading.Event()
        self._bringup: threading.Thread | None = None
        self.attempts = 0  # configure attempts of the current bring-up

    # --- to implement ----------------------------------------------------------------------------
    def configure_hardware(self) -> str | None:
        """Open the device and configure it; None on success, else why not (released)."""
        raise NotImplementedError

    def activate_hardware(self) -> str | None:
        """Start streaming / SYNC / publishing; None on success, else why not."""
        raise NotImplementedError

    def deactivate_hardware(self) -> None:
        """Stop motion and publishing; the device stays configured."""
        raise NotImplementedError

    def release_hardware(self) -> None:
        """Close the device (cleanup, shutdown, errors). Idempotent."""
        raise NotImplementedError

    # --- state -----------------------------------------------------------------------------------
    @property
    def lifecycle_state(self) -> str:
        """The current state's label: unconfigured, inactive, active, finalized, or a
        transition state (configuring, ...)."""
        return self._machine.current()[1]

    def refusal(self) -> str | None:
        """Why a motion or data request is refused now (None when active)."""
        state = self.lifecycle_state
        if state == "active":
            return None
        return (f"refused: {self.get_name()} is {state}, not active (bring it up: configure, "
                "activate)")

    # --- transitions -----------------------------------------------------------------------------
    def transition(self, label: str, *, wait: float = 0.0) -> bool:
        """Run the transition ``label`` (configure, activate, deactivate, cleanup, shutdown) if
        the current state has it; True when it succeeded. ``wait``: s to wait for a running
        transition to end first (0: refuse at once)."""
        lock = self._transition_lock
        if not (lock.acquire(timeout=wait) if wait > 0 else lock.acquire(blocking=False)):
            self.get_logger().warning(f"{label} refused: another transition is running")
            return False
        try:
            return self._transition_locked(label)
        finally:
            self._transition_lock.release()

    def _available(self) -> set[str]:
        return {label for _id, label in self._machine.transitions()}

    def _transition_locked(self, label: str) -> bool:
        if label not in self._available():
            self.get_logger().warning(f"{label} refused: not a transition of state "
                                      f"{self.lifecycle_state}")
            return False
        trigger: dict[str, Callable[[], Any]] = {
            "configure": self.trigger_configure, "activate": self.trigger_activate,
            "deactivate": self.trigger_deactivate, "cleanup": self.trigger_cleanup,
            "shutdown": self.trigger_shutdown}
        return bool(trigger[label]() == SUCCESS)

    def _on_change_state(self, req: lifecycle_msgs.srv.ChangeState.Request,
                         resp: lifecycle_msgs.srv.ChangeState.Response
                         ) -> lifecycle_msgs.srv.ChangeState.Response:
        """The change_state service: an external manager takes over (the node's own bring-up
        ends), waits for a running transition, refuses one the state does not have."""
        self._bringup_stop.set()
        if not self._transition_lock.acquire(timeout=TRANSITION_WAIT_S):
            self.get_logger().warning("change_state refused: a transition is still running")
            resp.success = False
            return resp
        try:
            label = req.transition.label
            if not label:
                by_id = dict(self._machine.transitions())
                label = by_id.get(req.transition.id, f"transition {req.transition.id}")
            if label not in self._available():
                self.get_logger().warning(f"{label} refused: not a transition of state "
                                          f"{self.lifecycle_state}")
                resp.success = False
                return resp
            return self._machine.serve_change_state(req, resp)
        finally:
            self._transition_lock.release()

    # --- bring-up and recovery -------------------------------------------------------------------
    def bring_up(self, retry_period: float, *, recover_first: bool = False) -> None:
        """Configure (retried every ``retry_period`` s) and activate, in a thread of its own;
        with ``recover_first``, deactivate and clean up first. A bring-up already running is
        left alone."""
        if self._bringup is not None and self._bringup.is_alive():
            return
        self._bringup_stop = threading.Event()
        self._bringup = threading.Thread(
            target=self._bring_up, args=(retry_period, recover_first, self._bringup_stop),
            name=f"{self.get_name()}-bringup", daemon=True)
        self._bringup.start()

    def recover(self, retry_period: float) -> None:
        """Deactivate, cleanup, configure (retried), activate: after a drive reboot or a DAQ
        that dropped out. Nothing moves: the axes come back disabled."""
        self.get_logger().warning("recovering: deactivate, cleanup, configure, activate")
        self.bring_up(retry_period, recover_first=True)

    def stop_bring_up(self) -> None:
        """End the node's own bring-up or recovery (between two attempts)."""
        self._bringup_stop.set()
        thread = self._bringup
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=TRANSITION_WAIT_S)

    def stop(self) -> None:
        """End the bring-up and release the hardware (:meth:`release_hardware`: drive_node runs
        its stop to rest first). Idempotent; the node stays valid until destroyed (process exit:
        the runner's stop callbacks)."""
        self.stop_bring_up()
        with self._transition_lock:
            self.release_hardware()

    def destroy_node(self) -> None:
        self.stop()
        super().destroy_node()

    def _bring_up(self, retry_period: float, recover_first: bool, stop: threading.Event) -> None:
        self.attempts = 0
        if recover_first:
            for label in ("deactivate", "cleanup"):
                with self._transition_lock:
                    if stop.is_set():
                        return
                    if label in self._available():
                        self._transition_locked(label)
        while not stop.is_set():
            with self._transition_lock:
                if stop.is_set():
                    return
                state = self.lifecycle_state
                if state in {"active", "finalized"}:
                    return
                if state == "inactive":
                    if self._transition_locked("activate"):
                        return
                elif state == "unconfigured":
                    self.attempts += 1
                    started = time.monotonic()
                    if self._transition_locked("configure"):
                        continue  # activate next, at once
                    took = time.monotonic() - started
                    self.get_logger().warning(
                        f"configure attempt {self.attempts} failed after {took:.1f} s; "
                        f"retrying every {retry_period:g} s (hardware absent?)")
            stop.wait(retry_period)

    # --- lifecycle callbacks ---------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            reason = self.configure_hardware()
        except Exception as exc:  # any failure: released, reported, retried
            reason = f"{type(exc).__name__}: {exc}"
        if reason is None:
            self.get_logger().info("configured")
            return SUCCESS
        self.release_hardware()
        self.get_logger().warning(f"configure failed: {reason}")
        return FAILURE

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            reason = self.activate_hardware()
        except Exception as exc:
            reason = f"{type(exc).__name__}: {exc}"
        if reason is None:
            self.get_logger().info("active")
            return SUCCESS
        self.get_logger().warning(f"activate failed: {reason}")
        return FAILURE

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.deactivate_hardware()
        self.get_logger().info("inactive")
        return SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.release_hardware()
        self.get_logger().info("cleaned up (hardware released)")
        return SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if state.label == "active":
            self.deactivate_hardware()
        self.release_hardware()
        self.get_logger().info("shut down")
        return SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.release_hardware()
        self.get_logger().error(f"error in a transition from {state.label}: hardware released, "
                                "unconfigured")
        return SUCCESS
