"""Round-trip every superb_msgs interface over DDS between two processes.

A diagnostic for a new machine or a lab network: ``interface_probe serve`` echoes every message
type, answers every service and runs every action; ``interface_probe check`` (another process)
sends a populated instance of each and verifies, by value, what comes back. Service responses,
action feedback and results are filled deterministically from the request's values, so
the checker knows exactly what it must receive.

    ros2 run superb_experiments interface_probe serve
    ros2 run superb_experiments interface_probe check --timeout 20
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from ament_index_python.resources import get_resource
from rclpy.action import ActionClient, ActionServer
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from rosidl_parser import definition as idl

from superb_common import NodeRunner, spin_until

INTERFACE_PACKAGE = "superb_msgs"
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)

_INT_RANGES = {
    "int8": (-128, 127), "uint8": (0, 255), "int16": (-(2**15), 2**15 - 1),
    "uint16": (0, 2**16 - 1), "int32": (-(2**31), 2**31 - 1), "uint32": (0, 2**32 - 1),
    "int64": (-(2**62), 2**62), "uint64": (0, 2**62), "octet": (0, 255), "char": (0, 127),
    "byte": (0, 255),
}


def interface_types(kind: str) -> dict[str, type]:
    """The interfaces of ``superb_msgs`` of one kind (msg, srv or action), from the ament index."""
    content, _ = get_resource("rosidl_interfaces", INTERFACE_PACKAGE)
    module = importlib.import_module(f"{INTERFACE_PACKAGE}.{kind}")
    names = sorted(
        line.split("/", 1)[1].rsplit(".", 1)[0]
        for line in content.splitlines()
        if line.startswith(f"{kind}/") and line.endswith(f".{kind}")
    )
    return {name: getattr(module, name) for name in names}


def _value(slot: Any, rng: np.random.Generator) -> Any:
    if isinstance(slot, idl.BasicType):
        t = slot.typename
        if t in ("double", "float", "long double"):
            # multiples of 1/8 are exact in float32 and float64, so values compare exactly
            return float(rng.integers(-8000, 8000)) / 8.0
        if t == "boolean":
            return bool(rng.integers(0, 2))
        lo, hi = _INT_RANGES[t]
        value = int(rng.integers(lo, hi, endpoint=True))
        if t in ("octet", "byte"):
            return bytes([value])
        if t == "char":
            return chr(value)
        return value
    if isinstance(slot, idl.AbstractString):
        return f"probe-{int(rng.integers(0, 10**6))}"
    if isinstance(slot, idl.Array):
        return [_value(slot.value_type, rng) for _ in range(slot.size)]
    if isinstance(slot, idl.AbstractSequence):
        count = int(rng.integers(1, 4))
        if isinstance(slot, idl.BoundedSequence):
            count = min(count, slot.maximum_size)
        return [_value(slot.value_type, rng) for _ in range(count)]
    if isinstance(slot, idl.NamespacedType):
        module = importlib.import_module(".".join(slot.namespaces))
        return fill(getattr(module, slot.name)(), rng)
    raise TypeError(f"unsupported field type {slot!r}")


def fill(msg: Any, rng: np.random.Generator) -> Any:
    """Populate every field of a message instance with reproducible pseudo-random values."""
    for name, slot in zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES, strict=True):
        value = _value(slot, rng)
        if isinstance(slot, (idl.Array, idl.AbstractSequence)) and isinstance(
            slot.value_type, idl.BasicType
        ) and slot.value_type.typename in ("octet", "byte"):
            value = b"".join(value)
        setattr(msg, name, value)
    return msg


def value_key(msg: Any) -> bytes:
    """Bytes that depend only on a message's values (CDR bytes may differ in their padding)."""
    return repr(msg).encode()


def seeded(msg_type: type, seed_bytes: bytes, salt: int = 0) -> Any:
    """The instance of msg_type that a given request (serialized) maps to."""
    seed = zlib.crc32(seed_bytes) ^ (salt * 2654435761 & 0xFFFFFFFF)
    return fill(msg_type(), np.random.default_rng(seed))


FEEDBACK_COUNT = 3


class ProbeServer(Node):
    """Echoes every message type, answers every service, runs every action."""

    def __init__(self) -> None:
        super().__init__("interface_probe_server")
        self._keep: list[Any] = []
        for name, msg_type in interface_types("msg").items():
            pub = self.create_publisher(msg_type, f"probe/msg/{name}/echo", RELIABLE)
            self._keep.append(pub)
            self._keep.append(
                self.create_subscription(msg_type, f"probe/msg/{name}", pub.publish, RELIABLE)
            )
        for name, srv_type in interface_types("srv").items():
            self._keep.append(
                self.create_service(srv_type, f"probe/srv/{name}", self._answer(srv_type))
            )
        for name, action_type in interface_types("action").items():
            self._keep.append(
                ActionServer(self, action_type, f"probe/action/{name}", self._execute(action_type))
            )
        self.get_logger().info(f"serving {len(self._keep)} probe endpoints")

    @staticmethod
    def _answer(srv_type: Any) -> Callable[[Any, Any], Any]:
        def callback(request: Any, _response: Any) -> Any:
            return seeded(srv_type.Response, value_key(request))

        return callback

    @staticmethod
    def _execute(action_type: Any) -> Callable[[Any], Any]:
        def callback(goal_handle: Any) -> Any:
            goal_bytes = value_key(goal_handle.request)
            for i in range(FEEDBACK_COUNT):
                goal_handle.publish_feedback(seeded(action_type.Feedback, goal_bytes, i + 1))
            goal_handle.succeed()
            return seeded(action_type.Result, goal_bytes)

        return callback


