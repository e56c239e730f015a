"""Start project executables as real processes on a private ROS domain and talk to them over DDS.

Each test gets its own ``ROS_DOMAIN_ID`` and localhost-only discovery, so tests never see each
other. Processes are started the way ``ros2 run`` starts them (resolved through the ament index),
their output goes to one log file per process, and everything is stopped at teardown. Waiting is
always "poll until a condition holds or a timeout expires" - never a fixed sleep.
"""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ament_index_python.packages import get_package_prefix
from rclpy.node import Node

from superb_common import NodeRunner, spin_for

_DOMAIN_COUNTER = itertools.count()


def allocate_domain_id() -> int:
    """A domain id in 1..101 (the ids whose ports Linux's default ephemeral range leaves free)
    that differs between tests of one run and, likely, between runs."""
    base = os.getpid() % 97
    return 1 + (base + 7 * next(_DOMAIN_COUNTER)) % 101


def resolve_executable(package: str, executable: str) -> Path:
    """The file `ros2 run PACKAGE EXECUTABLE` would run."""
    path = Path(get_package_prefix(package)) / "lib" / package / executable
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise FileNotFoundError(f"no executable {executable!r} in package {package!r} ({path})")
    return path


class WaitTimeout(AssertionError):
    """A condition did not hold within its timeout."""


