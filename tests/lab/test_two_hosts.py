"""The rig and the lab on two hosts: experiments over DDS across a link (docs/lab-network.md).

Two network namespaces joined by a veth link stand for two machines (tests/harness/netns.py):
the rig host runs sim_rig; the lab host runs kinematics_node, recorder, sequencer and, for each
case, run_experiment. Discovery is ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` on a private
``ROS_DOMAIN_ID``. The test's own node sits on the rig host, where it sees what the rig does
while the lab is out of reach. One namespace pair and one graph serve every case, in order: a
run across the link, a run with delay and loss (netem), a partition shorter than the watchdogs
(the run completes, nothing lost), a partition longer than them (the run aborts "drive_node
lost", the bag is closed with the reason, the rig finishes its profile and ends at rest).

Here rather than in a package's test/: the subject is the deployment of three packages' nodes
on two machines, not one package.
"""

from __future__ import annotations

import itertools
import os
import re
import struct
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from superb_common import spin_for
from tests.harness.netns import NetnsUnavailable, TwoHosts, missing_prerequisite
from tests.harness.ros_graph import (
    ManagedProcess,
    RosGraph,
    allocate_domain_id,
    graph_environment,
    resolve_executable,
    wait_until,
)
from tests.harness.sim_graph import SEQ_SLACK, require_executables, start_sim_graph

pytestmark = [pytest.mark.topic, pytest.mark.sim_e2e, pytest.mark.two_hosts]

ROOT = Path(__file__).resolve().parents[2]
#: the writers' heartbeat every 100 ms (docs/lab-network.md): a short outage is repaired within
#: ~0.1 s of the link returning instead of at the next 3 s heartbeat
FASTDDS_PROFILE = Path(__file__).with_name("fastdds_lab.xml")
#: what the sequencer says when the link is gone (its two watchdogs expire together; the first
#: checked names the reason)
LINK_LOST = re.compile(r"aborted: (drive_node lost|load cells silent)")
REQUIRED = ("/loadcell/blocks", "/joint_states", "/drive/state", "/end_effector_state",
            "/experiment/metadata")
#: the sequencer's drive/state watchdog in this graph (sim_graph.SEQ_SLACK)
DRIVE_TIMEOUT = next(float(a.split(":=")[1]) for a in SEQ_SLACK if a.startswith("drive_timeout"))
SHORT_PARTITION = 0.5  # s, a third of DRIVE_TIMEOUT and of the load-cell watchdog
LONG_PARTITION = 3.0   # s, well beyond them
#: a slow profile on DoF 2 (thesis poses, 0.25 rad/s): 2.5 s planned, longer than the watchdog,
#: so the lab gives up mid-profile and the rig goes on alone (to the end, or until the lab's stop
#: arrives: on a loaded machine the simulated rig runs slower than planned)
SLOW_PROFILE = ["--dof", "2", "--max-velocity", "0.25", "--settle", "0.3"]
GOAL_Q2 = -2.48506621  # rad, actuator_2 at the thesis goal pose of DoF 2 (planner)


@dataclass
class Lab:
    """The two hosts, the graph on them and what the rig-side test node receives."""

    hosts: TwoHosts
    graph: RosGraph
    bags: Path
    drive: list[Any] = field(default_factory=list)   # (monotonic receive time, DriveState)
    joint_stamps: list[float] = field(default_factory=list)  # joint_states as seen on the rig
    status: list[str] = field(default_factory=lambda: [""])  # experiment/status states
    runs: itertools.count = field(default_factory=itertools.count)
    runner: Any = None  # superb_common.NodeRunner of the rig-side node (EventsExecutor)
    node: Any = None

    def spin_for(self, seconds: float) -> None:
        spin_for(self.runner.executor, seconds)

    def wait_until(self, condition: Callable[[], Any], timeout: float, what: str) -> Any:
        """Spin the rig-side node until ``condition()`` holds; fail at once if a node of the
        graph died (run_experiment is not one of them: its exit code is the outcome)."""

        def check() -> Any:
            dead = [p for p in self.graph.processes if not p.alive()]
            if dead:
                raise AssertionError(f"{dead[0].name} exited with {dead[0].popen.returncode} "
                                     f"while waiting for {what}:\n{dead[0].log_text()[-3000:]}")
            return condition()

        return wait_until(check, timeout, what, self.spin_for)

    def latest(self) -> Any:
        return self.drive[-1][1]

    def start_experiment(self, *args: str, run_id: str) -> ManagedProcess:
        """run_experiment on the lab host, as a process of its own (exit code = outcome)."""
        exe = resolve_executable("superb_experiments", "run_experiment")
        log_path = self.graph.log_dir / f"run-{next(self.runs):02d}-{run_id}.log"
        with open(log_path, "wb") as log:
            popen = subprocess.Popen(
                [*self.hosts.lab.prefix(), str(exe), "--campaign", "lab", "--run-id", run_id,
                 "--wait-sequencer", "60", "--timeout", "120", *args],
                stdout=log, stderr=subprocess.STDOUT, env=self.graph.env,
                start_new_session=True, stdin=subprocess.DEVNULL)
        return ManagedProcess(run_id, popen, log_path)

    def finish(self, proc: ManagedProcess, timeout: float = 150.0) -> tuple[int, str]:
        """Wait for run_experiment (spinning the test node) and return (exit code, output)."""
        try:
            self.wait_until(lambda: not proc.alive(), timeout, f"run_experiment {proc.name}")
        finally:
            proc.stop()
        return proc.popen.returncode, proc.log_text()

    def run(self, *args: str, run_id: str) -> tuple[int, str]:
        return self.finish(self.start_experiment(*args, run_id=run_id))

    def at_rest(self) -> bool:
        state = self.latest()
        return (not state.running_profile and all(abs(a.velocity) < 0.01 for a in state.axes))



