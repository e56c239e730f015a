"""How every Super-B executable starts, spins and stops its ROS nodes: one place for it.

- :class:`NodeRunner`: ``rclpy.init`` without rclpy's signal handler (a :class:`StopSignal`
  instead, see stop_signal.py), one executor, the nodes it owns, and an ordered shutdown: stop
  callbacks (threads, devices), executor shutdown, nodes destroyed, callbacks after that, then
  ``try_shutdown`` of the context. KeyboardInterrupt and ExternalShutdownException end the
  ``with`` block quietly.
- :func:`spin_until` / :func:`spin_for`: spin an executor until a condition holds or a time
  is up (clients, scripts, the tests' harness).
- :class:`SpinThread`: an executor spun in a thread of its own until closed.

Why ``spin_once`` in a loop everywhere: in Jazzy's rclpy 7.1 ``EventsExecutor.spin()`` fires no
timers and cannot be stopped from another thread, and a loop with a timeout is what lets a stop
flag end the spin. Why EventsExecutor is the default: rclpy's Single/MultiThreadedExecutor cost
1-2.5 ms of CPU per message, too much for 100-250 Hz topics; nodes that block in callbacks
(services calling services, actions) need the MultiThreadedExecutor.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any, Literal

import rclpy
from rclpy.context import Context
from rclpy.executors import (
    ExternalShutdownException,
    MultiThreadedExecutor,
    SingleThreadedExecutor,
)
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from superb_common.stop_signal import StopSignal

ExecutorKind = Literal["events", "multi", "single"]
SPIN_PERIOD_S = 0.1


def make_executor(kind: ExecutorKind = "events", *, context: Context | None = None,
                  num_threads: int | None = None) -> Any:
    """An executor of the given kind on ``context`` (the default context when None)."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if kind == "multi":
        return MultiThreadedExecutor(num_threads=num_threads, context=context)
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"unknown executor kind {kind!r} (events, multi, single)")


def spin_until(executor: Any, condition: Callable[[], Any], timeout: float, *,
               period: float = 0.05) -> bool:
    """Spin ``executor`` until ``condition()`` is truthy (True) or ``timeout`` s pass (False).

    The condition is checked before the first spin, so a condition that already holds costs no
    spin. Returns False at once when the executor's context is shut down.
    """
    deadline = time.monotonic() + timeout
    while not condition():
        remaining = deadline - time.monotonic()
        if remaining <= 0 or not executor.context.ok():
            return False
        executor.spin_once(timeout_sec=min(period, remaining))
    return True


def spin_for(executor: Any, seconds: float, *, period: float = 0.05) -> None:
    """Process callbacks of ``executor`` for about ``seconds``."""
    spin_until(executor, lambda: False, seconds, period=period)


class SpinThread:
    """``executor`` spun in a daemon thread of its own until :meth:`close`."""

    def __init__(self, executor: Any, name: str, *, period: float = SPIN_PERIOD_S) -> None:
        import threading

        self.executor = executor
        self._period = period
        self._closed = threading.Event()
        self._thread = threading.Thread(target=self._spin, name=name, daemon=True)

    def start(self) -> SpinThread:
        self._thread.start()
        return self

    def _spin(self) -> None:
        try:
            while not self._closed.is_set() and self.executor.context.ok():
                self.executor.spin_once(timeout_sec=self._period)
        except ExternalShutdownException:
            pass

    def close(self, timeout: float = 2.0) -> None:
        """Stop spinning (waits up to ``timeout`` s for a running callback), shut the executor
        down."""
        self._closed.set()
        if self._thread.is_alive():
            self._thread.join(timeout=timeout)
        self.executor.shutdown(timeout_sec=timeout)