def wait_until(
    condition: Callable[[], Any], timeout: float, what: str,
    spin: Callable[[float], None] | None, poll: float = 0.02,
) -> Any:
    """Poll ``condition`` (spinning the test node between polls, or sleeping ``poll`` s when
    there is no node to spin) until truthy or timeout."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise WaitTimeout(f"timed out after {timeout:.1f} s waiting for {what}")
        if spin is not None:
            spin(min(0.05, remaining))
        else:
            time.sleep(min(poll, remaining))


@dataclass
class ManagedProcess:
    """A project executable started by the harness."""

    name: str
    popen: subprocess.Popen
    log_path: Path
    #: stopped or killed on purpose: its exit does not fail the graph's waits
    expected_exit: bool = False

    def alive(self) -> bool:
        return self.popen.poll() is None

    def log_text(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def write_stdin(self, text: str) -> None:
        """Type ``text`` into the process' standard input (started with ``stdin_pipe``)."""
        assert self.popen.stdin is not None, "started without stdin_pipe"
        self.popen.stdin.write(text.encode())
        self.popen.stdin.flush()

    def send_signal(self, sig: int) -> None:
        if self.alive():
            os.killpg(self.popen.pid, sig)

    def wait(self, timeout: float) -> int:
        return self.popen.wait(timeout=timeout)

    def stop(self, timeout: float = 10.0) -> int | None:
        """SIGINT, then SIGTERM, then SIGKILL; returns the exit code."""
        for sig, grace in ((signal.SIGINT, timeout), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if not self.alive():
                break
            try:
                os.killpg(self.popen.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.popen.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                continue
        return self.popen.poll()


@dataclass
class RosGraph:
    """One test's private ROS graph: child processes plus an in-process test node."""

    domain_id: int
    log_dir: Path
    env: dict[str, str]
    processes: list[ManagedProcess] = field(default_factory=list)
    _runner: NodeRunner | None = None
    _node: Node | None = None
    _executor: Any = None

    # --- processes -------------------------------------------------------------------------------
    def start(
        self,
        package: str,
        executable: str,
        *args: str,
        ros_args: list[str] | None = None,
        name: str | None = None,
        extra_env: dict[str, str] | None = None,
        stdin_pipe: bool = False,
        prefix: Sequence[str] = (),
    ) -> ManagedProcess:
        """Start ``ros2 run package executable args`` (plus ``--ros-args ros_args``).

        ``stdin_pipe`` gives the process a pipe as standard input (``proc.write_stdin``, a
        scripted operator); otherwise it reads from /dev/null. ``prefix`` goes before the
        command (e.g. ``ip netns exec NAME``, tests/harness/netns.py)."""
        exe = resolve_executable(package, executable)
        cmd = [*prefix, str(exe), *args]
        if ros_args:
            cmd += ["--ros-args", *ros_args]
        label = name or executable
        log_path = self.log_dir / f"{len(self.processes):02d}-{label}.log"
        log_file = open(log_path, "wb")  # noqa: SIM115 - closed with the process
        env = dict(self.env, **(extra_env or {}))
        popen = subprocess.Popen(
            cmd, stdout=log_file, stderr=subprocess.STDOUT, env=env, start_new_session=True,
            stdin=subprocess.PIPE if stdin_pipe else subprocess.DEVNULL,
        )
        log_file.close()
        proc = ManagedProcess(label, popen, log_path)
        self.processes.append(proc)
        return proc

    def run(self, package: str, executable: str, *args: str, timeout: float = 60.0,
            prefix: Sequence[str] = (), input: str | None = None
            ) -> subprocess.CompletedProcess:
        """Run an executable to completion on this graph's domain, capturing its output;
        ``input`` is its standard input (else /dev/null), e.g. :func:`scripted_operator`."""
        exe = resolve_executable(package, executable)
        return subprocess.run(
            [*prefix, str(exe), *args], env=self.env, capture_output=True, text=True,
            timeout=timeout, check=False,
            **({"input": input} if input is not None else {"stdin": subprocess.DEVNULL}),
        )

    # --- the test's own node ---------------------------------------------------------------------
    @property
    def node(self) -> Node:
        if self._node is None:
            # a runner of its own: private context on this graph's domain, ordered shutdown
            self._runner = NodeRunner(executor="single", private_context=True,
                                      handle_signals=False, domain_id=self.domain_id).open()
            self._node = self._runner.add(Node(f"test_probe_{os.getpid()}",
                                               context=self._runner.context))
            self._executor = self._runner.executor
        return self._node

    def spin_for(self, seconds: float) -> None:
        """Process callbacks of the test node for about ``seconds``."""
        self.node  # noqa: B018  (creates the node and its executor on first use)
        spin_for(self._executor, seconds)

    def wait_until(self, condition: Callable[[], Any], timeout: float, what: str) -> Any:
        """Spin the test node until ``condition()`` is truthy; also fail early if a child died."""

        def check() -> Any:
            dead = [p for p in self.processes if not p.alive() and not p.expected_exit
                    and p.popen.returncode not in (0,)]
            if dead:
                p = dead[0]
                raise AssertionError(
                    f"process {p.name} exited with {p.popen.returncode} while waiting for {what}:\n"
                    + p.log_text()[-3000:]
                )
            return condition()

        return wait_until(check, timeout, what, self.spin_for)

    def wait_for_topic(self, topic: str, timeout: float = 20.0) -> None:
        """Wait until some other participant publishes ``topic``."""
        node = self.node
        name = topic if topic.startswith("/") else "/" + topic
        self.wait_until(
            lambda: node.count_publishers(name) > 0, timeout, f"a publisher on {name}"
        )

    def wait_for_service(self, client: Any, timeout: float = 20.0) -> None:
        self.wait_until(client.service_is_ready, timeout, f"service {client.srv_name}")

    def wait_for_action_server(self, action_client: Any, timeout: float = 20.0) -> None:
        self.wait_until(
            action_client.server_is_ready, timeout, "action server"
        )

    def wait_future(self, future: Any, timeout: float, what: str) -> Any:
        """Spin until an rclpy future is done; return its result."""
        self.wait_until(future.done, timeout, what)
        exc = future.exception()
        if exc is not None:
            raise exc
        return future.result()

    def call(self, client: Any, request: Any, timeout: float = 20.0) -> Any:
        """Call a service (waiting for it first) and return the response."""
        self.wait_for_service(client, timeout)
        future = client.call_async(request)
        return self.wait_future(future, timeout, f"response of {client.srv_name}")

    # --- teardown --------------------------------------------------------------------------------
    def close(self) -> None:
        for proc in reversed(self.processes):
            proc.stop()
        if self._runner is not None:
            self._runner.close()
            self._runner = self._node = self._executor = None

    def logs(self) -> str:
        return "\n".join(
            f"----- {p.name} (exit {p.popen.poll()}) -----\n{p.log_text()[-6000:]}"
            for p in self.processes
        )


SCRIPTED_OPERATOR = "scripted-operator"  # who a scripted operator says confirmed a lock


def scripted_operator(answers: int = 500) -> str:
    """The standard input of a scripted operator for ``run_experiment`` or ``campaign``: one
    line per lock prompt, naming who confirms (the prompt path a person uses; accepted only on
    a simulated drive bus)."""
    return f"{SCRIPTED_OPERATOR}\n" * answers


def graph_environment(domain_id: int, log_dir: Path) -> dict[str, str]:
    """Environment for child processes: private domain, localhost-only, logs in the checkout."""
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(domain_id),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        ROS_LOG_DIR=str(log_dir / "ros"),
        PYTHONUNBUFFERED="1",
        RCUTILS_LOGGING_BUFFERED_STREAM="0",
    )
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.pop("ROS_STATIC_PEERS", None)
    return env
