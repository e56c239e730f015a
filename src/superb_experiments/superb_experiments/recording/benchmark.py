"""Measure the recorder: CPU at the full rig rate, bag sizes and merge, data lost at SIGKILL.

    source scripts/env.sh
    python -m superb_experiments.recording.benchmark cpu [--seconds 10] [--compression none zstd]
    python -m superb_experiments.recording.benchmark sigkill [--kills 8]

Starts a real ``recorder`` process (``ros2 run``) on a private ROS domain, publishes the rig's
topics from this process (100 load-cell blocks/s of 100 samples, joint_states and
end_effector_state at 250 Hz, wrench 100 Hz, drive/state 20 Hz) and prints JSON. The load-cell
blocks carry noisy signals (a pool of 5 s of them, longer than a segment and an mcap chunk), so
that compression figures are not those of constant data. ``cpu`` records one run per
``--compression`` value, each with a fresh recorder, and reports per value the recorder's CPU,
the blocks published, recorded and their gaps, the bytes of the segments and of the merged file
and the merge's duration.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.qos import QoSProfile
from ruamel.yaml import YAML
from sensor_msgs.msg import JointState

from superb_common import NodeRunner, spin_until
from superb_experiments.recording.provenance import checkout_root
from superb_experiments.recording.reader import open_run
from superb_experiments.recording.recover import recover
from superb_msgs.msg import DriveState, EndEffectorState, LoadCellBlock
from superb_msgs.srv import StartRecording, StopRecording

BLOCKS = "/loadcell/blocks"


def committed(run_dir: Path, topic: str) -> int:
    try:
        meta = YAML(typ="safe").load((run_dir / "metadata.yaml").read_text())
    except Exception:
        return 0
    for entry in meta["rosbag2_bagfile_information"]["topics_with_message_count"]:
        if entry["topic_metadata"]["name"] == topic:
            return int(entry["message_count"])
    return 0


class Rig(Node):
    """Publishes the rig topics at their nominal rates while ``on``; counts blocks."""

    def __init__(self) -> None:
        super().__init__("recorder_benchmark")
        q = QoSProfile(depth=1000)
        self.pb = self.create_publisher(LoadCellBlock, "loadcell/blocks", q)
        self.pj = self.create_publisher(JointState, "joint_states", q)
        self.pe = self.create_publisher(EndEffectorState, "end_effector_state", q)
        self.pw = self.create_publisher(WrenchStamped, "loadcell/wrench", q)
        self.pd = self.create_publisher(DriveState, "drive/state", q)
        self.start = self.create_client(StartRecording, "recorder/start")
        self.stop = self.create_client(StopRecording, "recorder/stop")
        n = 100
        self.pool = noisy_blocks(500, n)
        self.block = self.pool[0]
        self.joints = JointState(name=["actuator_1", "actuator_2"], position=[0.0, 0.0],
                                 velocity=[0.0, 0.0], effort=[0.0, 0.0])
        self.on = False
        self.blocks = 0
        self.ticks = 0
        self.executor_: Any = None  # the runner's, set by main()
        self.create_timer(1 / 250, self.tick)

    def tick(self) -> None:
        if not self.on:
            return
        k = self.ticks
        self.ticks += 1
        self.pj.publish(self.joints)
        self.pe.publish(EndEffectorState())
        if k % 5 in (0, 2):  # 100 Hz
            self.block = self.pool[self.blocks % len(self.pool)]
            self.block.first_sample_index = self.blocks * 100
            self.pb.publish(self.block)
            self.blocks += 1
            self.pw.publish(WrenchStamped())
        if k % 12 == 0:
            self.pd.publish(DriveState())

    def spin_until(self, cond: Any, timeout: float) -> bool:
        return spin_until(self.executor_, cond, timeout, period=0.005)

    def call(self, client: Any, req: Any) -> Any:
        if not self.spin_until(client.service_is_ready, 30):
            raise TimeoutError(client.srv_name)
        future = client.call_async(req)
        self.spin_until(future.done, 30)
        return future.result()


def scratch() -> Path:
    """A fresh folder for the bags, in the checkout's ignored log/ (nothing outside the repo)."""
    root = checkout_root() / "log" / "recording_benchmark"
    root.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(dir=root))


def noisy_blocks(count: int, n: int) -> list[LoadCellBlock]:
    """``count`` load-cell blocks of ``n`` samples: three 24-bit cells carrying a slow force
    signal plus a few counts of noise, and the forces derived from them."""
    rng = np.random.default_rng(7)
    blocks = []
    for i in range(count):
        t = (i * n + np.arange(n)) / 1e4
        signal_counts = 2e5 * np.sin(2 * np.pi * 3.0 * t)[:, None] * np.array([1.0, -0.5, 0.5])
        raw = (4_000_000 + signal_counts + rng.normal(0, 30, (n, 3))).astype(np.int32)
        forces = ((raw - 4_000_000) * 2.5e-5).astype(np.float32)
        block = LoadCellBlock(sample_rate=1e4, sample_count=n, tared=True)
        block.raw_counts = raw.ravel()
        block.cell_forces = forces.ravel()
        block.fx = (forces[:, 1] + forces[:, 2]).astype(np.float32)
        block.fy = forces[:, 0].copy()
        block.mz = (0.13 * (forces[:, 2] - forces[:, 1])).astype(np.float32)
        block.saturation = np.zeros(n, np.uint8)
        blocks.append(block)
    return blocks