class NodeRunner:
    """rclpy, signals, one executor and the nodes of a process, shut down in order.

    Typical main::

        with NodeRunner(argv, executor="multi", num_threads=4) as runner:
            node = runner.add(DriveNode())
            runner.at_stop(node.stop)
            runner.spin()
        return runner.exit_code

    ``private_context`` gives the runner a context of its own (a client script inside a test
    process, for example); ``handle_signals=False`` leaves the process' signal handlers alone
    (a node inside a test process: Ctrl-C stays pytest's). ``spin`` returns on a stop signal,
    when the context is shut down, or when ``until()`` holds.
    """

    def __init__(self, argv: Sequence[str] | None = None, *, executor: ExecutorKind = "events",
                 num_threads: int | None = None, private_context: bool = False,
                 raise_on_second_sigint: bool = True,
                 on_first_signal: Callable[[str], None] | None = None,
                 handle_signals: bool = True, domain_id: int | None = None) -> None:
        self._argv = list(argv) if argv is not None else None
        self._kind: ExecutorKind = executor
        self._num_threads = num_threads
        self._private = private_context
        self._domain_id = domain_id
        self._handle_signals = handle_signals
        self.stop = StopSignal(raise_on_second_sigint=raise_on_second_sigint,
                               on_first=on_first_signal)
        self.context: Context = Context() if private_context else rclpy.get_default_context()
        self.executor: Any = None
        self.exit_code = 0
        self._nodes: list[Node] = []
        self._at_stop: list[Callable[[], Any]] = []
        self._at_exit: list[Callable[[], Any]] = []
        self._open = False

    # --- life cycle ------------------------------------------------------------------------------
    def open(self) -> NodeRunner:
        """Install the stop signal, initialise rclpy on the context, create the executor."""
        if self._handle_signals:
            self.stop.__enter__()
        kwargs: dict[str, Any] = {}
        if self._domain_id is not None:
            kwargs["domain_id"] = self._domain_id
        rclpy.init(args=self._argv, context=self.context,
                   signal_handler_options=SignalHandlerOptions.NO, **kwargs)
        self._open = True
        self.executor = make_executor(self._kind, context=self.context,
                                      num_threads=self._num_threads)
        return self

    def close(self) -> None:
        """Stop callbacks (last registered first), executor shutdown, nodes destroyed (last added
        first), exit callbacks, context shut down, previous signal handlers back. Idempotent."""
        if not self._open:
            self.stop.__exit__()
            return
        self._open = False
        try:
            for fn in reversed(self._at_stop):
                fn()
            if self.executor is not None:
                self.executor.shutdown(timeout_sec=2.0)
            for node in reversed(self._nodes):
                node.destroy_node()
            for fn in reversed(self._at_exit):
                fn()
        finally:
            rclpy.try_shutdown(context=self.context)
            self.stop.__exit__()

    def __enter__(self) -> NodeRunner:
        return self.open()

    def __exit__(self, exc_type: type[BaseException] | None, *_: object) -> bool:
        self.close()
        return exc_type is not None and issubclass(
            exc_type, KeyboardInterrupt | ExternalShutdownException)

    # --- composition -----------------------------------------------------------------------------
    def add(self, node: Node, *, owned: bool = True) -> Any:
        """Add ``node`` to the executor; an owned node is destroyed at close. Returns the node."""
        self.executor.add_node(node)
        if owned:
            self._nodes.append(node)
        return node

    def at_stop(self, fn: Callable[[], Any]) -> None:
        """Call ``fn`` at close, before the executor shuts down (stop threads and devices)."""
        self._at_stop.append(fn)

    def at_exit(self, fn: Callable[[], Any]) -> None:
        """Call ``fn`` at close, after the executor shut down and the owned nodes are gone."""
        self._at_exit.append(fn)

    # --- spinning --------------------------------------------------------------------------------
    def ok(self) -> bool:
        return self._open and self.context.ok()

    def spin(self, until: Callable[[], bool] | None = None, *, stop_on_signal: bool = True,
             period: float = SPIN_PERIOD_S) -> None:
        """Spin until a stop signal (unless ``stop_on_signal`` is False), the context is shut
        down, or ``until()`` holds (checked after every turn)."""
        while self.ok() and not (stop_on_signal and self.stop.is_set()):
            self.executor.spin_once(timeout_sec=period)
            if until is not None and until():
                return

    def spin_until(self, condition: Callable[[], Any], timeout: float, *,
                   period: float = 0.05) -> bool:
        """:func:`spin_until` on this runner's executor (ignores the stop signal)."""
        return spin_until(self.executor, condition, timeout, period=period)
