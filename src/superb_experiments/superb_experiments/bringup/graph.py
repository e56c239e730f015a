"""The processes of the rig's graph and of the simulated one, in start order.

rig: drive_node and loadcell_node (``--managed``: they wait for the bring-up's transitions),
kinematics_node, recorder, sequencer, each with its file of :mod:`.config` (then the extra files
given, which override it). sim: sim_rig (its drive_node and loadcell_node left unconfigured with
``bring_up:=false``, the bring-up sends their transitions as on the rig), kinematics_node,
recorder and sequencer, each with the rig's file of :mod:`.config` and the simulation's
overrides over it (superb_drivers.sim.overrides: wider wall-clock watchdogs; locks are left to
an operator), as ``make demo`` runs them; files the caller adds win over those.
sim, layout processes: the simulated devices in a process of their own (sim_devices), drive_node
(with its cyclic process) and loadcell_node in theirs as on the rig, with the rig's files, the
SYNC at the real 1 kHz, lock-stepped with the simulated drives.
``live``: live_view last (started last, stopped first), the Foxglove app's server
(docs/operating.md); on the rig with its file of :mod:`.config`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from superb_drivers.sim.overrides import cli_args

from superb_experiments.bringup.config import RIG_FILES, rig_params_file


@dataclass(frozen=True)
class Proc:
    """One process of the graph; ``lifecycle``: the lifecycle nodes it hosts (in bring-up
    order), whose transitions the bring-up sends."""

    name: str
    package: str
    executable: str
    args: tuple[str, ...] = ()
    ros_args: tuple[str, ...] = ()
    lifecycle: tuple[str, ...] = ()


def _files(node: str, own: Mapping[str, Path], extra: Sequence[Path]) -> tuple[str, ...]:
    files = [own.get(node) or rig_params_file(node)] if node in RIG_FILES else []
    files += list(extra)
    return tuple(a for f in files for a in ("--params-file", str(f)))


def _sim(node: str, extra: Sequence[Path]) -> tuple[str, ...]:
    """A node's arguments in the simulated graph: the rig's file of the node, the simulation's
    overrides of it (superb_drivers.sim.overrides), then the caller's files (which win)."""
    return (*_files(node, {}, ()), *cli_args(node),
            *(a for f in extra for a in ("--params-file", str(f))))


def _live(files: tuple[str, ...], live: bool) -> list[Proc]:
    return [Proc("live_view", "superb_experiments", "live_view", (), files)] if live else []


def rig_graph(bags: Path, own: Mapping[str, Path] | None = None,
              extra: Sequence[Path] = (), *, live: bool = False) -> list[Proc]:
    """The real rig: ``own`` replaces a node's file of :mod:`.config`; ``extra`` files go to
    every process after it (a node picks its own section)."""
    own = own or {}
    bags_root = ("-p", f"bags_root:={bags}")
    return [
        Proc("drive_node", "superb_drivers", "drive_node", ("--managed",),
             _files("drive_node", own, extra), ("drive_node",)),
        Proc("loadcell_node", "superb_drivers", "loadcell_node", ("--managed",),
             _files("loadcell_node", own, extra), ("loadcell_node",)),
        Proc("kinematics_node", "superb_kinematics", "kinematics_node", (),
             _files("kinematics_node", own, extra)),
        Proc("recorder", "superb_experiments", "recorder", (),
             (*_files("recorder", own, extra), *bags_root)),
        Proc("sequencer", "superb_experiments", "sequencer", (),
             (*_files("sequencer", own, extra), *bags_root)),
        *_live(_files("live_view", own, extra), live),
    ]


def sim_graph(bags: Path, build: str = "balanced", as_built: str = "thesis",
              extra: Sequence[Path] = (), *, live: bool = False) -> list[Proc]:
    """The simulated rig: sim_rig (plant, simulated devices, drive_node and loadcell_node) and
    the lab side with the simulation's conveniences; ``extra`` files go to every process."""
    files = tuple(a for f in extra for a in ("--params-file", str(f)))
    bags_root = ("-p", f"bags_root:={bags}")
    return [
        Proc("sim_rig", "superb_drivers", "sim_rig", (),
             (*files, "-p", "bring_up:=false", "-p", "auto_confirm_lock:=false",
              "-p", f"build:={build}",
              "-p", f"as_built:={as_built}"), ("drive_node", "loadcell_node")),
        *_sim_lab(extra, bags_root, live),
    ]


def _sim_lab(extra: Sequence[Path], bags_root: tuple[str, ...], live: bool) -> list[Proc]:
    """The lab side of the simulated graph, each node with the rig's file (:func:`_sim`)."""
    return [
        Proc("kinematics_node", "superb_kinematics", "kinematics_node", (),
             _sim("kinematics_node", extra)),
        Proc("recorder", "superb_experiments", "recorder", (),
             (*_sim("recorder", extra), *bags_root)),
        Proc("sequencer", "superb_experiments", "sequencer", (),
             (*_sim("sequencer", extra), *bags_root)),
        *_live(_sim("live_view", extra), live),
    ]


def sim_processes_graph(bags: Path, sockets: Path, build: str = "balanced",
                        as_built: str = "thesis", extra: Sequence[Path] = (), *,
                        live: bool = False) -> list[Proc]:
    """The simulated rig with every device and driver in a process of its own (``sockets``: the
    folder of the drives' link and the DAQ's bridge)."""
    files = tuple(a for f in extra for a in ("--params-file", str(f)))
    bags_root = ("-p", f"bags_root:={bags}")
    drives, daq = sockets / "drives.sock", sockets / "daq.sock"
    return [
        Proc("sim_devices", "superb_drivers", "sim_devices",
             ("--drive-socket", str(drives), "--daq-socket", str(daq)),
             (*files, "-p", f"build:={build}", "-p", f"as_built:={as_built}")),
        Proc("drive_node", "superb_drivers", "drive_node", ("--managed",),
             (*_sim("drive_node", extra), "-p", "interface:=unix-p2p", "-p",
              f"channel:={drives}"), ("drive_node",)),
        Proc("loadcell_node", "superb_drivers", "loadcell_node", ("--managed",),
             (*_sim("loadcell_node", extra), "-p", "interface:=unix", "-p", f"channel:={daq}"),
             ("loadcell_node",)),
        *_sim_lab(extra, bags_root, live),
    ]
