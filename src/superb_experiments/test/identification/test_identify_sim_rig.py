"""identify on the simulated rig (issue 15): a campaign on a rig built as ``as_built/thesis.yaml``
(DoF 1's counter-masses too light, theta_j off, inertias off), ``identify`` on its bags alone,
then the balanced run again on the same rig with the recommended overlay on top: the measured
balanced force reduction of DoF 1 must reach 98 %.

DoF 1 only, across the workspace (22 to 68 deg) at 3.5 G, balanced and unbalanced: three runs
in all, to keep the test's share of CI small. (The load cells take an unbalanced move up to
about 4.5 G within 85 % of their range, but the structural ringing of so fast a move can
saturate them; the thesis' 30 to 60 deg at 3.1 G states the counter-mass errors at +-30-60 g
from one pair of runs, and identify then rightly calls a 75 g error "leave as is" about as
often as not; this pair: +-21-24 g predicted.)

The campaign report (issue 25) of both campaigns rides along (a few seconds): the as-built
campaign's page, opened in headless Chromium, holds every section and figure, fetches nothing,
logs no error, and its numbers equal ``analyze --json`` and ``identify --json``; the page of
the campaign after the change against the as-built one shows DoF 1's reduction before and
after. With SUPERB_UPDATE_DOC_SCREENSHOTS=1 it also rewrites docs/report-*.png.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from rcl_interfaces.srv import GetParameters
from superb_drivers.sim.as_built import load_rig_params
from superb_experiments.analysis.campaign import analyze_campaign, profile_key
from superb_experiments.analysis.run import AnalysisOptions
from superb_experiments.report.render import section_ids

from tests.harness.report_browser import (
    check_page,
    check_tables,
    chromium_executable,
    open_report,
    value,
)
from tests.harness.ros_graph import scripted_operator
from tests.harness.sim_graph import SEQ_SLACK, require_executables

pytestmark = [pytest.mark.topic, pytest.mark.sim_e2e]

PLAN = """\
campaign: {name}
description: DoF 1 at 3.5 G on the as-built rig
defaults: {{repetitions: 1, settle_time: 0.4, sample_rate: 1000.0}}
runs:
  - id: "dof1-3.5g-{{build}}"
    matrix: {{build: [{builds}]}}
    dof: 1
    start_theta_deg: [22.0, 135.0]
    goal_theta_deg: [68.0, 135.0]
    peak_tip_accel_g: 3.5