def start_recorder(bags: Path, compression: str = "none") -> subprocess.Popen:
    return subprocess.Popen(
        ["ros2", "run", "superb_experiments", "recorder", "--ros-args", "-p",
         f"bags_root:={bags}", "-p", "progress_period:=0.0", "-p",
         f"compression:={compression}"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def merge_report(run_dir: Path) -> dict[str, Any]:
    try:
        merge = YAML(typ="safe").load((run_dir / "run.yaml").read_text()).get("merge") or {}
    except Exception:
        return {}
    return merge if merge.get("state") in ("done", "failed") else {}


def bench_cpu(rig: Rig, seconds: float, compression: str) -> dict[str, Any]:
    bags = scratch() / "bags"
    rec = start_recorder(bags, compression)
    rig.blocks = 0
    try:
        rig.spin_until(lambda: rig.pb.get_subscription_count() > 0, 30)
        res = rig.call(rig.start, StartRecording.Request(campaign="bench", run_id="cpu"))
        assert res.success, res.message
        rig.on = True
        t_on = time.monotonic()
        rig.spin_until(lambda: False, 1.0)  # warm-up
        c0, w0, b0 = cpu_seconds(rec.pid), time.monotonic(), rig.blocks
        rig.spin_until(lambda: False, seconds)
        c1, w1, b1 = cpu_seconds(rec.pid), time.monotonic(), rig.blocks
        rig.on = False
        run_dir = bags / "bench" / "cpu"
        complete = rig.spin_until(lambda: committed(run_dir, BLOCKS) >= rig.blocks, 20)
        res = rig.call(rig.stop, StopRecording.Request(reason="completed"))
        rig.spin_until(lambda: bool(merge_report(run_dir)), 120)
        merge = merge_report(run_dir)
        with open_run(run_dir) as run:
            idx = [m.first_sample_index for _, m in run.read("loadcell/blocks")]
        gaps = int(np.count_nonzero(np.diff(idx) != 100))
        return {"recorder_cpu_cores": round((c1 - c0) / (w1 - w0), 3),
                "blocks_per_s": round((b1 - b0) / (w1 - w0), 1),
                "messages_written": res.messages_written, "blocks_published": rig.blocks,
                "blocks_recorded": len(idx), "block_gaps": gaps, "all_committed": complete,
                "published_s": round(w1 - t_on, 1),
                "segment_bytes": merge.get("bytes_before"), "segments": merge.get("segments"),
                "merged_bytes": merge.get("bytes_after"), "merge_s": merge.get("seconds"),
                "merge_state": merge.get("state", "not finished")}
    finally:
        rec.send_signal(signal.SIGINT)
        rec.wait(60)
        shutil.rmtree(bags.parent, ignore_errors=True)


def bench_sigkill(rig: Rig, kills: int) -> dict[str, Any]:
    rng = random.Random(1)
    losses = []
    for k in range(kills):
        bags = scratch() / "bags"
        rec = start_recorder(bags)
        rig.spin_until(lambda: rig.start.service_is_ready()
                       and rig.pb.get_subscription_count() > 0, 30)
        res = rig.call(rig.start, StartRecording.Request(campaign="kill", run_id=f"r{k}"))
        if res is None or not res.success:
            raise RuntimeError(f"kill {k}: start failed: {res and res.message}")
        rig.blocks = 0
        rig.on = True
        rig.spin_until(lambda: False, 1.5 + rng.random())
        sent = rig.blocks
        os.killpg(rec.pid, signal.SIGKILL)
        rec.wait()
        rig.on = False
        run_dir = bags / "kill" / f"r{k}"
        recover(run_dir)
        with open_run(run_dir) as run:
            kept = sum(1 for _ in run.messages(topics=["loadcell/blocks"]))
        losses.append((sent - kept) / 100)
        shutil.rmtree(bags.parent, ignore_errors=True)
        # the killed recorder's service lingers in discovery until its lease expires
        rig.spin_until(lambda: not rig.start.service_is_ready(), 60)
    return {"kills": kills, "max_loss_s": max(losses), "mean_loss_s": round(
        float(np.mean(losses)), 3), "losses_s": losses}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("what", choices=["cpu", "sigkill"])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--kills", type=int, default=8)
    parser.add_argument("--compression", nargs="+", choices=["none", "zstd"],
                        default=["none", "zstd"], help="cpu: one run per value")
    parser.add_argument("--json", action="store_true", help="print JSON (the only output)")
    parser.add_argument("--domain", type=int, default=177)
    args = parser.parse_args(argv)
    os.environ["ROS_DOMAIN_ID"] = str(args.domain)
    with NodeRunner(executor="single") as runner:
        rig = runner.add(Rig())
        rig.executor_ = runner.executor
        if args.what == "cpu":
            out: dict[str, Any] = {c: bench_cpu(rig, args.seconds, c) for c in args.compression}
        else:
            out = bench_sigkill(rig, args.kills)
        print(json.dumps(out, indent=1 if not args.json else None))
    return 0


if __name__ == "__main__":
    sys.exit(main())
