"""The node runner: signals, spinning, ordered shutdown (in-process), and a real executable's
clean exit on SIGINT / SIGTERM (over DDS)."""

from __future__ import annotations

import os
import signal
import time
from typing import Any

import pytest
from rclpy.node import Node

from superb_common import NodeRunner, SpinThread, StopSignal, make_executor, spin_until


def _runner() -> NodeRunner:
    # a private context, and pytest keeps its own SIGINT handler
    return NodeRunner(private_context=True, handle_signals=False, executor="single")


# --- StopSignal ------------------------------------------------------------------------------
def test_stop_signal_sets_the_flag_and_names_the_signal() -> None:
    before = signal.getsignal(signal.SIGTERM)
    first: list[str] = []
    with StopSignal(on_first=first.append) as stop:
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.event.wait(2.0)
        assert stop.names == ["SIGTERM"] and first == ["SIGTERM"]
    assert signal.getsignal(signal.SIGTERM) is before


def test_second_sigint_raises_unless_told_otherwise() -> None:
    with StopSignal() as stop:
        os.kill(os.getpid(), signal.SIGINT)
        assert stop.event.wait(2.0)
        with pytest.raises(KeyboardInterrupt):  # (the handler runs before os.kill returns)
            os.kill(os.getpid(), signal.SIGINT)
    with StopSignal(raise_on_second_sigint=False) as stop:
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGINT)
        assert stop.event.wait(2.0)
        assert stop.count == 2


# --- spinning --------------------------------------------------------------------------------
def test_spin_until_returns_when_the_condition_holds_and_times_out_otherwise() -> None:
    with _runner() as runner:
        node = runner.add(Node("spin_until_probe", context=runner.context))
        ticks: list[int] = []
        node.create_timer(0.01, lambda: ticks.append(1))
        assert runner.spin_until(lambda: len(ticks) >= 3, 5.0)
        t0 = time.monotonic()
        assert not runner.spin_until(lambda: False, 0.2)
        assert 0.2 <= time.monotonic() - t0 < 2.0
        # a condition that already holds costs no spin
        n = len(ticks)
        assert spin_until(runner.executor, lambda: True, 5.0)
        assert len(ticks) == n


def test_spin_stops_on_the_stop_flag_and_on_until() -> None:
    with _runner() as runner:
        node = runner.add(Node("spin_probe", context=runner.context))
        ticks: list[int] = []

        def tick() -> None:
            ticks.append(1)
            if len(ticks) == 5:
                runner.stop.set()

        node.create_timer(0.01, tick)
        runner.spin(period=0.02)
        assert len(ticks) == 5
        runner.spin(lambda: len(ticks) >= 8, stop_on_signal=False, period=0.02)
        assert len(ticks) == 8


def test_close_runs_stop_callbacks_then_destroys_nodes_then_exit_callbacks() -> None:
    order: list[str] = []
    runner = _runner()
    with runner:
        node = runner.add(Node("order_probe", context=runner.context))
        real_destroy = node.destroy_node

        def destroy() -> None:
            order.append("destroy")
            real_destroy()

        node.destroy_node = destroy  # type: ignore[method-assign]
        runner.at_stop(lambda: order.append("stop 1"))
        runner.at_stop(lambda: order.append("stop 2"))
        runner.at_exit(lambda: order.append("exit"))
        assert runner.context.ok()
    assert order == ["stop 2", "stop 1", "destroy", "exit"]
    assert not runner.context.ok()
    runner.close()  # idempotent
    assert order == ["stop 2", "stop 1", "destroy", "exit"]


def test_keyboard_interrupt_ends_the_block_quietly_other_errors_propagate() -> None:
    with _runner() as runner:
        raise KeyboardInterrupt
    assert not runner.context.ok()
    with pytest.raises(ValueError, match="boom"), _runner() as runner:
        raise ValueError("boom")
    assert not runner.context.ok()


def test_spin_thread_spins_until_closed() -> None:
    with _runner() as runner:
        node = Node("spin_thread_probe", context=runner.context)
        executor = make_executor("events", context=runner.context)
        executor.add_node(node)
        ticks: list[int] = []
        node.create_timer(0.01, lambda: ticks.append(1))
        spinner = SpinThread(executor, "probe").start()
        assert spin_until(runner.executor, lambda: len(ticks) >= 5, 5.0)
        spinner.close()
        n = len(ticks)
        runner.spin_until(lambda: False, 0.1)
        assert len(ticks) == n  # nothing spins the node any more
        node.destroy_node()


def test_unknown_executor_kind_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown executor kind"):
        make_executor("threads")  # type: ignore[arg-type]


# --- a real executable -----------------------------------------------------------------------
@pytest.mark.topic
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_executable_exits_cleanly_on_a_signal(ros_graph: Any, sig: int) -> None:
    from superb_msgs.srv import ForwardKinematics

    proc = ros_graph.start("superb_kinematics", "kinematics_node")
    client = ros_graph.node.create_client(ForwardKinematics, "kinematics/forward")
    ros_graph.wait_for_service(client, timeout=30.0)
    proc.expected_exit = True
    proc.send_signal(sig)
    assert proc.wait(timeout=15.0) == 0
    log = proc.log_text()
    assert "Traceback" not in log, log
