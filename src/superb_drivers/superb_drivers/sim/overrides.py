"""What the simulated rig sets differently from the real rig's parameter files, in one place.

Every layout of the simulated rig (sim_rig's composed drive_node and loadcell_node,
``bringup sim``, ``bringup sim --layout processes``, the end-to-end tests) takes its differences
from the rig's files from here, and a test (test/sim/test_overrides.py) refuses any other. Two
kinds:

- :data:`SIM_WIRING`: where the simulated devices are (interface, channel, node ids, the model
  set): given by the layout, which knows its sockets; these always win.
- :data:`SIM_OVERRIDES`: values that differ from the rig's files, each with why. They are
  *defaults* of the simulated graph: a parameter file or ``-p name:=value`` given for the node
  still wins (sim_rig declares them as the parameters' defaults, the process layouts put them
  before the caller's arguments).

The drive master's watchdogs are the rig's: its cycle is lock-stepped with the simulated drives
(``drive.lock_step``). The request timeouts (SDO, state commands) and the other nodes' timeouts
are still wider than the rig's, because those run on the wall clock of a shared machine
(docs/testing.md, "The simulation's overrides") until the nodes run on /clock.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

__all__ = ["COMPOSED_OVERRIDES", "RIG_FILES", "SIM_OVERRIDES", "SIM_WIRING", "SimOverride",
           "cli_args", "is_allowed", "rig_file", "sim_node_defaults"]


@dataclass(frozen=True)
class SimOverride:
    """One value of the simulated graph that differs from the real rig's files."""

    value: Any
    why: str
    #: a simulation-only parameter (drive_node refuses it on a bus to real drives)
    simulated_bus_only: bool = False


_LOADED_CPU = "the simulation runs on the wall clock of a shared, loaded machine"

#: node name -> parameter -> value of the simulated graph (see the module docstring)
SIM_OVERRIDES: Mapping[str, Mapping[str, SimOverride]] = {
    "drive_node": {
        # (the watchdogs of the cycle are the rig's: the cycle is lock-stepped with the
        # simulated drives, sync_clock auto; docs/drives.md, "Simulated time")
        "sync_catch_up": SimOverride(0.1, "rig 0 (simulation only): the lock-stepped cycle's "
                                     "stamps may lag the wall clock, which the other nodes "
                                     "still run on, by this much at rest before they slip",
                                     simulated_bus_only=True),
        "sync_catch_up_in_profile": SimOverride(0.5, "rig 0; as sync_catch_up, while a profile "
                                                "runs (a slip mid-motion jolts the plant)",
                                                simulated_bus_only=True),
        "sdo_timeout": SimOverride(2.0, "rig 0.5 s; the simulated drives answer SDOs from a "
                                   "thread that shares the CPU with the whole graph"),
        "state_timeout": SimOverride(5.0, "rig 1 s; as sdo_timeout"),
    },
    "loadcell_node": {
        "link_timeout": SimOverride(1.0, f"rig 0.25 s; {_LOADED_CPU}"),
        "drive_state_timeout": SimOverride(1.0, f"rig 0.5 s; {_LOADED_CPU}"),
    },
    "sequencer": {
        "drive_timeout": SimOverride(1.5, f"rig 0.5 s; {_LOADED_CPU}"),
        "loadcell_timeout": SimOverride(1.5, f"rig 0.5 s; {_LOADED_CPU}"),
        "motion_margin": SimOverride(20.0, f"rig 5 s; {_LOADED_CPU}"),
        "flush_time": SimOverride(1.0, f"rig 0.2 s; {_LOADED_CPU}: messages stay longer in "
                                  "flight to the recorder"),
    },
}

#: node name -> parameter -> the further values of sim_rig's composed drive_node (plant, drives
#: and master in one process): sim_rig's own parameters of the same names set them
COMPOSED_OVERRIDES: Mapping[str, Mapping[str, SimOverride]] = {
    "drive_node": {
        "sync_rate": SimOverride(500.0, "rig 1000 Hz; plant, simulated drives and master share "
                                 "one Python process (sim_rig sync_rate)"),
        "auto_confirm_lock": SimOverride(True, "no operator beside sim_rig (sim_rig "
                                         "auto_confirm_lock)"),
    },
}

#: node name -> parameters the layout sets to reach the simulated devices (always win)
SIM_WIRING: Mapping[str, frozenset[str]] = {
    "drive_node": frozenset({"interface", "channel", "node_ids", "params_set"}),
    "loadcell_node": frozenset({"interface", "channel"}),
    "sequencer": frozenset({"bags_root"}),
    "recorder": frozenset({"bags_root"}),
}


#: the rig's parameter file of each driver node (superb_drivers' config/)
RIG_FILES: Mapping[str, str] = {"drive_node": "drives.yaml", "loadcell_node": "loadcell_node.yaml"}


def rig_file(node: str) -> Path:
    """The rig's parameter file of ``node``: in superb_drivers' config/, beside the drives' EDS
    (installed, or the source tree's)."""
    from superb_drivers.drive.eds import default_eds_path

    return Path(default_eds_path()).parent / RIG_FILES[node]


def sim_node_defaults(node: str, file: Path | None = None,
                      overrides: bool = True) -> dict[str, Any]:
    """The defaults of a driver node in sim_rig: the rig's file of the node (``file``, else
    :func:`rig_file`) without the wiring, then (``overrides``) :data:`SIM_OVERRIDES` over it."""
    text = (file or rig_file(node)).read_text()
    values = dict(yaml.safe_load(text)[node]["ros__parameters"])
    skip = SIM_WIRING.get(node, frozenset()) | set(COMPOSED_OVERRIDES.get(node, {}))
    out = {name: value for name, value in values.items() if name not in skip}
    if overrides:
        out.update({name: o.value for name, o in SIM_OVERRIDES.get(node, {}).items()})
    return out


def _text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def cli_args(node: str, real_bus: bool = False) -> tuple[str, ...]:
    """``-p name:=value`` arguments of :data:`SIM_OVERRIDES` for ``node`` (none if it has
    none), to go *before* the caller's own arguments (a later ``-p`` wins in rclpy).
    ``real_bus``: without the simulation-only ones (for a node on a bus it does not count as
    simulated)."""
    return tuple(a for name, o in SIM_OVERRIDES.get(node, {}).items()
                 if not (real_bus and o.simulated_bus_only)
                 for a in ("-p", f"{name}:={_text(o.value)}"))


def is_allowed(node: str, name: str, value: Any) -> str | None:
    """None when the simulated graph may set ``name`` of ``node`` to ``value``, else why not."""
    if name in SIM_WIRING.get(node, frozenset()):
        return None
    override = (SIM_OVERRIDES.get(node, {}).get(name)
                or COMPOSED_OVERRIDES.get(node, {}).get(name))
    if override is None:
        return f"{node}.{name} is not an override of the simulated rig (sim/overrides.py)"
    if _text(override.value) != _text(value):
        return (f"{node}.{name} = {value!r} in the simulated graph, but sim/overrides.py says "
                f"{override.value!r}")
    return None
