"""Load-cell throughput: simulated DAQ + loadcell_node + recorder into a bag, then read it back.

Runs `ros2 run superb_drivers sim_daq` (the simulated 10 kHz DAQ and the production loadcell_node
in one process, CAN FD over a python-can virtual bus) and the recorder
(`ros2 run superb_experiments recorder --campaign ... --duration ...`, or, when that executable is
not installed, a STAND-IN raw-subscription recorder in this script) for `--duration` seconds of
recording, then reads the bag with rosbags and counts samples.

Figures (printed, or one JSON object with --json):
  expected_samples   DAQ samples between the first and the last recorded block (index span)
  recorded_samples   samples in the recorded blocks
  lost_samples       expected - recorded
  gaps               recorded blocks with gap_before > 0, plus index jumps between recorded blocks
  loadcell_node_cpu_fraction / recorder_cpu_fraction   CPU time / wall time over the steady
                     recording window (1.0 = one core; psutil). The sim_daq process also hosts the
                     simulated DAQ: loadcell_node_cpu_fraction is that process minus the simulator's
                     own thread (OS name "sim-daq"); sim_daq_process_cpu_fraction is the whole
                     process and simulated_daq_thread_cpu_fraction the simulator alone.
Samples before the recorder's subscription is matched (DDS discovery) are outside the window.
With --live, live_view runs too, with one Foxglove client subscribed throughout to every topic of
the shipped layout (docs/foxglove/superb_live.json; of them sim_daq publishes the load-cell
topics: the blocks forwarded whole, the display windows): live_view_cpu_fraction and
live_client_messages (by topic, over the whole recording) are added; the recorder must still
lose nothing.
Run: source scripts/env.sh && python benchmarks/loadcell_throughput.py --duration 60 [--live] --json
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import psutil
from bench_output import print_result

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
BLOCK_TOPIC = "/loadcell/blocks"
DIAG_TOPIC = "/diagnostics"


def _which_recorder() -> str:
    """'real' if `ros2 pkg executables superb_experiments` lists recorder, else 'stand-in'."""
    try:
        out = subprocess.run(["ros2", "pkg", "executables", "superb_experiments"],
                             capture_output=True, text=True, timeout=30, check=False).stdout
    except (OSError, subprocess.TimeoutExpired):
        return "stand-in"
    return "real" if any(line.split()[-1:] == ["recorder"] for line in out.splitlines()) \
        else "stand-in"


def _standin_recorder(bag: Path, duration: float) -> int:
    """STAND-IN recorder (only used when superb_experiments' recorder is not installed):
    raw subscription on loadcell/blocks + diagnostics, bytes written with rosbags."""
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from superb_common import NodeRunner, spin_for

    store = get_typestore(Stores.ROS2_JAZZY)
    msg_file = ROOT / "src" / "superb_msgs" / "msg" / "LoadCellBlock.msg"
    store.register(get_types_from_msg(msg_file.read_text(), "superb_msgs/msg/LoadCellBlock"))
    runner = NodeRunner(handle_signals=False).open()
    node = runner.add(Node("loadcell_bench_standin_recorder"))
    from diagnostic_msgs.msg import DiagnosticArray

    from superb_msgs.msg import LoadCellBlock

    with Writer(bag, version=8) as writer:
        conns = {
            BLOCK_TOPIC: writer.add_connection(BLOCK_TOPIC, "superb_msgs/msg/LoadCellBlock",
                                               typestore=store),
            DIAG_TOPIC: writer.add_connection(DIAG_TOPIC, "diagnostic_msgs/msg/DiagnosticArray",
                                              typestore=store),
        }

        def writer_cb(topic: str) -> Any:
            return lambda data: writer.write(conns[topic], time.time_ns(), data)

        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(LoadCellBlock, BLOCK_TOPIC, writer_cb(BLOCK_TOPIC), qos,
                                 raw=True)
        node.create_subscription(DiagnosticArray, DIAG_TOPIC, writer_cb(DIAG_TOPIC), 10, raw=True)
        spin_for(runner.executor, duration, period=0.1)
    runner.close()
    return 0


def _find_bag(root: Path) -> Path:
    for meta in sorted(root.rglob("metadata.yaml")):
        return meta.parent
    for f in sorted(root.rglob("*.mcap")) + sorted(root.rglob("*.db3")):
        return f.parent
    raise FileNotFoundError(f"no bag under {root}")


def read_bag(path: Path) -> dict[str, Any]:
    """Count samples and gaps of loadcell/blocks in a bag (rosbags, no ROS)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    msg_file = ROOT / "src" / "superb_msgs" / "msg" / "LoadCellBlock.msg"
    store.register(get_types_from_msg(msg_file.read_text(), "superb_msgs/msg/LoadCellBlock"))
    blocks: list[tuple[int, int, int, float]] = []
    diag_missing = None
    with AnyReader([path], default_typestore=store) as reader:
        conns = [c for c in reader.connections if c.topic in (BLOCK_TOPIC, DIAG_TOPIC)]
        for conn, _t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == BLOCK_TOPIC:
                st = msg.header.stamp
                blocks.append((int(msg.first_sample_index), int(msg.sample_count),
                               int(msg.gap_before), st.sec + st.nanosec * 1e-9))
            else:
                for s in msg.status:
                    if s.name == "loadcell_node: daq":
                        vals = {kv.key: kv.value for kv in s.values}
                        diag_missing = int(vals.get("missing_samples", "0"))
    if not blocks:
        return {"blocks": 0, "expected_samples": 0, "recorded_samples": 0, "lost_samples": 0,
                "gaps": 0, "stamps_monotonic": False, "node_reported_missing_samples": None}
    blocks.sort()
    first, last = blocks[0], blocks[-1]
    expected = last[0] + last[1] - first[0]
    recorded = sum(b[1] for b in blocks)
    gaps = sum(1 for b in blocks[1:] if b[2] > 0)
    jumps = sum(1 for a, b in itertools.pairwise(blocks) if b[0] != a[0] + a[1])
    stamps = [b[3] for b in blocks]
    return {
        "blocks": len(blocks),
        "expected_samples": expected,
        "recorded_samples": recorded,
        "lost_samples": expected - recorded,
        "gaps": gaps + jumps - min(gaps, jumps),  # a gap shows as both: count it once
        "recorded_span_s": stamps[-1] - stamps[0],
        "stamps_monotonic": all(b > a for a, b in itertools.pairwise(stamps)),
        "node_reported_missing_samples": diag_missing,
    }


class CpuWatch:
    """CPU time / wall time of a process (and of its OS-named threads) over a window."""

    def __init__(self, pid: int) -> None:
        self.proc = psutil.Process(pid)
        self.start: tuple[float, float, dict[str, float]] | None = None
        self.end: tuple[float, float, dict[str, float]] | None = None

    def _threads(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for th in self.proc.threads():
            try:
                name = Path(f"/proc/{self.proc.pid}/task/{th.id}/comm").read_text().strip()
            except OSError:
                continue
            out[name] = out.get(name, 0.0) + th.user_time + th.system_time
        return out

    def _now(self) -> tuple[float, float, dict[str, float]]:
        t = self.proc.cpu_times()
        return (time.monotonic(), t.user + t.system + t.children_user + t.children_system,
                self._threads())

    def mark_start(self) -> None:
        self.start = self._now()

    def mark_end(self) -> None:
        with contextlib.suppress(psutil.NoSuchProcess):
            self.end = self._now()

    def fraction(self) -> float | None:
        if self.start is None or self.end is None:
            return None
        return (self.end[1] - self.start[1]) / max(self.end[0] - self.start[0], 1e-9)

    def thread_fraction(self, name: str) -> float | None:
        if self.start is None or self.end is None or name not in self.end[2]:
            return None
        used = self.end[2][name] - self.start[2].get(name, 0.0)
        return used / max(self.end[0] - self.start[0], 1e-9)


def _leaf(proc: subprocess.Popen, exe: str) -> int:
    """PID of the python process running `exe` behind a `ros2 run` shim (oldest match)."""
    p = psutil.Process(proc.pid)
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        cands = []
        for k in [p, *p.children(recursive=True)]:
            try:
                cmd = " ".join(k.cmdline())
                if "python" in k.name() and exe in cmd:
                    cands.append((k.create_time(), k.pid))
            except psutil.Error:
                continue
        if cands:
            return min(cands)[1]
        time.sleep(0.1)
    return p.pid


def _stop(proc: subprocess.Popen, timeout: float = 10.0) -> None:
    for sig, grace in ((signal.SIGINT, timeout), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
        if proc.poll() is not None:
            return
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            continue


def _served_port(log: Path, proc: subprocess.Popen, timeout: float = 60.0) -> int:
    """The port live_view logged it serves on."""
    from tests.harness.foxglove_client import served_port

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        port = served_port(log.read_text(errors="replace")) if log.exists() else None
        if port is not None:
            return port
        time.sleep(0.2)
    raise RuntimeError(f"live_view did not serve: {log.read_text(errors='replace')[-1500:]}")


def run(duration: float, warmup: float, keep: Path | None, recorder: str, live: bool = False
        ) -> dict[str, Any]:
    work = Path(tempfile.mkdtemp(prefix="loadcell_bench_"))
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(env.get("LOADCELL_BENCH_DOMAIN", 150 + os.getpid() % 60))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_LOG_DIR"] = str(work / "ros_log")
    logs = work / "logs"
    logs.mkdir()
    bags = work / "bags"
    procs: list[subprocess.Popen] = []

    def start(name: str, cmd: list[str]) -> subprocess.Popen:
        f = open(logs / f"{name}.log", "wb")  # noqa: SIM115 - closed right after Popen
        p = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=env,
                             start_new_session=True, stdin=subprocess.DEVNULL)
        f.close()
        procs.append(p)
        return p

    client: Any = None
    try:
        daq = start("sim_daq", ["ros2", "run", "superb_drivers", "sim_daq"])
        live_cpu = None
        if live:
            from tests.harness.foxglove_client import ListeningClient, layout_topics

            lv = start("live_view", ["ros2", "run", "superb_experiments", "live_view",
                                     "--ros-args", "-p", "port:=0"])
            port = _served_port(logs / "live_view.log", lv)
            client = ListeningClient(f"ws://127.0.0.1:{port}", layout_topics()).start()
            if not client.subscribed.wait(60.0):
                raise RuntimeError("the Foxglove client did not subscribe in 60 s")
            live_cpu = CpuWatch(_leaf(lv, "live_view"))
        record_for = duration + warmup
        if recorder == "real":
            rec = start("recorder", ["ros2", "run", "superb_experiments", "recorder",
                                     "--campaign", "loadcell_bench", "--run", "run",
                                     "--duration", f"{record_for:g}", "--bags-root", str(bags),
                                     "--topics", "loadcell/blocks", "diagnostics"])
        else:
            bags.mkdir()
            rec = start("recorder", [sys.executable, __file__, "--_standin-recorder",
                                     str(bags / "standin"), f"{record_for:g}"])
        daq_cpu = CpuWatch(_leaf(daq, "sim_daq"))
        rec_cpu = CpuWatch(_leaf(rec, "recorder"))
        t0 = time.monotonic()
        while time.monotonic() - t0 < warmup:  # imports and discovery: not steady state
            if daq.poll() is not None or rec.poll() is not None:
                break
            time.sleep(0.2)
        watches = [daq_cpu, rec_cpu, *([live_cpu] if live_cpu else [])]
        for w in watches:
            w.mark_start()
        end = t0 + record_for - 0.5
        while time.monotonic() < end and rec.poll() is None and daq.poll() is None:
            time.sleep(0.2)
        for w in watches:
            w.mark_end()
        rec.wait(timeout=record_for + 30.0)
        result: dict[str, Any] = {"duration_s": duration, "recorder": recorder, "live": live}
        if client is not None:
            result["live_client_messages"] = client.stop()
            client = None
            result["live_view_cpu_fraction"] = live_cpu.fraction() if live_cpu else None
        _stop(daq)
        result.update(read_bag(_find_bag(bags)))
        total = daq_cpu.fraction()
        sim_thread = daq_cpu.thread_fraction("sim-daq")
        result["sim_daq_process_cpu_fraction"] = total
        result["simulated_daq_thread_cpu_fraction"] = sim_thread
        # the node's share: the process without the simulated device's own thread
        result["loadcell_node_cpu_fraction"] = (
            None if total is None or sim_thread is None else total - sim_thread)
        result["recorder_cpu_fraction"] = rec_cpu.fraction()
        result["sim_daq_exit"] = daq.returncode
        result["recorder_exit"] = rec.returncode
        return result
    finally:
        if client is not None:
            client.stop()
        for p in reversed(procs):
            _stop(p)
        if keep is not None:
            shutil.copytree(work, keep, dirs_exist_ok=True)
        shutil.rmtree(work, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    args_in = sys.argv[1:] if argv is None else argv
    if args_in[:1] == ["--_standin-recorder"]:
        return _standin_recorder(Path(args_in[1]), float(args_in[2]))
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="recording time, s")
    ap.add_argument("--warmup", type=float, default=4.0, help="start-up time excluded, s")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--keep", type=Path, help="copy logs and the bag to this folder")
    ap.add_argument("--recorder", choices=("auto", "real", "stand-in"), default="auto")
    ap.add_argument("--live", action="store_true",
                    help="also run live_view with one Foxglove client subscribed to the "
                    "shipped layout's topics (docs/foxglove/superb_live.json)")
    ns = ap.parse_args(args_in)
    recorder = _which_recorder() if ns.recorder == "auto" else ns.recorder
    result = run(ns.duration, ns.warmup, ns.keep, recorder, ns.live)
    print_result(result, ns.json)
    ok = result["lost_samples"] == 0 and result["recorded_samples"] > 0
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
