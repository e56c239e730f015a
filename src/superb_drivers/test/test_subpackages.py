"""Every subpackage of superb_drivers names its public API in ``__all__``, loaded on first use."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

SUBPACKAGES = ("drive", "sim", "loadcell", "commissioning", "drive_node", "loadcell_node",
               "sim_rig", "lifecycle")


@pytest.mark.parametrize("name", SUBPACKAGES)
def test_every_public_name_resolves(name: str) -> None:
    package = importlib.import_module(f"superb_drivers.{name}")
    assert package.__all__, f"superb_drivers.{name} names no public API"
    assert len(set(package.__all__)) == len(package.__all__)
    for public in package.__all__:
        value = getattr(package, public)
        assert value is not None
        assert public in dir(package)
    with pytest.raises(AttributeError):
        _ = package.no_such_name


@pytest.mark.parametrize("name", SUBPACKAGES)
def test_importing_the_package_loads_none_of_its_modules(name: str) -> None:
    """A fresh interpreter: the package alone loads neither its modules nor canopen."""
    code = (f"import sys, superb_drivers.{name}; "
            f"print(sorted(m for m in sys.modules if m.startswith('superb_drivers.{name}.') "
            "or m == 'canopen'))")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True, timeout=60)
    assert out.stdout.strip() == "[]"
