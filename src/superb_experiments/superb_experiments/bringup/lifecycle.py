"""A client of one lifecycle node's standard services (``<node>/get_state``,
``<node>/change_state``), every call bounded in time.

A response can be lost right after discovery: the service answers before it has matched this
client's response reader (rmw_fastrtps logs "failed to send response (timeout)") and the client
would wait forever. So a state query is asked again after a short attempt (it is idempotent),
and a transition whose answer never came is judged by the state the node is in afterwards.
"""

from __future__ import annotations

from typing import Any

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState

#: s a configure may take on the node's side (it waits for the hardware, bounded by the
#: driver's own timeouts)
CHANGE_TIMEOUT_S = 60.0
#: s one get_state attempt waits before it is asked again
STATE_ATTEMPT_S = 2.0
#: the state a successful transition leaves the node in
GOAL_STATE = {"configure": "inactive", "activate": "active", "deactivate": "inactive",
              "cleanup": "unconfigured", "shutdown": "finalized"}


class LifecycleClient:
    """``runner``: a superb_common NodeRunner whose executor spins ``node``."""

    def __init__(self, runner: Any, node: Any, target: str) -> None:
        self.runner = runner
        self.target = target
        self._get = node.create_client(GetState, f"/{target}/get_state")
        self._change = node.create_client(ChangeState, f"/{target}/change_state")

    def ready(self) -> bool:
        return bool(self._get.service_is_ready() and self._change.service_is_ready())

    def wait_ready(self, timeout: float) -> bool:
        return bool(self.runner.spin_until(self.ready, timeout))

    def _call(self, client: Any, request: Any, timeout: float) -> Any:
        if not client.service_is_ready() and not self.runner.spin_until(
                client.service_is_ready, min(timeout, 5.0)):
            return None
        future = client.call_async(request)
        if not self.runner.spin_until(future.done, timeout):
            client.remove_pending_request(future)
            return None
        return future.result()

    def state(self, timeout: float = 10.0) -> str:
        """The state's label, or 'unreachable' when the node does not answer within
        ``timeout`` s (asked again every STATE_ATTEMPT_S: a lost answer is not a dead node)."""
        attempts = max(1, round(timeout / STATE_ATTEMPT_S))
        for _ in range(attempts):
            res = self._call(self._get, GetState.Request(), timeout / attempts)
            if res is not None:
                return str(res.current_state.label)
        return "unreachable"

    def change(self, label: str, timeout: float = CHANGE_TIMEOUT_S) -> bool:
        """Request the transition ``label``; whether it succeeded (False: refused, failed, or
        no answer in ``timeout`` s and the node not in the transition's goal state)."""
        res = self._call(self._change, ChangeState.Request(transition=Transition(label=label)),
                         timeout)
        if res is None:  # the answer may be lost, not the transition: look at the state
            return GOAL_STATE.get(label) == self.state()
        return bool(res.success)
