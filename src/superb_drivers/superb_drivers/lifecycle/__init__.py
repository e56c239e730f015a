"""lifecycle: the lifecycle (managed node) machinery shared by the driver nodes.

- :mod:`.managed`: ``ManagedDriver``, an ``rclpy.lifecycle`` node with serialised, checked
  transitions, bring-up with configure retries and recovery.

The public API is :data:`__all__`, loaded on first use (PEP 562 ``__getattr__``): importing one
module of this package does not load the others.
"""

from __future__ import annotations

import importlib
from typing import Any

_HOME = {
    "ManagedDriver": "managed",
}

__all__ = [
    "ManagedDriver",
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