@dataclass
class ProbeResult:
    interface: str
    passed: bool
    detail: str


class ProbeChecker(Node):
    """Sends one populated instance per interface and verifies the answers by value."""

    def __init__(self) -> None:
        super().__init__("interface_probe_checker")
        self.executor_: Any = None

    def _spin_until(self, done: Callable[[], bool], timeout: float) -> bool:
        assert self.executor_ is not None
        return spin_until(self.executor_, done, timeout)

    def check_message(self, name: str, msg_type: type, timeout: float) -> ProbeResult:
        sent = seeded(msg_type, name.encode())
        received: list[Any] = []
        sub = self.create_subscription(
            msg_type, f"probe/msg/{name}/echo", received.append, RELIABLE
        )
        pub = self.create_publisher(msg_type, f"probe/msg/{name}", RELIABLE)
        try:
            matched = self._spin_until(
                lambda: pub.get_subscription_count() > 0 and sub.get_publisher_count() > 0,
                timeout,
            )
            if not matched:
                return ProbeResult(f"msg/{name}", False, "no echo server discovered")
            deadline = time.monotonic() + timeout
            while not received and time.monotonic() < deadline:
                pub.publish(sent)  # resent until the echo path is fully connected
                self._spin_until(lambda: bool(received), 0.5)
            if not received:
                return ProbeResult(f"msg/{name}", False, "no echo received")
            ok = received[0] == sent
            return ProbeResult(f"msg/{name}", ok, "echo equal" if ok else "echo differs")
        finally:
            self.destroy_publisher(pub)
            self.destroy_subscription(sub)

    def check_service(self, name: str, srv_type: Any, timeout: float) -> ProbeResult:
        request = seeded(srv_type.Request, name.encode())
        expected = seeded(srv_type.Response, value_key(request))
        client = self.create_client(srv_type, f"probe/srv/{name}")
        try:
            if not self._spin_until(client.service_is_ready, timeout):
                return ProbeResult(f"srv/{name}", False, "service not available")
            future = client.call_async(request)
            if not self._spin_until(future.done, timeout):
                return ProbeResult(f"srv/{name}", False, "no response")
            ok = future.result() == expected
            return ProbeResult(f"srv/{name}", ok, "response equal" if ok else "response differs")
        finally:
            self.destroy_client(client)

    def check_action(self, name: str, action_type: Any, timeout: float) -> ProbeResult:
        goal = seeded(action_type.Goal, name.encode())
        goal_bytes = value_key(goal)
        feedback: list[Any] = []
        client = ActionClient(self, action_type, f"probe/action/{name}")
        try:
            if not self._spin_until(client.server_is_ready, timeout):
                return ProbeResult(f"action/{name}", False, "action server not available")
            send = client.send_goal_async(goal, feedback_callback=feedback.append)
            if not self._spin_until(send.done, timeout) or not send.result().accepted:
                return ProbeResult(f"action/{name}", False, "goal not accepted")
            result_future = send.result().get_result_async()
            if not self._spin_until(result_future.done, timeout):
                return ProbeResult(f"action/{name}", False, "no result")
            result_ok = result_future.result().result == seeded(action_type.Result, goal_bytes)
            expected_fb = [
                seeded(action_type.Feedback, goal_bytes, i + 1) for i in range(FEEDBACK_COUNT)
            ]
            got_fb = [f.feedback for f in feedback]
            # feedback is best effort in ROS 2 actions; every one that arrived must be right
            fb_ok = bool(got_fb) and all(f in expected_fb for f in got_fb)
            ok = result_ok and fb_ok
            detail = f"result {'equal' if result_ok else 'differs'}, feedback {len(got_fb)}/" \
                f"{FEEDBACK_COUNT} {'equal' if fb_ok else 'wrong or missing'}"
            return ProbeResult(f"action/{name}", ok, detail)
        finally:
            client.destroy()

    def run_all(self, timeout: float) -> list[ProbeResult]:
        results = [self.check_message(n, t, timeout) for n, t in interface_types("msg").items()]
        results += [self.check_service(n, t, timeout) for n, t in interface_types("srv").items()]
        results += [self.check_action(n, t, timeout) for n, t in interface_types("action").items()]
        return results


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="interface_probe",
        description="Round-trip every superb_msgs message, service and action over DDS between "
        "two processes: run 'serve' in one and 'check' in another.",
    )
    sub = parser.add_subparsers(dest="mode", required=True)
    sub.add_parser("serve", help="echo messages, answer services, run actions until Ctrl-C")
    check = sub.add_parser("check", help="send every interface to a server and verify answers")
    check.add_argument("--timeout", type=float, default=20.0,
                       help="seconds to wait per interface (default 20)")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args_with_ros = sys.argv if argv is None else argv
    args = parse_args(remove_ros_args(args_with_ros)[1:])
    # a SingleThreadedExecutor (what rclpy.spin uses): few messages, an action server
    with NodeRunner(args_with_ros, executor="single") as runner:
        if args.mode == "serve":
            runner.add(ProbeServer())
            runner.spin()
            return 0
        checker = runner.add(ProbeChecker())
        checker.executor_ = runner.executor
        results = checker.run_all(args.timeout)
        for r in results:
            print(f"{'PASS' if r.passed else 'FAIL'}  {r.interface:32s} {r.detail}")
        failed = sum(not r.passed for r in results)
        print(f"{len(results) - failed} interfaces passed, {failed} failed")
        return 0 if failed == 0 else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
