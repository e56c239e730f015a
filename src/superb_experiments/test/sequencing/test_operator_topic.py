"""The operator workflow on the simulated rig with the real rig's defaults: nothing
auto-confirmed (drive_node nor sequencer), the ``run_experiment`` script prompting on its
standard input, a scripted operator typing Enter (docs/experiments.md, "The operator"), named
in the confirmation by their login (in the bag's drive/state).

One graph for all cases (CPU is scarce): lock, run and unlock confirmed by the operator; an
operator who never answers (the wait times out, the run ends cleanly before any recording; the
unconfirmed request stands, so the next run first asks for the lock to be removed); a
cancel (Ctrl-C) while the sequencer waits; and a closed standard input, which cancels at once.
"""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Any

import pytest
from superb_experiments.recording.reader import open_run
from superb_experiments.sequencing.operator import default_operator

from superb_msgs.msg import DriveState
from tests.harness.sim_graph import start_sim_graph

pytestmark = [pytest.mark.topic, pytest.mark.sim_e2e]

OPERATOR_TIMEOUT = 6.0  # s (sequencer parameter operator_timeout)
FIT = "Fit the mechanical lock on actuator_2"
REMOVE = "Remove the mechanical lock on actuator_2"


def run_experiment(ros_graph: Any, run_id: str, stdin_pipe: bool = True) -> Any:
    """run_experiment in the graph; it exits (also with a failure), the rig graph must not."""
    proc = ros_graph.start(
        "superb_experiments", "run_experiment", "--dof", "1", "--accel-g", "1.6",
        "--build", "balanced", "--campaign", "operator", "--run-id", run_id, "--settle", "0.3",
        "--wait-sequencer", "60", name=f"run_experiment-{run_id}", stdin_pipe=stdin_pipe)
    proc.expected_exit = True
    return proc


def wait_log(ros_graph: Any, proc: Any, text: str, timeout: float = 90.0) -> None:
    ros_graph.wait_until(lambda: text in proc.log_text(), timeout, f"{text!r} from {proc.name}")


def wait_exit(ros_graph: Any, proc: Any, timeout: float = 90.0) -> int:
    ros_graph.wait_until(lambda: not proc.alive(), timeout, f"{proc.name} to exit")
    return int(proc.popen.returncode)


def test_operator_workflow(ros_graph: Any, tmp_bags: Path) -> None:
    start_sim_graph(ros_graph, tmp_bags, operator_timeout=OPERATOR_TIMEOUT)
    states: list[DriveState] = []
    ros_graph.node.create_subscription(DriveState, "drive/state", states.append, 10)

    # 1. the operator fits the lock when asked, then removes it when asked: success
    proc = run_experiment(ros_graph, "confirmed")
    wait_log(ros_graph, proc, FIT)
    axis2 = lambda: next(a for a in states[-1].axes if a.joint_name == "actuator_2")  # noqa: E731
    assert not axis2().locked and not axis2().enabled  # disabled, waiting for the lock
    proc.write_stdin("\n")
    wait_log(ros_graph, proc, REMOVE)
    assert axis2().locked  # the lock stays until the operator confirms its removal
    proc.write_stdin("\n")
    assert wait_exit(ros_graph, proc) == 0, proc.log_text()[-2000:]
    ros_graph.wait_until(lambda: not axis2().locked, 10.0, "actuator_2 unlocked")
    bags = sorted((tmp_bags / "operator").iterdir())
    assert [b.name for b in bags] == ["confirmed"]
    with open_run(bags[0]) as reader:
        assert reader.run_metadata["stop_reason"] == "completed"
        # who confirmed the lock is in the bag (drive/state): the operator, by their login
        who = {a.lock_confirmed_by for _t, m in reader.read("drive/state") for a in m.axes
               if a.joint_name == "actuator_2"}
    assert who == {default_operator()}, who

    # 2. the operator never answers: the wait times out, the run ends before any recording
    proc = run_experiment(ros_graph, "unanswered")
    wait_log(ros_graph, proc, FIT)
    assert wait_exit(ros_graph, proc, OPERATOR_TIMEOUT + 60.0) == 1
    log = proc.log_text()
    assert f"timed out after {OPERATOR_TIMEOUT:g} s waiting for the operator" in log, log[-2000:]
    assert not (tmp_bags / "operator" / "unanswered").exists()  # no bag was started
    ros_graph.wait_until(lambda: not any(a.enabled for a in states[-1].axes), 10.0,
                         "both axes disabled after the abort")

    # 3. Ctrl-C while the sequencer waits for the operator: cancelled cleanly. The fit asked for
    # in 2. was never confirmed, so the lock may be on: first the operator is asked to remove it
    proc = run_experiment(ros_graph, "cancelled")
    wait_log(ros_graph, proc, REMOVE)
    proc.send_signal(signal.SIGINT)
    assert wait_exit(ros_graph, proc) == 1
    assert "aborted: cancelled" in proc.log_text()
    assert not (tmp_bags / "operator" / "cancelled").exists()

    # 4. nobody at the terminal (stdin closed, no --confirm-locks): cancelled with the reason
    proc = run_experiment(ros_graph, "no-stdin", stdin_pipe=False)
    assert wait_exit(ros_graph, proc) == 1
    log = proc.log_text()
    assert "standard input closed" in log and "aborted: cancelled" in log, log[-2000:]
