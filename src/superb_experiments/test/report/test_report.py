"""The campaign report (issue 25) on synthetic bags: the page read back in headless Chromium
equals ``analyze --json`` and ``identify --json``, names a broken bag and still reports the
rest; no completed run is a clear error; a baseline with another plan compares what is
comparable and lists the rest. (The simulated rig's campaign: test_identify_sim_rig.py.)"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from superb_experiments.analysis import cli as analyze_cli
from superb_experiments.analysis.synthetic_bags import Mode, SyntheticRunSpec, write_run
from superb_experiments.identification import cli as identify_cli
from superb_experiments.report import build_report, render, section_ids
from superb_experiments.report import cli as report_cli
from superb_experiments.report.figure_sections import trusted_ranges
from superb_experiments.report.figures import trusted_phase

from tests.harness.report_browser import check_page, check_tables, open_report, require_browser


def _campaign(root: Path) -> Path:
    c = "camp"
    write_run(root, SyntheticRunSpec(run_id="dof1-unbalanced", campaign=c, build="unbalanced"))
    write_run(root, SyntheticRunSpec(run_id="dof1-balanced", campaign=c, build="balanced",
                                     seed=2))
    write_run(root, SyntheticRunSpec(run_id="sweep-dof1", campaign=c, kind="sweep",
                                     build="balanced", modes=(Mode(100.0),),
                                     chirp_duration=4.0, seed=3))
    write_run(root, SyntheticRunSpec(run_id="dof2-balanced", campaign=c, dof=2, build="balanced",
                                     stop_reason="aborted: drive fault", seed=4))
    write_run(root, SyntheticRunSpec(run_id="dof2-unbalanced", campaign=c, dof=2,
                                     build="unbalanced", truncate_bytes=200_000, seed=5))
    return root / c


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _campaign(tmp_path_factory.mktemp("bags"))


def _json(main: Any, argv: list[str], capsys: pytest.CaptureFixture[str]) -> dict[str, Any]:
    capsys.readouterr()
    main(argv)
    return json.loads(capsys.readouterr().out)


def test_page_in_browser_equals_analyze_and_identify(campaign: Path, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    require_browser()
    out = tmp_path / "report.html"
    rc = report_cli.main([str(campaign), "--out", str(out)])
    err = capsys.readouterr().err
    # the broken bag is named (exit 2), the rest is reported
    assert rc == 2 and "dof2-unbalanced" in err, err
    analysis = _json(analyze_cli.main, [str(campaign), "--json"], capsys)
    identification = _json(identify_cli.main, [str(campaign), "--json"], capsys)
    assert analysis["reductions"] and analysis["sweeps"] and identification["counter_masses"]

    page = open_report(out, pdf=tmp_path / "report.pdf")
    check_page(page, section_ids())
    # it prints: a PDF of several A4 pages (the figures as vectors keep it small)
    printed = (tmp_path / "report.pdf").read_bytes()
    pages = len(re.findall(rb"/Type\s*/Page[^s]", printed))
    assert printed.startswith(b"%PDF") and 3 <= pages <= 20, pages
    assert {f["section"] for f in page.figures} == {"reactions", "sweeps"}
    compared = check_tables(page, analysis, identification)
    assert compared > 40
    log = {r["data"]["run"]: r["data"]["status"] for r in page.table("runlog", "runlog")}
    assert log == {"dof1-unbalanced": "ok", "dof1-balanced": "ok", "sweep-dof1": "ok",
                   "dof2-balanced": "aborted", "dof2-unbalanced": "unreadable"}
    problems = page.text[page.text.index("Problems and notes"):]
    assert "dof2-unbalanced" in problems and "dof2-balanced: aborted" in problems


def test_no_completed_run_is_a_clear_error(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    write_run(tmp_path, SyntheticRunSpec(run_id="r1", campaign="c",
                                         stop_reason="aborted: lock not confirmed"))
    write_run(tmp_path, SyntheticRunSpec(run_id="r2", campaign="c", stop_reason=None, seed=2))
    out = tmp_path / "report.html"
    assert report_cli.main([str(tmp_path / "c"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no completed run" in err and "r1: aborted" in err and "r2: incomplete" in err, err
    assert not out.exists()
    assert report_cli.main([str(tmp_path / "nothing-here")]) == 2
    assert "no such run or campaign folder" in capsys.readouterr().err


def test_baseline_with_another_plan(tmp_path: Path) -> None:
    require_browser()
    # the baseline: DoF 1 with a poor balance (a tenth of the unbalanced reactions left) and
    # DoF 2; this campaign after the change: DoF 1 balanced only, and a sweep
    base, after = tmp_path / "before", tmp_path / "after"
    for dof in (1, 2):
        write_run(tmp_path, SyntheticRunSpec(run_id=f"dof{dof}-u", campaign="before", dof=dof,
                                             build="unbalanced", seed=dof))
        write_run(tmp_path, SyntheticRunSpec(run_id=f"dof{dof}-b", campaign="before", dof=dof,
                                             build="balanced", plant_build="unbalanced",
                                             reaction_scale=0.1, seed=10 + dof))
    write_run(tmp_path, SyntheticRunSpec(run_id="dof1-b", campaign="after", build="balanced",
                                         seed=21))
    write_run(tmp_path, SyntheticRunSpec(run_id="sweep-dof1", campaign="after", kind="sweep",
                                         build="balanced", modes=(Mode(100.0),),
                                         chirp_duration=3.0, seed=22))
    rep = build_report(after, baseline=base)
    cmp = rep.comparison
    assert cmp is not None
    [(key, before, now)] = cmp.rows
    assert key[0] == 1 and before.force_reduction == pytest.approx(0.9, abs=0.02)
    assert now.force_reduction > 0.95 and now.unbalanced == ["dof1-u"]  # borrowed
    assert cmp.borrowed == ["dof1-u"]
    assert [x for x in cmp.only_baseline if x.startswith("reduction DoF 2")]
    assert cmp.only_campaign == ["sweep of DoF 1"]
    out = tmp_path / "report.html"
    out.write_text(render(rep))
    page = open_report(out)
    check_page(page, section_ids(with_baseline=True))
    row = page.table("comparison", "comparison")[0]["cells"]
    assert json.loads(row["change_force_reduction"]) == pytest.approx(
        now.force_reduction - before.force_reduction)
    assert "only in the baseline before: reduction DoF 2" in page.text
    # the DoF 1 pair before and after, side by side
    assert {f["section"] for f in page.figures} == {"reactions", "sweeps"}
    assert sum(f["figure"].startswith("reactions-baseline") for f in page.figures) == 2


def test_phase_and_coherence_helpers() -> None:
    f = np.arange(10.0)
    coh = np.array([0.1, 0.9, 0.9, 0.9, 0.2, 0.9, 0.9, 0.95, 0.95, 0.3])
    assert trusted_ranges(f, coh, 0.8) == [(1.0, 3.0), (5.0, 8.0)]
    # a phase falling through -180 is unwrapped inside a trusted run, NaN outside
    h = np.exp(1j * np.radians(-np.linspace(100.0, 260.0, 10)))
    good = np.array([False] + [True] * 8 + [False])
    ph = trusted_phase(h, good)
    assert np.isnan(ph[0]) and np.isnan(ph[-1])
    assert ph[1:9] == pytest.approx(-np.linspace(100.0, 260.0, 10)[1:9])
