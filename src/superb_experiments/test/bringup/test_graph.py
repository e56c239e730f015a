"""bringup.graph: which processes the rig and the simulated graph have, with which files."""

from __future__ import annotations

from pathlib import Path

from superb_drivers.sim.overrides import cli_args
from superb_experiments.bringup.config import rig_params_file
from superb_experiments.bringup.graph import rig_graph, sim_graph, sim_processes_graph


def files_of(ros_args: tuple[str, ...]) -> list[str]:
    return [ros_args[k + 1] for k, a in enumerate(ros_args) if a == "--params-file"]


def test_rig_graph_runs_the_driver_nodes_managed_each_node_with_its_file(tmp_path: Path) -> None:
    graph = rig_graph(tmp_path / "bags")
    assert [p.name for p in graph] == ["drive_node", "loadcell_node", "kinematics_node",
                                       "recorder", "sequencer"]
    by_name = {p.name: p for p in graph}
    for name in ("drive_node", "loadcell_node"):
        assert by_name[name].args == ("--managed",) and by_name[name].lifecycle == (name,)
    for p in graph:
        assert files_of(p.ros_args) == [str(rig_params_file(p.name))]
    for name in ("recorder", "sequencer"):
        assert f"bags_root:={tmp_path / 'bags'}" in by_name[name].ros_args
    assert "auto_confirm_locks:=true" not in by_name["sequencer"].ros_args  # the operator's


def test_rig_graph_own_file_replaces_and_extra_files_follow(tmp_path: Path) -> None:
    own, extra = tmp_path / "mine.yaml", tmp_path / "lab.yaml"
    graph = {p.name: p for p in rig_graph(tmp_path, {"drive_node": own}, [extra])}
    assert files_of(graph["drive_node"].ros_args) == [str(own), str(extra)]
    assert files_of(graph["recorder"].ros_args) == [str(rig_params_file("recorder")),
                                                    str(extra)]


def test_sim_graph_hands_the_driver_nodes_of_sim_rig_to_the_bring_up(tmp_path: Path) -> None:
    graph = sim_graph(tmp_path, "unbalanced", "nominal")
    assert [p.name for p in graph] == ["sim_rig", "kinematics_node", "recorder", "sequencer"]
    rig = graph[0]
    assert rig.lifecycle == ("drive_node", "loadcell_node")
    assert {"bring_up:=false", "build:=unbalanced", "as_built:=nominal"} <= set(rig.ros_args)
    assert set(cli_args("sequencer")) <= set(graph[-1].ros_args)


def test_every_node_of_the_simulated_graphs_starts_from_the_rigs_file(tmp_path: Path) -> None:
    extra = tmp_path / "lab.yaml"
    for graph in (sim_graph(tmp_path, extra=[extra]),
                  sim_processes_graph(tmp_path, tmp_path, extra=[extra])):
        for proc in graph:
            if proc.name in ("sim_rig", "sim_devices"):
                continue  # (sim_rig's drive_node and loadcell_node: sim_node_defaults)
            assert files_of(proc.ros_args) == [str(rig_params_file(proc.name)), str(extra)]


def test_the_simulated_graphs_set_nothing_but_the_simulations_overrides(tmp_path: Path) -> None:
    """Every ``-p`` the simulated layouts give a node is wiring or in
    superb_drivers.sim.overrides (with that value), and comes before the caller's files."""
    from superb_drivers.sim.overrides import is_allowed

    extra = tmp_path / "lab.yaml"
    checked = 0
    for graph in (sim_graph(tmp_path, extra=[extra]),
                  sim_processes_graph(tmp_path, tmp_path, extra=[extra])):
        for proc in graph:
            if proc.name in ("sim_rig", "sim_devices"):
                continue  # the simulator's own parameters
            args = proc.ros_args
            sets = [args[k + 1] for k, a in enumerate(args) if a == "-p"]
            for text in sets:
                name, value = text.split(":=", 1)
                assert is_allowed(proc.name, name, value) is None, (proc.name, text)
                checked += 1
            last_sim = max((k for k, a in enumerate(args) if a == "-p"
                            and args[k + 1].split(":=")[0] not in ("interface", "channel",
                                                                    "bags_root")), default=-1)
            if last_sim >= 0:
                assert last_sim < args.index(str(extra)), proc.name  # the caller's file wins
    assert checked >= 20


def test_live_adds_live_view_last_with_its_files(tmp_path: Path) -> None:
    extra = tmp_path / "lab.yaml"
    rig = rig_graph(tmp_path, {}, [extra], live=True)
    assert rig[-1].name == "live_view" and rig[-1].executable == "live_view"
    assert files_of(rig[-1].ros_args) == [str(rig_params_file("live_view")), str(extra)]
    lab = tmp_path / "lab_live.yaml"
    mine = {p.name: p for p in rig_graph(tmp_path, {"live_view": lab}, live=True)}
    assert files_of(mine["live_view"].ros_args) == [str(lab)]
    sim = sim_graph(tmp_path, extra=[extra], live=True)
    assert [p.name for p in sim] == ["sim_rig", "kinematics_node", "recorder", "sequencer",
                                     "live_view"]
    assert files_of(sim[-1].ros_args) == [str(rig_params_file("live_view")), str(extra)]
    procs = sim_processes_graph(tmp_path, tmp_path / "sockets", live=True)
    assert procs[-1].name == "live_view" and not procs[-1].lifecycle
    assert "live_view" not in [p.name for p in sim_graph(tmp_path)]  # only when asked
