"""A client of one lifecycle node's standard services (``<node>/get_state``,
``<node>/change_state``), every call bounded in time."""

from __future__ import annotations

from typing import Any

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState

#: s a configure may take on the node's side (it waits for the hardware, bounded by the
#: driver's own timeouts)
CHANGE_TIMEOUT_S = 60.0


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

    def state(self, timeout: float = 5.0) -> str:
        """The state's label, or 'unreachable' when the node does not answer."""
        res = self._call(self._get, GetState.Request(), timeout)
        return "unreachable" if res is None else str(res.current_state.label)

    def change(self, label: str, timeout: float = CHANGE_TIMEOUT_S) -> bool:
        """Request the transition ``label``; whether it succeeded (False: refused, failed or no
        answer in ``timeout`` s)."""
        res = self._call(self._change, ChangeState.Request(transition=Transition(label=label)),
                         timeout)
        return bool(res is not None and res.success)
