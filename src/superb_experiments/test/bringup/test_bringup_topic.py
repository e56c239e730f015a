"""Topic-level tests of ``bringup``: the rig bring-up against the simulated devices on their
own buses (sim_drives and sim_daq --bridge in processes of their own, started after the
bring-up: late hardware), and the sim bring-up starting and stopping cleanly, every lifecycle
node's state reported."""

from __future__ import annotations

import signal
from pathlib import Path

import numpy as np
import pytest

from tests.harness.lifecycle import state
from tests.harness.ros_graph import scripted_operator
from tests.harness.sim_drives import DRIVE_INTERFACE, SIM_SYNC_RATE, start_sim_drives

pytestmark = pytest.mark.topic


def rig_overrides(tmp_path: Path, drive_sock: str, daq_sock: str) -> Path:
    """The rig's files with the buses pointed at the simulated devices (the drives'
    point-to-point link, the DAQ's bridge), the simulated bus' SYNC rate and the simulation's
    overrides (superb_drivers.sim.overrides), with a quicker SDO timeout."""
    from superb_drivers.sim.overrides import SIM_OVERRIDES

    def block(node: str, **own: object) -> str:
        values = {**own, **{n: o.value for n, o in SIM_OVERRIDES[node].items()}}
        if node == "drive_node":
            values["sdo_timeout"] = 1.0
        lines = "".join(f"    {name}: {value}\n" for name, value in values.items())
        return f"{node}:\n  ros__parameters:\n{lines}"

    path = tmp_path / "sim_buses.yaml"
    path.write_text(block("drive_node", interface=DRIVE_INTERFACE, channel=drive_sock,
                          sync_rate=SIM_SYNC_RATE)
                    + block("loadcell_node", interface="unix", channel=daq_sock))
    return path


def test_rig_bringup_waits_for_late_devices_then_runs_and_stops_cleanly(ros_graph, tmp_path):
    from superb_msgs.msg import DriveState, LoadCellBlock

    drive_sock, daq_sock = str(tmp_path / "drives.sock"), str(tmp_path / "daq.sock")
    up = ros_graph.start("superb_experiments", "bringup", "rig", "--params-file",
                         str(rig_overrides(tmp_path, drive_sock, daq_sock)),
                         "--bags", str(tmp_path / "bags"), "--retry-period", "0.5",
                         "--log-dir", str(tmp_path / "logs"))
    ros_graph.wait_until(lambda: up.log_text().count("waiting for its hardware") >= 2, 120.0,
                         "the bring-up waiting for the absent devices")
    assert "drive_node: waiting for its hardware" in up.log_text()
    # not configured: between two attempts (unconfigured) or during one (configuring)
    assert state(ros_graph, "drive_node") in ("unconfigured", "configuring")
    start_sim_drives(ros_graph, drive_sock)
    ros_graph.start("superb_drivers", "sim_daq", "--bridge", daq_sock, "--no-drive-state")
    ros_graph.wait_until(lambda: "graph up:" in up.log_text(), 120.0, "the graph up")
    assert "graph up: drive_node active, loadcell_node active" in up.log_text()
    states: list = []
    blocks: list = []
    ros_graph.node.create_subscription(DriveState, "drive/state", states.append, 10)
    ros_graph.node.create_subscription(LoadCellBlock, "loadcell/blocks", blocks.append, 100)
    ros_graph.wait_until(lambda: states and len(blocks) > 20, 30.0,
                         "drive/state and load-cell blocks through the bridges")
    assert not states[-1].armed  # nothing enabled by the bring-up
    up.send_signal(signal.SIGINT)
    assert up.wait(60.0) == 0, up.log_text()[-3000:]
    log = up.log_text()
    for name in ("drive_node", "loadcell_node"):
        assert f"{name}: finalized" in log
    for name in ("sequencer", "recorder", "kinematics_node", "loadcell_node", "drive_node"):
        assert f"{name} stopped (exit 0)" in log, log[-3000:]


def test_sim_bringup_reports_every_state_runs_a_command_and_stops_cleanly(ros_graph, tmp_path):
    # the composed layout (sim_rig, the default); the rig's layout in the next test
    res = ros_graph.run("superb_experiments", "bringup", "sim", "--layout", "composed",
                        "--bags", str(tmp_path / "b"),
                        "--log-dir", str(tmp_path / "logs"), "--",
                        "ros2", "run", "superb_experiments", "bringup", "state", timeout=240)
    out = res.stdout
    assert res.returncode == 0, out + res.stderr
    assert "graph up: drive_node active, loadcell_node active; running: kinematics_node, " \
           "recorder, sequencer" in out
    assert "drive_node: active\nloadcell_node: active" in out  # the command's own report
    for name in ("drive_node", "loadcell_node"):
        assert f"bringup: {name}: finalized" in out
    for name in ("sequencer", "recorder", "kinematics_node", "sim_rig"):
        assert f"{name} stopped (exit 0)" in out
    live = tmp_path / "live.yaml"  # --live: live_view in the graph, on a free port
    live.write_text("live_view:\n  ros__parameters:\n    port: 0\n")
    failing = ros_graph.run("superb_experiments", "bringup", "sim", "--layout", "composed",
                            "--live", "--params-file",
                            str(live), "--bags", str(tmp_path / "b"), "--log-dir",
                            str(tmp_path / "logs2"), "--", "false", timeout=240)
    assert failing.returncode == 1, failing.stdout  # the command's exit code
    assert "running: kinematics_node, recorder, sequencer, live_view" in failing.stdout
    assert "on ws://127.0.0.1:" in (tmp_path / "logs2" / "live_view.log").read_text()
    for name in ("live_view", "sim_rig"):
        assert f"{name} stopped (exit 0)" in failing.stdout


def test_sim_bringup_with_every_device_in_its_own_process_runs_an_experiment(ros_graph,
                                                                              tmp_path):
    """``bringup sim --layout processes``: sim_devices, drive_node (with its cyclic process) and
    loadcell_node in processes of their own; a run with a locked actuator completes, its
    setpoints one per SYNC, and everything stops cleanly: the rig's files, the SYNC at the rig's
    1 kHz, lock-stepped with the simulated drives."""
    from superb_experiments.analysis import bagsource

    bags = tmp_path / "b"
    res = ros_graph.run(
        "superb_experiments", "bringup", "sim", "--layout", "processes", "--bags", str(bags),
        "--log-dir", str(tmp_path / "logs"), "--",
        "ros2", "run", "superb_experiments", "run_experiment", "--dof", "2", "--sweep",
        "--f0", "10", "--f1", "50", "--sweep-duration", "1.5", "--amplitude", "1e-4",
        "--campaign", "layout", "--run-id", "run", "--wait-sequencer", "60", timeout=240,
        input=scripted_operator())  # the bring-up's command answers the lock prompts
    out = res.stdout
    assert res.returncode == 0, out[-4000:] + res.stderr[-2000:]
    assert "graph up: drive_node active, loadcell_node active" in out
    for name in ("sequencer", "recorder", "kinematics_node", "loadcell_node", "drive_node",
                 "sim_devices"):
        assert f"{name} stopped (exit 0)" in out, out[-3000:]
    drive_log = next((tmp_path / "logs").glob("*drive_node*")).read_text()
    assert "cyclic process" in drive_log and "the SYNC cycle lock-stepped" in drive_log
    src = bagsource.open_run(bags / "layout" / "run")
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
              for _t, _ns, m in src.messages(["drive/setpoints"])]
    src.close()
    assert len(stamps) > 500
    assert np.median(np.diff(stamps)) == pytest.approx(1.0 / SIM_SYNC_RATE, rel=0.05)
