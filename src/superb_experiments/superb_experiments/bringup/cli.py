"""``bringup``: start the rig's graph (``rig``) or the simulated one (``sim``), bring the driver
nodes up through their lifecycle services, show every node's state, stop everything cleanly.

``bringup rig|sim [options] [-- COMMAND ...]``: starts the processes of :mod:`.graph` (logs in
``log/bringup/<time>/``), waits for the lifecycle nodes' services, then configures (retried
every ``--retry-period`` s with a progress line while the hardware does not answer) and
activates each of them. Once everything is up it prints the states and either runs COMMAND
(its exit code is the bring-up's; the graph is stopped after it) or waits for SIGINT/SIGTERM,
reporting state changes and processes that die. ``--live`` adds live_view (the Foxglove app's
read-only server) to the graph. Stopping: deactivate and shut down every lifecycle node, then
SIGINT, SIGTERM, SIGKILL to each process in reverse order, bounded waits.

``bringup state [NODE ...]``: the lifecycle states (default drive_node, loadcell_node).
``bringup recover NODE``: deactivate, cleanup, configure (retried), activate - after a drive
power cycle or an E-stop; the axes come back disabled.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

from rclpy.node import Node

from superb_common import NodeRunner
from superb_experiments.bringup.graph import Proc, rig_graph, sim_graph, sim_processes_graph
from superb_experiments.bringup.lifecycle import LifecycleClient
from superb_experiments.bringup.processes import Child, start

LIFECYCLE_NODES = ("drive_node", "loadcell_node")
POLL_S = 2.0  # s between two state polls while the graph runs


def say(text: str) -> None:
    print(f"bringup: {text}", flush=True)


def parse_args(argv: list[str]) -> tuple[argparse.Namespace, list[str]]:
    command: list[str] = []
    if "--" in argv:
        k = argv.index("--")
        argv, command = argv[:k], argv[k + 1:]
    ap = argparse.ArgumentParser(
        prog="bringup", description="Start the Super-B graph (rig: the real buses; sim: the "
        "simulated rig), drive drive_node's and loadcell_node's lifecycle transitions, show "
        "every node's state, and stop everything cleanly on SIGINT/SIGTERM. 'state' prints the "
        "lifecycle states, 'recover NODE' runs deactivate, cleanup, configure, activate. "
        "'bringup rig|sim ... -- COMMAND' runs COMMAND once the graph is up, then stops it "
        "(exit code: COMMAND's). See docs/operating.md.")
    ap.add_argument("mode", choices=("rig", "sim", "state", "recover"))
    ap.add_argument("nodes", nargs="*", help="state, recover: lifecycle node names")
    ap.add_argument("--params-file", action="append", default=[], metavar="[NODE=]FILE",
                    help="NODE=FILE replaces NODE's parameter file (rig); FILE alone is given "
                    "to every process after its own (each node reads its section); repeatable")
    ap.add_argument("--bags", type=Path, default=None,
                    help="bags root of the recorder and sequencer (default: bags/ of the "
                    "checkout)")
    ap.add_argument("--build", default="balanced", choices=("balanced", "unbalanced"),
                    help="sim: the simulated rig's build")
    ap.add_argument("--as-built", default="thesis",
                    help="sim: as-built overlay of the simulated plant ('' = nominal)")
    ap.add_argument("--layout", choices=("composed", "processes"), default="composed",
                    help="sim: composed = sim_rig, devices and driver nodes in one process "
                    "(500 Hz SYNC); processes = the rig's layout: sim_devices, drive_node (with "
                    "its cyclic process) and loadcell_node in processes of their own, the rig's "
                    "files, 1 kHz SYNC (its load cells stamped on receipt: docs/operating.md); "
                    "both lock-stepped")
    ap.add_argument("--live", action="store_true",
                    help="also start live_view: the graph's topics served read-only to the "
                    "Foxglove app (ws://127.0.0.1:8765 unless its parameters say otherwise; "
                    "docs/operating.md)")
    ap.add_argument("--log-dir", type=Path, default=None,
                    help="logs of the processes (default: log/bringup/<time>/ of the checkout)")
    ap.add_argument("--retry-period", type=float, default=2.0,
                    help="s between configure attempts while the hardware does not answer")
    ap.add_argument("--hardware-timeout", type=float, default=0.0,
                    help="s to wait for the hardware before giving up (0: until stopped)")
    ap.add_argument("--start-timeout", type=float, default=60.0,
                    help="s for a process' lifecycle services to appear")
    return ap.parse_args(argv), command


def checkout() -> Path:
    return Path(os.environ.get("SUPERB_ROOT") or os.getcwd())


def make_graph(ns: argparse.Namespace, log_dir: Path) -> list[Proc]:
    own: dict[str, Path] = {}
    extra: list[Path] = []
    for item in ns.params_file:
        node, sep, path = item.partition("=")
        if sep:
            own[node] = Path(path)
        else:
            extra.append(Path(item))
    for path in [*own.values(), *extra]:
        if not path.is_file():
            raise SystemExit(f"bringup: no parameters file {path}")
    bags = ns.bags or checkout() / "bags"
    if ns.mode == "rig":
        return rig_graph(bags, own, extra, live=ns.live)
    if own:
        raise SystemExit("bringup: sim takes whole parameter files only (no NODE=FILE)")
    if ns.layout == "processes":  # the devices' sockets live with the logs
        return sim_processes_graph(bags, log_dir, ns.build, ns.as_built, extra, live=ns.live)
    return sim_graph(bags, ns.build, ns.as_built, extra, live=ns.live)


class BringUp:
    """One bring-up: the children, their lifecycle clients, the runner spinning our node."""

    def __init__(self, runner: NodeRunner, ns: argparse.Namespace) -> None:
        self.runner = runner
        self.ns = ns
        self.node = Node("bringup", context=runner.context)
        runner.add(self.node)
        self.children: list[Child] = []
        self.clients: dict[str, LifecycleClient] = {}
        self.host: dict[str, Child] = {}  # lifecycle node -> the process hosting it

    def stopped(self) -> bool:
        return self.runner.stop.is_set()

    def wait(self, seconds: float) -> None:
        self.runner.spin_until(self.stopped, seconds)

    def dead(self) -> list[Child]:
        return [c for c in self.children if not c.alive]

    def report_dead(self) -> int:
        for c in self.dead():
            say(f"{c.proc.name} exited with {c.popen.returncode}; its log ({c.log}):\n"
                + c.tail())
        return 1

    # --- up --------------------------------------------------------------------------------------
    def start_all(self, graph: list[Proc], log_dir: Path) -> None:
        for proc in graph:
            child = start(proc, log_dir)
            self.children.append(child)
            say(f"started {proc.name} (pid {child.popen.pid})")
            for name in proc.lifecycle:
                self.clients[name] = LifecycleClient(self.runner, self.node, name)
                self.host[name] = child

    def bring_up(self) -> int:
        """Every lifecycle node to active: 0, 1 (failed), 130 (stopped)."""
        deadline = time.monotonic() + self.ns.start_timeout
        for name, client in self.clients.items():
            while not client.ready():
                if self.stopped():
                    return 130
                if self.dead():
                    return self.report_dead()
                if time.monotonic() > deadline:
                    say(f"{name}'s lifecycle services did not appear in "
                        f"{self.ns.start_timeout:g} s")
                    return 1
                client.wait_ready(0.5)
            say(f"{name}: {client.state()}")
        pending = list(self.clients)
        attempts = dict.fromkeys(pending, 0)
        t0 = time.monotonic()
        while pending:
            if self.stopped():
                return 130
            if self.dead():
                return self.report_dead()
            for name in list(pending):
                client = self.clients[name]
                state = client.state()
                if state == "unconfigured":
                    attempts[name] += 1
                    if client.change("configure"):
                        state = "inactive"
                        say(f"{name}: inactive (configured)")
                    else:
                        why = self.host[name].last_line_with("configure failed: ", name)
                        say(f"{name}: waiting for its hardware (configure attempt "
                            f"{attempts[name]} failed, {time.monotonic() - t0:.0f} s: "
                            f"{why[:160] or 'see ' + str(self.host[name].log)})")
                if state == "inactive":
                    if client.change("activate"):
                        state = "active"
                    else:
                        say(f"{name}: activate failed (see {self.host[name].log})")
                if state == "active":
                    say(f"{name}: active")
                    pending.remove(name)
                elif state in ("finalized", "unreachable"):
                    say(f"{name}: {state}: cannot bring it up")
                    return 1
            limit = self.ns.hardware_timeout
            if pending and limit > 0 and time.monotonic() - t0 > limit:
                say(f"gave up after {limit:g} s: {', '.join(pending)} not active")
                return 1
            if pending:
                self.wait(self.ns.retry_period)
        return 0

    def show_states(self) -> dict[str, str]:
        states = {name: c.state() for name, c in self.clients.items()}
        line = ", ".join(f"{n} {s}" for n, s in states.items())
        others = [c.proc.name for c in self.children if not c.proc.lifecycle]
        say(f"graph up: {line}; running: {', '.join(others)}")
        return states

    # --- running ---------------------------------------------------------------------------------
    def run_command(self, command: list[str]) -> int:
        say(f"running: {' '.join(command)}")
        proc = subprocess.Popen(command)
        while proc.poll() is None:
            if self.stopped():
                proc.send_signal(signal.SIGINT)  # the command stops its own way
                try:
                    proc.wait(30.0)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
                return 130
            if self.dead():
                self.report_dead()
            self.wait(0.5)
        return int(proc.returncode)

    def watch(self) -> int:
        """Until SIGINT/SIGTERM: state changes and dead processes reported."""
        states = {name: c.state() for name, c in self.clients.items()}
        say("up; Ctrl-C (SIGINT) or SIGTERM stops the graph")
        while not self.stopped():
            if self.dead():
                return self.report_dead()
            self.wait(POLL_S)
            for name, client in self.clients.items():
                state = client.state()
                if state != states[name]:
                    say(f"{name}: {states[name]} -> {state}")
                    states[name] = state
        return 0

    # --- down ------------------------------------------------------------------------------------
    def shut_down(self) -> None:
        say("stopping: deactivate and shut down the lifecycle nodes, then the processes")
        for name in reversed(list(self.clients)):
            client = self.clients[name]
            if not self.host[name].alive:
                continue
            state = client.state()
            if state == "active":
                client.change("deactivate", timeout=15.0)
                state = client.state()
            if state in ("inactive", "unconfigured"):
                client.change("shutdown", timeout=15.0)
            say(f"{name}: {client.state()}")
        for child in reversed(self.children):
            code = child.stop()
            say(f"{child.proc.name} stopped (exit {code})")


def run_graph(ns: argparse.Namespace, command: list[str]) -> int:
    log_dir = ns.log_dir or checkout() / "log" / "bringup" / datetime.now().strftime(
        "%Y%m%d-%H%M%S")
    graph = make_graph(ns, log_dir)
    say(f"{ns.mode} graph on ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}, logs in "
        f"{log_dir}")
    code = 1
    with NodeRunner(["bringup"], executor="single", private_context=True) as runner:
        up = BringUp(runner, ns)
        try:
            up.start_all(graph, log_dir)
            code = up.bring_up()
            if code == 0:
                up.show_states()
                code = up.run_command(command) if command else up.watch()
        finally:
            up.shut_down()
    return code


def run_tool(ns: argparse.Namespace) -> int:
    """``state`` and ``recover`` on a running graph."""
    names = ns.nodes or (list(LIFECYCLE_NODES) if ns.mode == "state" else [])
    if ns.mode == "recover" and len(names) != 1:
        raise SystemExit("bringup recover: name one lifecycle node (drive_node, loadcell_node)")
    with NodeRunner(["bringup"], executor="single", private_context=True) as runner:
        up = BringUp(runner, ns)
        clients = {n: LifecycleClient(runner, up.node, n) for n in names}
        for client in clients.values():
            client.wait_ready(5.0)
        if ns.mode == "state":
            for n, client in clients.items():
                print(f"{n}: {client.state()}")
            return 0
        (name,) = names
        client = clients[name]
        for label in ("deactivate", "cleanup"):
            if label == "deactivate" and client.state() != "active":
                continue
            if label == "cleanup" and client.state() != "inactive":
                continue
            say(f"{name}: {label}: {'ok' if client.change(label) else 'failed'}")
        attempt = 0
        t0 = time.monotonic()
        while client.state() == "unconfigured" and not up.stopped():
            attempt += 1
            if client.change("configure"):
                break
            say(f"{name}: waiting for its hardware (configure attempt {attempt} failed, "
                f"{time.monotonic() - t0:.0f} s)")
            if 0 < ns.hardware_timeout < time.monotonic() - t0:
                return 1
            up.wait(ns.retry_period)
        ok = client.state() == "inactive" and client.change("activate")
        say(f"{name}: {client.state()}" + ("" if ok else " (not recovered)"))
        return 0 if ok else 1
    return 130  # a second Ctrl-C: the runner ended the block


def main(argv: list[str] | None = None) -> int:
    import rclpy

    args = list(sys.argv if argv is None else argv)
    ns, command = parse_args(rclpy.utilities.remove_ros_args(args)[1:])
    if ns.mode in ("rig", "sim"):
        return run_graph(ns, command)
    return run_tool(ns)


if __name__ == "__main__":
    sys.exit(main())
