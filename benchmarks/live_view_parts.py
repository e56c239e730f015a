"""Where live_view's CPU goes: per thread, for several sets of channels one client listens to.

Starts sim_rig (the composed simulated rig: drive_node, loadcell_node and the simulated devices
in one process, at rest) and live_view on a private ROS domain, then for each set of channels in
turn connects one Foxglove client (tests/harness/foxglove_client.py) subscribed to them, lets it
settle `--settle` s and measures live_view's CPU over `--window` s, per thread (the OS thread
names: `live_view` = the Python threads and rcl's, `dds.*` = Fast DDS reception, `tokio-rt-worker`
= the SDK's WebSocket server), then disconnects it. Lighter than graph_cpu.py (no kinematics,
recorder, sequencer, no experiment run) and it tells the parts apart.

Sets (default): `nobody` (no client), `layout` (every topic of docs/foxglove/superb_live.json),
`display` (the layout's /loadcell/display/* channels only: the blocks received and reduced),
`states` (the layout without /loadcell/*: drive/state, experiment status and metadata).
`--set name=/a,/b` replaces them (repeatable).

Figures (printed, or one JSON object with --json): per set, `cpu` {thread group: CPU time /
wall time} (1.0 = one core) with its `total`, and `messages_per_s` the client received by topic.
Extra live_view parameters: `--param name:=value` (repeatable), e.g. `send_period:=0.04`.
Run: source scripts/env.sh && python benchmarks/live_view_parts.py [--param ...] --json
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import psutil
from bench_output import print_result

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def thread_cpu(proc: psutil.Process) -> Counter[str]:
    """CPU time (s) of ``proc``'s threads, summed by name without its trailing number."""
    out: Counter[str] = Counter()
    for t in proc.threads():
        try:
            name = Path(f"/proc/{proc.pid}/task/{t.id}/comm").read_text().strip()
        except OSError:  # the thread ended meanwhile
            continue
        out[re.sub(r"[.\-]?\d+$", "", name) or name] += t.user_time + t.system_time
    return out


def measure(proc: psutil.Process, seconds: float) -> dict[str, float]:
    a, t0 = thread_cpu(proc), time.monotonic()
    time.sleep(seconds)  # a measurement window, not a synchronisation
    b, dt = thread_cpu(proc), time.monotonic() - t0
    cpu = {k: round((b[k] - a.get(k, 0.0)) / dt, 4) for k in b}
    cpu = {k: v for k, v in sorted(cpu.items(), key=lambda kv: -kv[1]) if v >= 0.0005}
    cpu["total"] = round(sum(cpu.values()), 4)
    return cpu


def default_sets() -> dict[str, list[str] | None]:
    from tests.harness.foxglove_client import layout_topics

    layout = layout_topics()
    return {"nobody": None, "layout": layout,
            "display": [t for t in layout if t.startswith("/loadcell/display/")],
            "states": [t for t in layout if not t.startswith("/loadcell/")]}


def run(sets: dict[str, list[str] | None], params: list[str], settle: float,
        window: float) -> dict[str, Any]:
    from tests.harness.foxglove_client import ListeningClient, served_port
    from tests.harness.ros_graph import RosGraph, allocate_domain_id, graph_environment

    log_dir = ROOT / "log" / "live_view_parts"
    (log_dir / "ros").mkdir(parents=True, exist_ok=True)
    domain = allocate_domain_id()
    graph = RosGraph(domain_id=domain, log_dir=log_dir, env=graph_environment(domain, log_dir))
    out: dict[str, Any] = {"params": params, "window_s": window}
    try:
        graph.start("superb_drivers", "sim_rig")
        live = graph.start("superb_experiments", "live_view",
                           ros_args=["-p", "port:=0", *(a for p in params for a in ("-p", p))])
        port = graph.wait_until(lambda: served_port(live.log_text()), 60.0, "live_view serving")
        proc = psutil.Process(live.popen.pid)
        time.sleep(settle)  # start-up and discovery are not what is measured
        for name, topics in sets.items():
            print(f"[live_view_parts] {name}", file=sys.stderr)
            client = None
            if topics is not None:
                client = ListeningClient(f"ws://127.0.0.1:{port}", topics).start()
                if not client.subscribed.wait(60.0):
                    client.stop()
                    raise RuntimeError(f"the client did not subscribe to {topics} in 60 s")
            time.sleep(settle)
            before = client.counts() if client else {}
            t0 = time.monotonic()
            cpu = measure(proc, window)
            rates = {}
            if client:
                dt = time.monotonic() - t0
                rates = {t: round((n - before.get(t, 0)) / dt, 1)
                         for t, n in sorted(client.counts().items())}
                client.stop()
            out[name] = {"cpu": cpu, "messages_per_s": rates}
    finally:
        graph.close()
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", action="append", default=[], metavar="NAME=/a,/b",
                    help="a set of channels one client listens to (repeatable; default: "
                    "nobody, layout, display, states)")
    ap.add_argument("--param", action="append", default=[], metavar="NAME:=VALUE",
                    help="a live_view parameter (repeatable)")
    ap.add_argument("--settle", type=float, default=4.0, help="s before each measurement")
    ap.add_argument("--window", type=float, default=10.0, help="s measured per set")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ns = ap.parse_args(argv)
    sets: dict[str, list[str] | None] = {}
    for spec in ns.set:
        name, sep, topics = spec.partition("=")
        if not sep or not name:
            ap.error(f"--set {spec!r}: give it as NAME=/topic,/topic")
        sets[name] = [t for t in topics.split(",") if t] or None
    print_result(run(sets or default_sets(), ns.param, ns.settle, ns.window), ns.json, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
