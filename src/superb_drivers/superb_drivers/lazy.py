"""Names of a subpackage loaded on first use (PEP 562), for the subpackages' ``__init__``.

Importing one module of a subpackage (``superb_drivers.drive.units``) runs its ``__init__``;
with these hooks that loads none of the other modules (nor canopen, nor rclpy): a name of the
public API is imported from its module when it is first asked for. Imports nothing of the
project.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(package: str, homes: Mapping[str, str]
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` of ``package``: a name of ``homes`` (name -> module of the
    package) is imported from that module on first use and then kept in the package;
    AttributeError for any other name. ``__dir__`` lists the package's names and its
    ``__all__``."""

    def getattr_(name: str) -> Any:
        home = homes.get(name)
        if home is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{home}"), name)
        setattr(sys.modules[package], name, value)
        return value

    def dir_() -> list[str]:
        module = sys.modules[package]
        return sorted([*vars(module), *getattr(module, "__all__", ())])

    return getattr_, dir_
