"""Topic-level tests of drive_node on a bus it does not count as simulated: python-can's
``socketcand`` interface, the far end a socketcand daemon with the simulated drives behind it
(tests/harness/socketcand.py; there is no CAN hardware nor vcan module here).

On such a bus only a person confirms a lock (auto_confirm_lock refused at start-up, at run time;
a confirmation without a name, or by "simulation", refused; who confirmed in drive/state); the
limits sent to the drives are capped by the actuator hardware; servo_gains need an EDS that
declares 0x2000-0x2002.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from superb_drivers.sim.overrides import cli_args

from tests.harness.parameters import set_parameter
from tests.harness.socketcand import drive_node_bus_params, drive_node_environment, start_daemon

from ..sim_rig.test_node import Client

pytestmark = pytest.mark.topic

#: the simulation's overrides but the simulation-only ones (superb_drivers.sim.overrides), a
#: 100 Hz SYNC (a text protocol over TCP), quick configure retries. The cycle runs on the wall
#: clock here (not a simulated bus: no lock-step), so its watchdogs get the wall clock's slack
#: of a TCP link on a shared machine (a feedback timeout above the 0.1 s TPDO2 period at 100 Hz)
PARAMS = [*cli_args("drive_node", real_bus=True), *drive_node_bus_params(),
          "-p", "sync_rate:=100.0", "-p", "configure_retry_period:=0.5",
          "-p", "feedback_timeout:=0.5", "-p", "rpdo_deadline:=0.5",
          "-p", "drive_heartbeat_timeout:=1.0", "-p", "drive_consumer_timeout:=1.0"]


def lock(ros_graph, c: Client, joint: str, fit: bool, confirmed: bool, who: str = ""):
    return ros_graph.call(c.lock, c.SetAxisLock.Request(joint_name=joint, lock=fit,
                                                       confirmed=confirmed, confirmed_by=who))


def test_only_a_named_operator_confirms_a_lock_on_a_real_bus(ros_graph, tmp_path: Path):
    for refused_param, reason in (("auto_confirm_lock:=true", "auto_confirm_lock is simulation "
                                   "only: on interface 'socketcand'"),
                                  ("sync_catch_up:=0.1", "sync_catch_up is simulation only"),
                                  ("sync_clock:=lock_step", "sync_clock lock_step needs "
                                   "simulated drives"),
                                  ("velocity_limit:=100.0", "velocity_limit")):
        refused = ros_graph.run("superb_drivers", "drive_node", "--ros-args", *PARAMS, "-p",
                                refused_param, timeout=120)
        assert refused.returncode == 2, refused.stdout + refused.stderr
        assert reason in refused.stderr, refused.stderr
    _daemon, port = start_daemon(ros_graph, tmp_path)
    drive = ros_graph.start("superb_drivers", "drive_node", ros_args=PARAMS,
                            extra_env=drive_node_environment(port))
    c = Client(ros_graph, setpoints=False)
    ros_graph.wait_until(lambda: c.states, 60.0, "drive/state")
    assert not c.states[-1].simulated_bus
    res = set_parameter(ros_graph, "drive_node", "auto_confirm_lock", True)
    assert not res.successful and "auto_confirm_lock is simulation only" in res.reason
    # the limits sent to the drives stop at the actuator's (30 rad/s in the superb model)
    for value in (1000.0, 30.5):
        res = set_parameter(ros_graph, "drive_node", "velocity_limit", value)
        assert not res.successful, value
    assert set_parameter(ros_graph, "drive_node", "velocity_limit", 20.0).successful
    # a confirmation says who gave it, and it is a person
    res = lock(ros_graph, c, "actuator_1", True, True)
    assert not res.success and "must say who gave it" in res.message, res.message
    res = lock(ros_graph, c, "actuator_1", True, True, "simulation")
    assert not res.success and "only the operator confirms" in res.message, res.message
    assert lock(ros_graph, c, "actuator_1", True, False).success  # asked: held, pending
    n = len(c.states)
    ros_graph.wait_until(lambda: len(c.states) > n + 1, 10.0, "drive/state after the request")
    assert c.states[-1].axes[0].lock_pending and not c.states[-1].axes[0].locked
    assert lock(ros_graph, c, "actuator_1", True, True, "ada@rig").success
    ros_graph.wait_until(lambda: c.states[-1].axes[0].locked, 10.0, "actuator_1 locked")
    assert c.states[-1].axes[0].lock_confirmed_by == "ada@rig"
    assert "actuator_1 lock confirmed by ada@rig" in drive.log_text()
    assert lock(ros_graph, c, "actuator_1", False, True, "grace@rig").success
    ros_graph.wait_until(lambda: not c.states[-1].axes[0].locked
                         and c.states[-1].axes[0].lock_confirmed_by == "grace@rig", 10.0,
                         "actuator_1 unlocked, confirmed by grace@rig")


def test_servo_gains_need_an_eds_that_declares_them(ros_graph, tmp_path: Path):
    from superb_drivers.drive.eds import default_eds_path

    eds = tmp_path / "vendor.eds"  # the project's EDS without its manufacturer objects
    sections = default_eds_path().read_text().split("\n[")
    eds.write_text("\n[".join(s for s in sections
                              if not s.startswith(("2000]", "2001]", "2002]"))))
    _daemon, port = start_daemon(ros_graph, tmp_path)
    drive = ros_graph.start("superb_drivers", "drive_node", ros_args=[
        *PARAMS, "-p", f"eds_path:={eds}", "-p", "servo_gains:=[2500.0, 25.0, 20000.0]"],
        extra_env=drive_node_environment(port))
    ros_graph.wait_until(lambda: "configure attempt" in drive.log_text(), 60.0,
                         "a failed configure attempt")
    log = drive.log_text()
    assert f"which the EDS {eds} does not declare (0x2000, 0x2001, 0x2002 missing)" in log, log
    assert "set servo_gains to [0]" in log
