"""CPU of the simulated rig graph: per process, at rest and while an experiment runs.

Starts the graph of `make demo` (sim_rig, kinematics_node, recorder, sequencer; tests/harness
/sim_graph.py) on a private ROS domain, lets it settle, measures each process's CPU time over
`--idle` seconds at rest, then runs one experiment (`run_experiment`, a 4 s chirp of DoF 1 by
default) and measures again over the run. It also reads the run's bag and reports how punctual
the SYNC producer was: the intervals between consecutive `drive/setpoints` stamps (one per SYNC
cycle), against the nominal period of the simulated rig (500 Hz), and drive_node's own lateness
figures from the recorded `diagnostics`. With the simulated rig's catch-up mode (sim_rig
`sync_catch_up`, docs/drives.md) the stamps are the due times, so the intervals are the nominal
period except where cycles were skipped; the lateness says how far behind the producer ran.

Figures (printed, or one JSON object with --json):
  idle_cpu / run_cpu        {process: CPU time / wall time} (1.0 = one core; psutil), and total
  sync_interval_p50_s, sync_interval_p99_s, sync_interval_max_s
  sync_late_fraction        intervals longer than 1.5 periods
  sync_stretch              setpoint span / (cycles x period) - 1 (how far the lock-step plant
                            falls behind host time over the run)
  sync_lateness_p99_s, sync_lateness_max_s
                            how late cycles ran past their due time (worst window of
                            1000 cycles, from drive_node's diagnostics)
  lost_sync_cycles          cycles skipped during the run (later than the catch-up bound)
  joint_states_regular_fraction
                            recorded joint_states exactly one joint_state period apart by
                            their stamps (one per 2nd SYNC, stamped with it)
  run_failed                instead of the SYNC figures, when run_experiment failed (its last
                            line); the CPU figures are still those of the attempt
With --layout processes the graph is `bringup sim --layout processes` (the simulated devices,
drive_node with its cyclic process and loadcell_node in processes of their own, SYNC at 1 kHz),
every process of it measured.
With --live the graph also runs live_view (the Foxglove app's server, docs/operating.md) with
one client connected throughout, subscribed to every topic of the shipped layout
(docs/foxglove/superb_live.json), as the app with that layout open; `live_client_idle` and
`live_client_run` count what it received (messages by topic).
Run: source scripts/env.sh && python benchmarks/graph_cpu.py [--layout processes] [--live] --json
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import psutil
from bench_output import print_result
from diagnostic_msgs.msg import DiagnosticArray

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SIM_PERIOD = 1.0 / 500.0  # superb_drivers.sim_rig.node.SIM_SYNC_RATE
JOINT_PERIOD = 1.0 / 250.0  # drive_node joint_state_rate: every 2nd SYNC


def cpu_times(procs: dict[str, psutil.Process]) -> dict[str, float]:
    out = {}
    for name, p in procs.items():
        try:
            t = p.cpu_times()
            out[name] = t.user + t.system
        except psutil.Error:
            out[name] = float("nan")
    return out


def measure(procs: dict[str, psutil.Process], seconds: float) -> dict[str, float]:
    a, t0 = cpu_times(procs), time.monotonic()
    time.sleep(seconds)  # a measurement window, not a synchronisation
    b, dt = cpu_times(procs), time.monotonic() - t0
    out = {n: round((b[n] - a[n]) / dt, 3) for n in procs}
    out["total"] = round(sum(v for v in out.values() if not math.isnan(v)), 3)
    return out


def sync_figures(bag: Path, diagnostics: list[Any], period: float = SIM_PERIOD
                 ) -> dict[str, float]:
    """SYNC figures of a recorded run: the schedule from the setpoint stamps, the lateness from
    drive_node's diagnostics received during the run (1 Hz, each over the last 1000 cycles)."""
    from superb_experiments.analysis import bagsource

    src = bagsource.open_run(bag)
    by_topic: dict[str, list[float]] = {"drive/setpoints": [], "joint_states": []}
    for topic, _ns, m in src.messages(list(by_topic)):  # one pass over the bag
        by_topic[topic].append(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)
    src.close()
    stamps = by_topic["drive/setpoints"]
    joints = np.diff(by_topic["joint_states"])
    diag: dict[str, list[float]] = {"sync_late_p99_s": [], "sync_late_max_s": [],
                                    "lost_sync_cycles": []}
    for m in diagnostics:
        for st in m.status:
            for kv in st.values:
                if kv.key in diag:
                    diag[kv.key].append(float(kv.value))
    d = np.diff(np.asarray(stamps))
    out = {"sync_intervals": int(d.size),
           "sync_interval_p50_s": round(float(np.median(d)), 5),
           "sync_interval_p99_s": round(float(np.percentile(d, 99)), 5),
           "sync_interval_max_s": round(float(d.max()), 5),
           "sync_late_fraction": round(float(np.mean(d > 1.5 * period)), 3),
           "sync_stretch": round(float((stamps[-1] - stamps[0]) / (d.size * period) - 1), 3),
           "joint_states_intervals": int(joints.size),
           "joint_states_regular_fraction": round(float(np.mean(
               np.abs(joints - JOINT_PERIOD) < 1e-5)), 4) if joints.size else 0.0}
    if diag["lost_sync_cycles"]:
        lost = diag["lost_sync_cycles"]
        out.update({"sync_lateness_p99_s": round(max(diag["sync_late_p99_s"]), 5),
                    "sync_lateness_max_s": round(max(diag["sync_late_max_s"]), 5),
                    "lost_sync_cycles": int(lost[-1] - lost[0])})
    return out