def bag_of(output: str) -> Path:
    paths = re.findall(r"bag: (\S+)", output)
    assert len(paths) == 1, f"one bag expected in the output of run_experiment:\n{output}"
    return Path(paths[0])


def cdr_stamp(data: bytes) -> float:
    """header.stamp of a serialized message that starts with a std_msgs/Header (CDR: 4 bytes of
    encapsulation, then int32 sec and uint32 nanosec)."""
    sec, nsec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)
    return sec + 1e-9 * nsec


def check_gap_free(lab: Lab, bag: Path, expect_reason: str) -> dict[str, Any]:
    """The bag holds every load-cell block (contiguous sample indices, no DAQ gap) and every
    joint_states message the rig host saw published while it recorded; returns figures."""
    from superb_experiments.recording.reader import open_run

    with open_run(bag, required_topics=REQUIRED) as reader:
        meta = reader.run_metadata
        block_rx = [(t, m) for t, m in reader.read("/loadcell/blocks")]
        blocks = [m for _t, m in block_rx]
        js = [stamp(m) for _t, m in reader.read("/joint_states")]
        drive_rx = [(t, m) for t, m in reader.read("/drive/state")]
        lost_sync = [int(m.lost_sync_cycles) for _t, m in drive_rx]
    assert meta["stop_reason"] == expect_reason
    assert sum(int(b.gap_before) for b in blocks) == 0
    for a, b in itertools.pairwise(blocks):  # contiguous: no block lost on the way either
        assert b.first_sample_index == a.first_sample_index + a.sample_count
    assert len(blocks) >= 50 and len(lost_sync) >= 10
    # joint_states: the rig's own series has holes on a loaded machine (late SYNC cycles
    # skipped, feedback missing for a cycle); what matters is that none is added on the way
    seen_on_rig = [t for t in lab.joint_stamps if js[0] <= t <= js[-1]]
    assert len(seen_on_rig) > 100, "the rig-side node saw too few joint_states"
    missing = sorted(set(seen_on_rig) - set(js))
    assert not missing, (f"{len(missing)} of {len(seen_on_rig)} joint_states lost on the way, "
                         f"first at {missing[0]:.3f}")
    return {"blocks": len(blocks), "joint_states": len(js),
            "max_joint_state_step_s": round(max(b - a for a, b in itertools.pairwise(js)), 3),
            "rig_lost_sync_cycles": max(lost_sync) - min(lost_sync),
            # the longest the lab host received nothing (the sequencer's watchdogs: 1.5 s)
            "lab_silence_drive_state_s": longest_silence(drive_rx),
            "lab_silence_blocks_s": longest_silence(block_rx)}


def longest_silence(received: list[tuple[int, Any]]) -> float:
    """The longest gap between two receptions (bag receive times, ns) of a recorded topic."""
    return round(max(b - a for (a, _), (b, _) in itertools.pairwise(received)) * 1e-9, 3)


def stamp(msg: Any) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


