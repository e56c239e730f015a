"""A service server and a client whose response reader can never be matched (used by
test_dds_profiles.py): ``python service_probe.py server`` prints how long sending the response
took, ``python service_probe.py client`` calls it every 0.5 s until stopped.

The client's endpoints are TRANSIENT_LOCAL: its request writer matches the server's VOLATILE
request reader (a writer may offer more), but the server's VOLATILE response writer never matches
the client's TRANSIENT_LOCAL response reader, so the server waits for it as long as its
``service`` profile allows, then drops the response.
"""

from __future__ import annotations

import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

SERVICE = "probe_service"
WAIT_S = 30.0  # bound of every wait (a hang guard)


def server() -> None:
    rclpy.init()
    node = rclpy.create_node("probe_server")
    called_at: list[float] = []

    def answer(_req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        called_at.append(time.monotonic())
        resp.success = True
        return resp

    node.create_service(Trigger, SERVICE, answer)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    print("serving", flush=True)
    deadline = time.monotonic() + WAIT_S
    while not called_at and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)  # the callback and its response's send
    print(f"send_s {time.monotonic() - called_at[0] if called_at else -1.0:.3f}", flush=True)


def client() -> None:
    rclpy.init()
    node = rclpy.create_node("probe_client")
    qos = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)
    cli = node.create_client(Trigger, SERVICE, qos_profile=qos)
    # never "ready" (the response side never matches), and a request sent before the request
    # side matched is lost: call every 0.5 s until the test ends this process (or WAIT_S)
    deadline = time.monotonic() + WAIT_S
    calls = 0
    while time.monotonic() < deadline:
        cli.call_async(Trigger.Request())
        calls += 1
        print(f"called {calls}", flush=True)
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)


if __name__ == "__main__":
    {"server": server, "client": client}[sys.argv[1]]()