def _label(p: psutil.Process) -> str:
    """A process of the bring-up by what it runs (drive_node's cyclic process by its module)."""
    from tests.harness.sim_drives import is_cyclic_process

    if is_cyclic_process(p):
        return "cyclic_process"
    cmd = p.cmdline()
    return Path(next((a for a in cmd[1:2] if not a.startswith("-")), cmd[0])).name


def start_processes_graph(graph: Any, bags: Path, log_dir: Path, live: bool = False
                          ) -> dict[str, psutil.Process]:
    """``bringup sim --layout processes`` (``--live``: with live_view on a free port): every
    device and driver in a process of its own, the SYNC at 1 kHz; its processes (the bring-up's
    children and drive_node's cyclic process)."""
    extra: list[str] = []
    if live:
        port_file = log_dir / "live_view_port.yaml"
        port_file.write_text("live_view:\n  ros__parameters:\n    port: 0\n")
        extra = ["--live", "--params-file", str(port_file)]
    up = graph.start("superb_experiments", "bringup", "sim", "--layout", "processes",
                     "--bags", str(bags), "--log-dir", str(log_dir / "bringup"), *extra)
    graph.wait_until(lambda: "graph up:" in up.log_text(), 180.0, "the bring-up's graph")
    root = psutil.Process(up.popen.pid)
    procs = {_label(p): p for p in root.children(recursive=True)}
    procs["bringup"] = root
    return procs


def live_port(graph: Any, log: Path) -> int:
    """The port live_view serves on, from its log."""
    from tests.harness.foxglove_client import served_port

    def port() -> int | None:
        try:
            return served_port(log.read_text(errors="replace"))
        except OSError:
            return None

    return int(graph.wait_until(port, 60.0, "live_view serving"))