@pytest.fixture(scope="module")
def lab(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Lab]:
    reason = missing_prerequisite()
    if reason:
        pytest.skip(f"two hosts need network namespaces: {reason}")
    require_executables()
    hosts = TwoHosts()
    try:
        hosts.create()
    except NetnsUnavailable as exc:
        pytest.skip(f"two hosts need network namespaces: {exc}")
    bags = tmp_path_factory.mktemp("lab") / "bags"
    bags.mkdir()
    log_dir = ROOT / "log" / "tests" / "tests_lab_test_two_hosts"
    (log_dir / "ros").mkdir(parents=True, exist_ok=True)
    domain = allocate_domain_id()
    env = graph_environment(domain, log_dir)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(FASTDDS_PROFILE)
    graph = RosGraph(domain_id=domain, log_dir=log_dir, env=env)
    saved = {k: os.environ.get(k) for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE",
                                            "FASTRTPS_DEFAULT_PROFILES_FILE")}
    lab: Lab | None = None
    try:
        start_sim_graph(graph, bags, rig_prefix=hosts.rig.prefix(),
                        lab_prefix=hosts.lab.prefix(), layout="composed")
        # read when the node is made
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
        os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(FASTDDS_PROFILE)
        with hosts.rig.entered():
            from rclpy.node import Node
            from rclpy.qos import QoSProfile
            from sensor_msgs.msg import JointState

            from superb_common import NodeRunner
            from superb_msgs.msg import DriveState, ExperimentStatus

            lab = Lab(hosts, graph, bags)
            # the rig-side node, created (with its DDS participant) on the rig host; an
            # EventsExecutor of its own: 250 Hz joint_states cost a Single/MultiThreadedExecutor
            # 1-2.5 ms of CPU each, a quarter core on a 2-core machine (docs/testing.md)
            lab.runner = NodeRunner(executor="events", private_context=True,
                                    handle_signals=False, domain_id=domain).open()
            node = lab.node = lab.runner.add(Node(f"rig_probe_{os.getpid()}",
                                                  context=lab.runner.context))
            node.create_subscription(
                DriveState, "drive/state", lambda m: lab.drive.append((time.monotonic(), m)), 50)
            node.create_subscription(ExperimentStatus, "experiment/status",
                                     lambda m: lab.status.append(m.state), 50)
            # raw: only the stamp is read; deep enough that this node loses nothing
            node.create_subscription(JointState, "joint_states",
                                     lambda d: lab.joint_stamps.append(cdr_stamp(d)),
                                     QoSProfile(depth=5000), raw=True)
            lab.wait_until(lambda: len(lab.drive) >= 3, 90, "drive/state on the rig host")
            # the sequencer on the lab host is discovered across the link
            lab.wait_until(lambda: node.count_publishers("/experiment/status") > 0, 60,
                           "the lab host's sequencer (experiment/status) seen from the rig")
            yield lab
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        try:
            hosts.heal()
            hosts.clear_shaping()
        except NetnsUnavailable:
            pass
        graph.close()
        if lab is not None and lab.runner is not None:
            lab.runner.close()
        hosts.close()


@pytest.fixture
def case(lab: Lab, request: pytest.FixtureRequest) -> Iterator[Lab]:
    """One case on the shared graph; the logs of every process when it failed.

    A drive fault left by an earlier case is reset first, as the operator would (the simulated
    drives fault on their RPDO deadline when a loaded machine starves the SYNC producer)."""
    faulted = [a.joint_name for a in lab.latest().axes if a.fault]
    if faulted:
        from superb_msgs.srv import DriveCommand

        print(f"resetting the drive fault of {faulted} left before this case")
        client = lab.node.create_client(DriveCommand, "drive/command")
        lab.wait_until(client.service_is_ready, 10, "drive/command")
        future = client.call_async(DriveCommand.Request(command=DriveCommand.Request.FAULT_RESET))
        lab.wait_until(future.done, 10, "the answer of drive/command FAULT_RESET")
        lab.node.destroy_client(client)
        lab.wait_until(lambda: not any(a.fault for a in lab.latest().axes), 10,
                             "the drive fault reset")
    yield lab
    report = getattr(request.node, "rep_call", None)
    if report is not None and report.failed:
        sys.stderr.write(f"\n===== logs of the two-host graph (domain {lab.graph.domain_id}) "
                         "=====\n" + lab.graph.logs() + "\n")


def test_experiment_across_the_link(case: Lab) -> None:
    before = case.hosts.lab.counters()
    code, out = case.run("--dof", "2", "--accel-g", "1.6", "--settle", "0.3", run_id="across")
    assert code == 0, out
    figures = check_gap_free(case, bag_of(out), "completed")
    after = case.hosts.lab.counters()
    rx = after["rx_bytes"] - before["rx_bytes"]
    print(f"across: {figures}, lab host received {rx} B over the link")
    # the rig's data reached the lab host through the veth, not a shared-memory shortcut
    # between the namespaces: at least the load-cell blocks' worth of bytes crossed it
    assert rx > figures["blocks"] * 1000