"""
#: the analysis' low-pass for the reductions: the rigid-body band of a 3.5 G move, not the
#: simulated structural modes (91-108 Hz) nor most of the environmental vibration (5-150 Hz)
LOWPASS_HZ = 20.0


def _start_graph(ros_graph: Any, bags: Path, as_built: str) -> Any:
    require_executables()
    # nothing auto-confirmed: a scripted operator answers the campaign's lock prompts
    rig = ros_graph.start("superb_drivers", "sim_rig",
                          ros_args=["-p", f"as_built:={as_built}", "-p",
                                    "auto_confirm_lock:=false"])
    for package, exe, args in (
            ("superb_kinematics", "kinematics_node", []),
            ("superb_experiments", "recorder", ["-p", f"bags_root:={bags}"]),
            ("superb_experiments", "sequencer",
             ["-p", "auto_confirm_locks:=false", "-p", "operator_timeout:=60.0",
              "-p", f"bags_root:={bags}", *SEQ_SLACK])):
        if not any(p.name == exe and p.alive() for p in ros_graph.processes):
            ros_graph.start(package, exe, ros_args=args)
    return rig


def _campaign(ros_graph: Any, tmp_path: Path, name: str, builds: str) -> None:
    plan = tmp_path / f"{name}.yaml"
    plan.write_text(PLAN.format(name=name, builds=builds))
    out = ros_graph.run("superb_experiments", "campaign", str(plan), "--sim", "--yes",
                        "--retries", "2", "--wait-sequencer", "60", timeout=240,
                        input=scripted_operator())
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]


def _sim_rig_parameters(ros_graph: Any) -> dict[str, str]:
    client = ros_graph.node.create_client(GetParameters, "/sim_rig/get_parameters")
    names = ["as_built", "as_built_name", "as_built_sha256"]
    reply = ros_graph.call(client, GetParameters.Request(names=names), timeout=60.0)
    return {n: v.string_value for n, v in zip(names, reply.values, strict=True)}


def test_identify_then_rerun_with_the_recommendation(ros_graph: Any, tmp_bags: Path,
                                                      tmp_path: Path) -> None:
    rig = _start_graph(ros_graph, tmp_bags, "thesis")
    _campaign(ros_graph, tmp_path, "asbuilt", "balanced, unbalanced")
    # the run's as-built is exposed by name and hash (the plant's values stay in the plant)
    shown = _sim_rig_parameters(ros_graph)
    expected = load_rig_params("superb", "thesis")
    assert shown == {"as_built": "thesis", "as_built_name": "thesis",
                     "as_built_sha256": expected.sha256}

    before = analyze_campaign(tmp_bags / "asbuilt", opts=AnalysisOptions(lowpass_hz=LOWPASS_HZ))
    reds = [r for r in before.reductions if r.dof == 1]
    assert len(reds) == 1, (before.errors, [(r.id, r.status, r.build, profile_key(r), r.notes)
                                            for r in before.runs])
    red = reds[0]
    # the nominal model still predicts a balanced DoF 1; the as-built rig is not
    assert red.model_force_reduction > 0.99
    assert red.force_reduction < 0.97, red

    overlay = tmp_path / "recommended.yaml"
    out = ros_graph.run("superb_experiments", "identify", str(tmp_bags / "asbuilt"), "--json",
                        "--write-overlay", str(overlay), timeout=240)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    doc = json.loads(out.stdout)
    changes = {c["name"]: c for c in doc["counter_masses"] if c["dof"] == 1}
    assert set(changes) == {"coupler", "link3"}
    # thesis.yaml made both DoF 1 counter-masses lighter (75 g and 140 g): identify asks to
    # add to both, within 10 % or 2 sigma of what was taken away
    for name, removed in (("coupler", 0.075), ("link3", 0.140)):
        c = changes[name]
        assert abs(c["delta_mass_kg"] - removed) <= max(0.1 * removed, 2 * c["sigma_kg"]), (
            c, doc["counter_mass_errors"])
    assert "dof1" in doc["predicted_after"]
    assert any(i["name"] == "counter-masses of DoF 2" for i in doc["not_identifiable"])

    # the same rig with the recommended change
    rig.stop()
    rig = _start_graph(ros_graph, tmp_bags, f"thesis,{overlay}")
    # (waits for the new sim_rig to answer before the campaign sets its build)
    shown = _sim_rig_parameters(ros_graph)
    assert shown["as_built_name"] == "thesis+recommended-asbuilt"
    assert shown["as_built_sha256"] not in ("", expected.sha256)
    _campaign(ros_graph, tmp_path, "fixed", "balanced")
    after = analyze_campaign(tmp_bags / "fixed", baseline=tmp_bags / "asbuilt",
                             opts=AnalysisOptions(lowpass_hz=LOWPASS_HZ))
    reds = [r for r in after.reductions if r.dof == 1]
    assert len(reds) == 1, (after.errors, [(r.id, r.status, r.build, profile_key(r))
                                           for r in after.runs + after.baseline_runs])
    red_after = reds[0]
    # (the figures, shown with -s or when a check fails)
    print(f"DoF 1 measured force reduction {red.force_reduction:.4f} -> "
          f"{red_after.force_reduction:.4f}, moment {red.moment_reduction:.4f} -> "
          f"{red_after.moment_reduction:.4f}; recommended "
          + ", ".join(f"{n} {c['delta_mass_kg'] * 1e3:+.1f} +- {c['sigma_kg'] * 1e3:.1f} g at "
                      f"{c['angle_deg']:+.1f} deg" for n, c in changes.items()))
    assert red_after.force_reduction >= 0.98, (red.force_reduction, red_after)
    assert red_after.force_reduction > red.force_reduction

    # the reports, once the campaigns are done (and the plant stopped: its CPU is free)
    rig.stop()
    report_page(ros_graph, tmp_bags / "asbuilt", tmp_path / "asbuilt.html", doc)
    # the report of the change: before (the as-built campaign) and after, for DoF 1
    page = tmp_path / "fixed.html"
    out = ros_graph.run("superb_experiments", "report", str(tmp_bags / "fixed"), "--baseline",
                        str(tmp_bags / "asbuilt"), "--out", str(page), "--lowpass-hz",
                        str(LOWPASS_HZ), timeout=240)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    if chromium_executable() is None:
        return  # (report_page above skipped the browser and said why)
    reading = open_report(page)
    check_page(reading, section_ids(with_baseline=True))
    [row] = reading.table("comparison", "comparison")
    assert row["data"]["dof"] == "1"
    cells = {k: value(v) for k, v in row["cells"].items()}
    assert cells["before_force_reduction"] == red.force_reduction
    assert cells["after_force_reduction"] == red_after.force_reduction
    assert cells["change_force_reduction"] == pytest.approx(
        red_after.force_reduction - red.force_reduction)


def report_page(ros_graph: Any, campaign: Path, page: Path, identified: dict[str, Any]) -> None:
    """``report`` of ``campaign``, checked in the browser against ``analyze --json`` and
    ``identified`` (``identify --json``); both analyses with the test's low-pass."""
    out = ros_graph.run("superb_experiments", "report", str(campaign), "--out", str(page),
                        "--lowpass-hz", str(LOWPASS_HZ), timeout=240)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    assert page.stat().st_size < 3e6
    ana = ros_graph.run("superb_experiments", "analyze", str(campaign), "--json",
                        "--lowpass-hz", str(LOWPASS_HZ), timeout=240)
    assert ana.returncode == 0, ana.stderr[-2000:]
    if chromium_executable() is None:
        # not opened: the rest of this test still runs (test_report.py skips, saying why)
        print("no chromium: the report is written but not opened in a browser")
        return
    reading = open_report(page, screenshots={"report-first-screen.png": "viewport",
                                             "report-reactions.png": "#reactions"})
    check_page(reading, section_ids())
    assert check_tables(reading, json.loads(ana.stdout), identified) > 50
    # the simulated plant, the commit and the plan are on the page
    assert "thesis" in reading.text and "sha256" in reading.text