def run(idle_s: float, settle_s: float, experiment: list[str], layout: str = "composed",
        live: bool = False) -> dict[str, Any]:
    from tests.harness.foxglove_client import ListeningClient, layout_topics
    from tests.harness.ros_graph import RosGraph, allocate_domain_id, graph_environment
    from tests.harness.sim_graph import start_sim_graph

    log_dir = ROOT / "log" / "graph_cpu"
    (log_dir / "ros").mkdir(parents=True, exist_ok=True)
    domain = allocate_domain_id()
    graph = RosGraph(domain_id=domain, log_dir=log_dir, env=graph_environment(domain, log_dir))
    with tempfile.TemporaryDirectory(prefix="superb_graph_cpu_") as tmp:
        bags = Path(tmp) / "bags"
        bags.mkdir()
        client: ListeningClient | None = None
        live_counts: dict[str, Any] = {}
        try:
            if layout == "processes":
                procs = start_processes_graph(graph, bags, log_dir, live)
                live_log = log_dir / "bringup" / "live_view.log"
            else:
                start_sim_graph(graph, bags, layout="composed")
                if live:
                    live_log = graph.start("superb_experiments", "live_view",
                                           ros_args=["-p", "port:=0"]).log_path
                procs = {p.name: psutil.Process(p.popen.pid) for p in graph.processes}
            if live:
                url = f"ws://127.0.0.1:{live_port(graph, live_log)}"
                client = ListeningClient(url, layout_topics()).start()
                if not client.subscribed.wait(60.0):
                    client.stop()
                    raise RuntimeError("the Foxglove client did not subscribe in 60 s")
            print(f"[graph_cpu] graph up; settling {settle_s:.0f} s", file=sys.stderr)
            time.sleep(settle_s)  # discovery and start-up are not what is measured
            print(f"[graph_cpu] idle for {idle_s:.0f} s", file=sys.stderr)
            before = client.counts() if client else {}
            idle = measure(procs, idle_s)
            if client:
                live_counts["live_client_idle"] = _diff(client.counts(), before)
                before = client.counts()
            print("[graph_cpu] running the experiment", file=sys.stderr)
            a, t0 = cpu_times(procs), time.monotonic()
            diagnostics: list[Any] = []
            graph.node.create_subscription(DiagnosticArray, "diagnostics", diagnostics.append,
                                           100)
            exp = graph.start("superb_experiments", "run_experiment", *experiment,
                              "--campaign", "graph_cpu", "--run-id", "run",
                              "--wait-sequencer", "60")
            deadline = t0 + 300.0
            while exp.popen.poll() is None and time.monotonic() < deadline:
                graph.spin_for(0.2)
            b, dt = cpu_times(procs), time.monotonic() - t0
            busy = {n: round((b[n] - a[n]) / dt, 3) for n in procs}
            busy["total"] = round(sum(busy.values()), 3)
            if client:
                live_counts["live_client_run"] = _diff(client.counts(), before)
            if exp.popen.poll() != 0:  # the figures so far are still reported, with why
                lines = exp.log_text().strip().splitlines()
                sync = {"run_failed": lines[-1] if lines else f"exit {exp.popen.poll()}"}
            else:
                sync = sync_figures(bags / "graph_cpu" / "run", diagnostics,
                                    1e-3 if layout == "processes" else SIM_PERIOD)
        finally:
            if client:
                client.stop()
            graph.close()
    return {"layout": layout, "live": live, "idle_s": idle_s, "idle_cpu": idle,
            "run_s": round(dt, 2), "run_cpu": busy, "experiment": experiment, **live_counts,
            **sync}


def _diff(after: dict[str, int], before: dict[str, int]) -> dict[str, int]:
    return {t: n - before.get(t, 0) for t, n in sorted(after.items())}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--idle", type=float, default=10.0, help="s measured at rest")
    ap.add_argument("--settle", type=float, default=8.0, help="s after start-up before measuring")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--experiment", default="--dof 1 --sweep --f0 10 --f1 200 "
                    "--sweep-duration 4 --amplitude 1e-4",
                    help="run_experiment arguments, one string (default: %(default)s)")
    ap.add_argument("--layout", choices=("composed", "processes"), default="composed",
                    help="composed: sim_rig (500 Hz, lock-stepped); processes: bringup sim "
                    "--layout processes (sim_devices, drive_node + cyclic process, "
                    "loadcell_node in processes of their own, 1 kHz)")
    ap.add_argument("--live", action="store_true",
                    help="also run live_view with one Foxglove client subscribed to the "
                    "shipped layout's topics (docs/foxglove/superb_live.json)")
    ns = ap.parse_args(argv)
    res = run(ns.idle, ns.settle, shlex.split(ns.experiment), ns.layout, ns.live)
    print_result(res, ns.json, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
