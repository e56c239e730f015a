"""How long a reliable DDS topic stays silent after a short link outage between two hosts.

    sudo -E env PATH=$PATH python benchmarks/dds_partition.py [--outage 0.5] [--repeat 2] [--json]

Two network namespaces (tests/harness/netns.py) stand for the rig and the lab host. In the rig
namespace a publisher sends a reliable topic (KEEP_LAST ``depth``, ``rate`` Hz, ``size`` bytes,
like loadcell/blocks: 100 Hz, 4.2 KB, depth 1000; or drive/state: 20 Hz, small, depth 10); in
the lab namespace a subscriber records when each message arrives. Mid-stream the link goes down
for ``--outage`` s. Per case it prints the subscriber's longest silence (the gap between two
receptions around the outage), how long after the link came back the last message sent during
the outage arrived (the repair), and how many messages never arrived. Each case runs with Fast
DDS' defaults and with the writer profile ``--profile`` (FASTRTPS_DEFAULT_PROFILES_FILE), to see
what the heartbeat period does. Needs root and iproute2.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.harness.netns import TwoHosts, missing_prerequisite  # noqa: E402  (after sys.path)

#: the publisher: seq (8 bytes), send time (8 bytes), padding to ``size``; exits after ``seconds``
PUBLISHER = r"""
import struct, sys, time
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import UInt8MultiArray
depth, rate, size = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
seconds = float(sys.argv[4])
rclpy.init()
node = rclpy.create_node("partition_pub")
pub = node.create_publisher(UInt8MultiArray, "probe", QoSProfile(depth=depth,
                            reliability=ReliabilityPolicy.RELIABLE))
deadline = time.monotonic() + 30.0
while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
print("matched" if pub.get_subscription_count() else "unmatched", flush=True)
if not pub.get_subscription_count():
    sys.exit(1)
msg = UInt8MultiArray()
pad = bytes(max(0, size - 16))
t0, k = time.monotonic(), 0
while time.monotonic() - t0 < seconds:
    msg.data = struct.pack("<qd", k, time.time()) + pad
    pub.publish(msg)
    k += 1
    time.sleep(max(0.0, t0 + k / rate - time.monotonic()))
print("sent", k, flush=True)
time.sleep(3.0)  # let the last ones be repaired
"""

#: the subscriber: prints "seq send_time receive_time" per message until killed
SUBSCRIBER = r"""
import struct, sys, time
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import UInt8MultiArray
rclpy.init()
node = rclpy.create_node("partition_sub")
out = []
def on_msg(data):
    k, sent = struct.unpack_from("<qd", data, 16)  # CDR header, layout (2 x uint32), length
    out.append(f"{k} {sent:.6f} {time.time():.6f}")
node.create_subscription(UInt8MultiArray, "probe", on_msg,
                         QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE), raw=True)
deadline = time.monotonic() + float(sys.argv[1])
while time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
print("\n".join(out), flush=True)
"""

PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="lab_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>{hb_ns}</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
"""


def run_case(hosts: TwoHosts, env: dict[str, str], depth: int, rate: float, size: int,
             outage: float, seconds: float = 4.0) -> dict[str, Any]:
    sub = subprocess.Popen([*hosts.lab.prefix(), sys.executable, "-c", SUBSCRIBER,
                            str(seconds + 12)], env=env, stdout=subprocess.PIPE, text=True,
                           stdin=subprocess.DEVNULL)
    pub = subprocess.Popen([*hosts.rig.prefix(), sys.executable, "-c", PUBLISHER, str(depth),
                            str(rate), str(size), str(seconds)], env=env,
                           stdout=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    try:
        assert pub.stdout is not None
        if pub.stdout.readline().strip() != "matched":
            return {"depth": depth, "rate_hz": rate, "size_b": size,
                    "error": "the publisher did not match the subscriber within 30 s"}
        time.sleep(1.5)
        out = hosts.start_outage(outage)
        while not out.done():
            time.sleep(0.01)
        down, up = out.times()
        sent_line = pub.stdout.readline().split()
        sent = int(sent_line[1])
        pub.wait(30)
        lines, _ = sub.communicate(timeout=seconds + 30)
    finally:
        for p in (pub, sub):
            if p.poll() is None:
                p.kill()
                p.wait(10)
    rows = [tuple(float(x) for x in ln.split()) for ln in lines.splitlines() if ln.strip()]
    recv = sorted(r[2] for r in rows)
    got = {int(r[0]) for r in rows}
    gaps = [b - a for a, b in itertools.pairwise(recv) if a >= down - 1.0]
    during = [r for r in rows if down <= r[1] <= up]
    repaired = max((r[2] for r in during), default=float("nan")) - up
    first_new = min((r[2] for r in rows if r[1] > up), default=float("nan")) - up
    return {"depth": depth, "rate_hz": rate, "size_b": size, "outage_s": round(up - down, 3),
            "sent": sent, "lost": sent - len(got), "longest_silence_s": round(max(gaps), 3),
            "repair_after_up_s": round(repaired, 3),
            "first_new_after_up_s": round(first_new, 3)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--outage", type=float, default=0.5)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--heartbeat-ms", type=float, nargs="+", default=[0.0, 100.0],
                        help="writer heartbeat periods to try (0 = Fast DDS' default, 3 s)")
    parser.add_argument("--cases", nargs="+", default=["1000:100:4200", "10:20:200",
                                                       "100:100:4200"],
                        help="depth:rate_hz:size_bytes")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(3))  # the namespaces are removed on exit
    reason = missing_prerequisite()
    if reason:
        print(f"needs network namespaces: {reason}", file=sys.stderr)
        return 2
    results = []
    with TwoHosts(f"sbdp{os.getpid() % 10000}") as hosts, tempfile.TemporaryDirectory(
            dir=ROOT / "log") as tmp:
        for hb in args.heartbeat_ms:
            env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET",
                       ROS_DOMAIN_ID=str(150 + os.getpid() % 50))
            if hb:
                profile = Path(tmp) / f"hb{hb:g}.xml"
                profile.write_text(PROFILE.format(hb_ns=int(hb * 1e6)))
                env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
            for case in args.cases:
                depth, rate, size = case.split(":")
                for _ in range(args.repeat):
                    res = run_case(hosts, env, int(depth), float(rate), int(size), args.outage)
                    res["heartbeat_ms"] = hb or "default"
                    results.append(res)
                    if not args.json:
                        print(res, flush=True)
    if args.json:
        print(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