def test_delay_and_loss(case: Lab) -> None:
    missing = case.hosts.netem_missing()
    if missing:
        pytest.skip(missing)
    case.hosts.shape(delay_ms=2.0, jitter_ms=1.0, loss_pct=2.0)
    try:
        code, out = case.run("--dof", "2", "--accel-g", "1.6", "--settle", "0.3",
                             run_id="delay-loss")
    finally:
        case.hosts.clear_shaping()
    assert code == 0, out
    print(f"delay and loss: {check_gap_free(case, bag_of(out), 'completed')}")


def partition_while_running(case: Lab, seconds: float, run_id: str
                            ) -> tuple[ManagedProcess, list[Any], float]:
    """Start the slow profile, cut the link for ``seconds`` once the rig runs it; returns the
    run_experiment process, the drive states the rig published while the link was down and how
    long it was down."""
    proc = case.start_experiment(*SLOW_PROFILE, run_id=run_id)
    try:
        case.wait_until(lambda: not proc.alive() or (
            case.status[-1] == "RUNNING" and case.latest().running_profile), 120,
            "the profile running on the rig")
        assert proc.alive(), f"the run ended before its profile:\n{proc.log_text()}"
        outage = case.hosts.start_outage(seconds)
        try:
            case.wait_until(outage.done, seconds + 20, "the end of the outage")
            down, up = outage.times()
        finally:
            outage.stop()
            case.hosts.heal()  # (a no-op unless the outage process failed)
        print(f"{run_id}: link down {up - down:.3f} s")
        assert up - down >= seconds
        case.wait_until(lambda: stamp(case.latest()) > up, 10, "a drive/state from after it")
        return proc, [m for _t, m in case.drive if down <= stamp(m) <= up], up - down
    except BaseException:
        proc.stop()
        raise


def test_partition_shorter_than_the_watchdogs_loses_nothing(case: Lab) -> None:
    assert SHORT_PARTITION < DRIVE_TIMEOUT
    proc, _during, down_for = partition_while_running(case, SHORT_PARTITION, "short-partition")
    assert down_for < DRIVE_TIMEOUT / 2, f"the outage lasted {down_for:.3f} s"
    code, out = case.finish(proc)
    assert code == 0, out
    print(f"short partition: {check_gap_free(case, bag_of(out), 'completed')}")


def test_partition_longer_than_the_watchdogs_aborts(case: Lab) -> None:
    proc, during, _down_for = partition_while_running(case, LONG_PARTITION, "long-partition")
    code, out = case.finish(proc)
    # the lab side: aborted with the reason, the bag closed with it
    assert code == 1, out
    assert LINK_LOST.search(out), out
    from superb_experiments.recording.reader import open_run

    with open_run(bag_of(out)) as reader:
        reason = reader.run_metadata["stop_reason"]
    assert LINK_LOST.match(reason), reason
    # the rig side alone: it went on with the profile it was given (no stop of its own, no
    # fault), up to its end or until the lab's stop reached it after the link came back
    assert len(during) >= 5, "too few drive/state on the rig host during the partition"
    q2 = [m.axes[1].position for m in during]
    print(f"long partition, rig side: {len(during)} drive states, running in "
          f"{sum(m.running_profile for m in during)}, actuator_2 {q2[0]:.3f} -> {q2[-1]:.3f} rad")
    assert all(not a.fault for m in during for a in m.axes)
    ended = [k for k, m in enumerate(during) if not m.running_profile]
    if ended:  # finished while the lab was out of reach: at the goal, still enabled
        assert during[ended[0]].axes[1].position == pytest.approx(GOAL_Q2, abs=0.01)
        assert all(during[k].axes[1].state == "OPERATION_ENABLED" for k in ended)
    else:  # still under way, moving towards the goal all along
        assert all(b >= a - 1e-4 for a, b in itertools.pairwise(q2)) and q2[-1] - q2[0] > 0.05
    # once the link is back: the lab's quick stop, sent during the outage, arrives (DDS kept
    # it) and the rig ends at rest with the drives stopped, no fault, no profile
    case.wait_until(lambda: case.latest().axes[1].state != "OPERATION_ENABLED", 15,
                    "the lab's quick stop reaching the rig after the partition")
    case.wait_until(case.at_rest, 15, "the rig at rest after the partition")
    n = len(case.drive)
    case.wait_until(lambda: len(case.drive) > n + 20, 15, "1 s more of drive/state")
    last = case.latest()
    print("after the partition:", [(a.state, round(a.position, 4)) for a in last.axes])
    assert case.at_rest() and not any(a.fault for a in last.axes)
