"""superb_drivers.sim.overrides: the simulated rig differs from the rig's files only where the
table says, and a parameter given for a node wins over the simulation's value."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml
from superb_drivers.drive_node.parameters import hardware_caps, parameter_table
from superb_drivers.loadcell_node.parameters import PARAMETERS as LOADCELL_PARAMETERS
from superb_drivers.sim.overrides import SIM_OVERRIDES, SIM_WIRING, cli_args, is_allowed
from superb_kinematics.params import load_params

from tests.harness.parameters import get_parameter

CONFIG = Path(__file__).resolve().parents[2] / "config"


def rig_values(node: str) -> dict[str, Any]:
    """A node's values on the real rig: its declared defaults, then its file of the rig."""
    if node == "drive_node":
        table = parameter_table(hardware_caps(load_params("superb")))
        file = CONFIG / "drives.yaml"
    else:
        table, file = LOADCELL_PARAMETERS, CONFIG / "loadcell_node.yaml"
    values = {name: p.default for name, p in table.items()}
    values.update(yaml.safe_load(file.read_text())[node]["ros__parameters"])
    return values


def test_cli_args_and_is_allowed_follow_the_table() -> None:
    args = cli_args("drive_node")
    assert args[0::2] == ("-p",) * len(SIM_OVERRIDES["drive_node"])
    assert "sdo_timeout:=2.0" in args
    # the cycle's watchdogs are the rig's (lock-stepped), never the simulation's
    for watchdog in ("rpdo_deadline", "feedback_timeout", "drive_heartbeat_timeout",
                     "drive_consumer_timeout"):
        assert watchdog not in SIM_OVERRIDES["drive_node"], watchdog
    # a node on a bus to real drives gets none of the simulation-only ones
    real = cli_args("drive_node", real_bus=True)
    assert "sync_catch_up:=0.1" in args and not any("sync_catch_up" in a for a in real)
    assert "drive_timeout:=1.5" in cli_args("sequencer")
    assert not any(a.startswith("auto_confirm") for a in cli_args("sequencer"))  # an operator
    assert cli_args("kinematics_node") == ()
    assert is_allowed("drive_node", "sdo_timeout", 2.0) is None
    assert is_allowed("drive_node", "interface", "unix-p2p") is None  # wiring: any value
    assert "sim/overrides.py says 2.0" in str(is_allowed("drive_node", "sdo_timeout", 0.7))
    assert "not an override" in str(is_allowed("drive_node", "rpdo_deadline", 0.5))
    assert "not an override" in str(is_allowed("drive_node", "lock_tolerance", 0.01))
    assert "not an override" in str(is_allowed("kinematics_node", "rate", 1.0))
    for node, names in SIM_WIRING.items():
        assert not names & set(SIM_OVERRIDES.get(node, {})), node


def test_every_override_is_a_parameter_of_its_node_and_differs_from_the_rig() -> None:
    for node in ("drive_node", "loadcell_node"):
        rig = rig_values(node)
        for name, override in SIM_OVERRIDES[node].items():
            assert name in rig, f"{node}.{name}"
            assert override.value != rig[name], f"{node}.{name} equals the rig's value"
            assert override.why


@pytest.mark.topic
def test_sim_rig_differs_from_the_rig_files_only_by_the_table_and_the_command_line_wins(
        ros_graph) -> None:
    ros_graph.start("superb_drivers", "sim_rig", ros_args=["-p", "sdo_timeout:=1.5"])
    for node in ("drive_node", "loadcell_node"):
        ros_graph.wait_until(
            lambda n=node: f"/{n}/get_parameters" in dict(
                ros_graph.node.get_service_names_and_types()), 30.0, f"{node}'s parameters")
    # the command line wins over the simulation's 2 s
    assert get_parameter(ros_graph, "drive_node", "sdo_timeout") == pytest.approx(1.5)
    refused = []
    for node in ("drive_node", "loadcell_node"):
        for name, rig_value in rig_values(node).items():
            if node == "drive_node" and name == "sdo_timeout":
                continue
            value = get_parameter(ros_graph, node, name)
            if value == rig_value or (isinstance(value, float) and isinstance(rig_value, int)
                                      and value == pytest.approx(rig_value)):
                continue
            why = is_allowed(node, name, value)
            if why is not None:
                refused.append(why)
    assert refused == []
