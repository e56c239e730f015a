"""OperatorConsole: the scripts' lock prompts and confirmations (no ROS)."""

from __future__ import annotations

import io
import os
from collections.abc import Iterator

import pytest
from superb_experiments.sequencing.operator import (
    AUTO_CONFIRMER,
    OperatorConsole,
    default_operator,
    parse_lock_request,
)
from superb_experiments.sequencing.rig import OPERATOR_WAIT

FIT = OPERATOR_WAIT.format(joint="actuator_2", what="fitted") + ": 299 s left"
REMOVE = OPERATOR_WAIT.format(joint="actuator_2", what="removed") + ": 12 s left"


class Confirmations:
    def __init__(self, answer: tuple[bool, str] = (True, "ok")) -> None:
        self.calls: list[tuple[str, bool]] = []
        self.who: list[str] = []
        self.answer = answer

    def __call__(self, joint: str, lock: bool, confirmed_by: str) -> tuple[bool, str]:
        self.calls.append((joint, lock))
        self.who.append(confirmed_by)
        return self.answer


@pytest.fixture
def pipe() -> Iterator[tuple[io.TextIOWrapper, io.TextIOWrapper]]:
    r, w = os.pipe()
    reader, writer = os.fdopen(r, "r"), os.fdopen(w, "w")
    yield reader, writer
    reader.close()
    if not writer.closed:
        writer.close()


def test_the_wait_message_parses_both_ways() -> None:
    fit, remove = parse_lock_request(FIT), parse_lock_request(REMOVE)
    assert fit is not None and (fit.joint, fit.lock) == ("actuator_2", True)
    assert remove is not None and (remove.joint, remove.lock) == ("actuator_2", False)
    assert parse_lock_request("locking actuator_2") is None


def test_auto_confirms_once_per_wait() -> None:
    confirm = Confirmations()
    console = OperatorConsole(confirm, auto=True, out=io.StringIO())
    for _ in range(3):  # the sequencer repeats the wait message every second
        console.on_feedback(FIT)
        assert console.poll() is None
    assert confirm.calls == [("actuator_2", True)]
    console.on_feedback("tare: averaging 0.5 s")  # the wait is over
    console.on_feedback(REMOVE)
    assert console.poll() is None
    assert confirm.calls == [("actuator_2", True), ("actuator_2", False)]
    assert confirm.who == [AUTO_CONFIRMER, AUTO_CONFIRMER]  # "simulation"


def test_prompts_and_confirms_when_the_operator_presses_enter(pipe) -> None:  # type: ignore[no-untyped-def]
    reader, writer = pipe
    out = io.StringIO()
    confirm = Confirmations()
    console = OperatorConsole(confirm, auto=False, stdin=reader, out=out)
    console.on_feedback(FIT)
    assert "Fit the mechanical lock on actuator_2" in out.getvalue()
    assert console.poll(0.05) is None and confirm.calls == []  # nobody answered yet
    writer.write("\n")
    writer.flush()
    assert console.poll(1.0) is None
    assert confirm.calls == [("actuator_2", True)]
    assert confirm.who == [default_operator()]  # Enter alone: the login, user@host
    console.on_feedback(FIT)  # a late repetition of the same wait: no second prompt
    assert out.getvalue().count(">>>") == 1


def test_the_confirmation_names_the_operator_who_typed_a_name(pipe) -> None:  # type: ignore[no-untyped-def]
    reader, writer = pipe
    confirm = Confirmations()
    console = OperatorConsole(confirm, auto=False, stdin=reader, out=io.StringIO())
    console.on_feedback(REMOVE)
    writer.write("  Ada Lovelace \n")
    writer.flush()
    assert console.poll(1.0) is None
    assert confirm.calls == [("actuator_2", False)] and confirm.who == ["Ada Lovelace"]
    assert "@" in default_operator()


def test_require_terminal_stops_without_a_terminal(pipe) -> None:  # type: ignore[no-untyped-def]
    """campaign --yes: no other prompt, and a lock with no terminal to ask on stops the
    campaign (a pipe is not a terminal, even with an answer waiting in it)."""
    reader, writer = pipe
    writer.write("\n")
    writer.flush()
    confirm = Confirmations()
    out = io.StringIO()
    console = OperatorConsole(confirm, auto=False, stdin=reader, out=out,
                              require_terminal="--yes does not confirm locks")
    console.on_feedback(FIT)
    reason = console.poll(1.0)
    assert reason is not None and "--yes does not confirm locks" in reason
    assert "nobody can confirm the lock on actuator_2" in reason
    assert console.stop_reason == reason and confirm.calls == []
    assert reason in out.getvalue()


def test_a_closed_stdin_refuses_and_asks_for_a_cancel(pipe) -> None:  # type: ignore[no-untyped-def]
    reader, writer = pipe
    writer.close()
    confirm = Confirmations()
    console = OperatorConsole(confirm, auto=False, stdin=reader, out=io.StringIO())
    console.on_feedback(REMOVE)
    reason = console.poll(1.0)
    assert reason is not None and "standard input closed" in reason
    assert confirm.calls == []


def test_a_refused_confirmation_is_a_reason_to_cancel() -> None:
    console = OperatorConsole(Confirmations((False, "cannot change a lock while a profile runs")),
                              auto=True, out=io.StringIO())
    console.on_feedback(FIT)
    reason = console.poll()
    assert reason is not None and "refused" in reason and "profile runs" in reason
