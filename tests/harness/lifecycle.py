"""Lifecycle services of a node under test: its state and transitions by label, over DDS."""

from __future__ import annotations

from typing import Any

#: s one get_state attempt waits: a response can be lost right after discovery (the service
#: answered before it matched this client's response reader; rmw_fastrtps: "failed to send
#: response (timeout)"), so the idempotent query is asked again rather than waited for
STATE_ATTEMPT_S = 2.0


def _clients(graph: Any, node_name: str) -> tuple[Any, Any]:
    from lifecycle_msgs.srv import ChangeState, GetState

    clients: dict[str, tuple[Any, Any]] = graph.__dict__.setdefault("_lifecycle_clients", {})
    if node_name not in clients:  # one pair per graph (its test node) and node under test
        clients[node_name] = (
            graph.node.create_client(GetState, f"/{node_name}/get_state"),
            graph.node.create_client(ChangeState, f"/{node_name}/change_state"))
    return clients[node_name]


def state(graph: Any, node_name: str, timeout: float = 20.0) -> str:
    """The node's lifecycle state label (unconfigured, inactive, active, ...)."""
    from lifecycle_msgs.srv import GetState

    from tests.harness.ros_graph import WaitTimeout

    get, _change = _clients(graph, node_name)
    graph.wait_for_service(get, timeout)
    attempts = max(1, round(timeout / STATE_ATTEMPT_S))
    for attempt in range(attempts):
        future = get.call_async(GetState.Request())
        try:
            reply = graph.wait_future(future, timeout / attempts, f"{node_name}/get_state")
            return str(reply.current_state.label)
        except WaitTimeout:
            get.remove_pending_request(future)
            if attempt == attempts - 1:
                raise
    raise AssertionError("unreachable")


def transition(graph: Any, node_name: str, label: str, timeout: float = 60.0) -> bool:
    """Request the transition ``label`` (configure, activate, deactivate, cleanup, shutdown);
    whether it succeeded."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState

    _get, change = _clients(graph, node_name)
    req = ChangeState.Request(transition=Transition(label=label))
    return bool(graph.call(change, req, timeout=timeout).success)


def wait_for_state(graph: Any, node_name: str, wanted: str, timeout: float) -> None:
    """Wait until the node reports ``wanted``."""
    seen: list[str] = []

    def reached() -> bool:
        seen.append(state(graph, node_name))
        return seen[-1] == wanted

    graph.wait_until(reached, timeout, f"{node_name} {wanted} (last seen: {seen[-1:]})")
