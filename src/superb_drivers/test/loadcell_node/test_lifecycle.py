"""Topic-level tests of loadcell_node as a lifecycle node (sim_daq: the simulated DAQ and the
production loadcell_node, transitions over the standard lifecycle services): a DAQ that appears
late, a DAQ that drops out and is recovered by the transitions, tare refused unless active."""

from __future__ import annotations

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from std_srvs.srv import SetBool

from superb_msgs.srv import Tare
from tests.harness.lifecycle import state, transition, wait_for_state

from .test_topics import Probe

pytestmark = pytest.mark.topic

FAST_RETRY = ["-p", "configure_retry_period:=0.5", "-p", "configure_timeout:=0.5",
              "-p", "link_timeout:=1.0"]


def test_loadcell_node_started_before_its_daq_configures_once_it_sends(ros_graph) -> None:
    probe = Probe(ros_graph)
    lc = ros_graph.start("superb_drivers", "sim_daq", "--daq-delay", "4", ros_args=FAST_RETRY)
    ros_graph.wait_until(lambda: "configure attempt 2 failed" in lc.log_text(), 30.0,
                         "two failed configure attempts (the DAQ silent)")
    assert "no frame from the DAQ" in lc.log_text()
    # not configured: between two attempts (unconfigured) or during one (configuring)
    assert state(ros_graph, "loadcell_node") in ("unconfigured", "configuring")
    assert not probe.blocks
    wait_for_state(ros_graph, "loadcell_node", "active", 30.0)
    ros_graph.wait_until(lambda: len(probe.blocks) >= 20, 30.0, "blocks once the DAQ sends")
    assert all(b.gap_before == 0 for b in probe.blocks[1:])


def test_a_daq_that_drops_out_is_seen_and_recovered_by_the_transitions(ros_graph) -> None:
    probe = Probe(ros_graph)
    ros_graph.start("superb_drivers", "sim_daq", "--managed", ros_args=FAST_RETRY)
    conn = ros_graph.node.create_client(SetBool, "sim_daq/set_connected")
    tare = ros_graph.node.create_client(Tare, "loadcell/tare")
    assert state(ros_graph, "loadcell_node") == "unconfigured"
    res = ros_graph.call(tare, Tare.Request())
    assert not res.success and "loadcell_node is unconfigured, not active" in res.message
    assert transition(ros_graph, "loadcell_node", "configure")
    res = ros_graph.call(tare, Tare.Request())
    assert not res.success and "is inactive" in res.message, res.message
    assert not probe.blocks  # nothing published while inactive
    assert transition(ros_graph, "loadcell_node", "activate")
    ros_graph.wait_until(lambda: len(probe.blocks) >= 20, 30.0, "blocks")
    # the DAQ drops out: the existing silence diagnostics see it
    assert ros_graph.call(conn, SetBool.Request(data=False)).success
    ros_graph.wait_until(
        lambda: probe.diags and probe.diags[-1].level == DiagnosticStatus.ERROR
        and probe.diag_values()["link"] == "down", 15.0, "ERROR diagnostics for a silent DAQ")
    for label in ("deactivate", "cleanup"):
        assert transition(ros_graph, "loadcell_node", label), label
    assert not transition(ros_graph, "loadcell_node", "configure")  # still silent: refused
    assert state(ros_graph, "loadcell_node") == "unconfigured"
    assert ros_graph.call(conn, SetBool.Request(data=True)).success
    ros_graph.wait_until(lambda: transition(ros_graph, "loadcell_node", "configure"), 20.0,
                         "configured once the DAQ is back")
    assert transition(ros_graph, "loadcell_node", "activate")
    n = len(probe.blocks)
    ros_graph.wait_until(lambda: len(probe.blocks) > n + 20, 20.0, "blocks after the recovery")
    # a new configuration starts a new stream: its first block carries no stale gap
    fresh = probe.blocks[n:]
    assert all(b.gap_before == 0 for b in fresh[1:])
    ros_graph.wait_until(lambda: probe.diags and probe.diag_values()["link"] == "up"
                         and probe.diags[-1].level != DiagnosticStatus.ERROR, 15.0,
                         "link up in the diagnostics")
