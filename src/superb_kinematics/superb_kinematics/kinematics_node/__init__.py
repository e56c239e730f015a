"""kinematics_node: the ROS node of the mechanism model (``kinematics_node`` executable).

- :mod:`.node`: ``KinematicsNode`` and ``main``;
- :mod:`.drain`: ``SubscriptionDrain``, joint_states taken in batches off the executor.

The ROS-free model it serves is the rest of :mod:`superb_kinematics`.

The public API is :data:`__all__`, loaded on first use (PEP 562 ``__getattr__``): importing one
module of this package does not load the others.
"""

from __future__ import annotations

import importlib
from typing import Any

_HOME = {
    "KinematicsNode": "node",
    "main": "node",
}

__all__ = [
    "KinematicsNode",
    "main",
]


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{home}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
