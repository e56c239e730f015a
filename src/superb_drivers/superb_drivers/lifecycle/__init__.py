"""lifecycle: the lifecycle (managed node) machinery shared by the driver nodes.

- :mod:`.managed`: ``ManagedDriver``, an ``rclpy.lifecycle`` node with serialised, checked
  transitions, bring-up with configure retries and recovery.

The public API is :data:`__all__`, loaded on first use (PEP 562 ``__getattr__``): importing one
module of this package does not load the others.
"""

from __future__ import annotations

from superb_drivers.lazy import lazy_exports

_HOME = {
    "ManagedDriver": "managed",
}

__all__ = [
    "ManagedDriver",
]


__getattr__, __dir__ = lazy_exports(__name__, _HOME)
