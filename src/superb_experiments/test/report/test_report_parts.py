"""Parts of the report (issue 25): what the campaign's files say (provenance), the figures'
print and greyscale rules, the page's self-containment; fast, no browser."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from superb_experiments.analysis.run import analyze_run
from superb_experiments.analysis.synthetic_bags import SyntheticRunSpec, write_run
from superb_experiments.report import build_report, render
from superb_experiments.report.figures import reactions_svg
from superb_experiments.report.provenance import campaign_info

SHA = "1bd0551dda492848" + "0" * 48


def _as_recorded(run_dir: Path, attempt_of: str | None = None) -> None:
    """Rewrite a synthetic run.yaml as the recorder writes it (docs/recording.md)."""
    flat = yaml.safe_load((run_dir / "run.yaml").read_text())
    flat["profile"].update(sample_rate=1000.0, max_velocity=30.0, max_acceleration=900.0)
    doc = {"campaign": flat["campaign"], "run_id": flat["run_id"], "git_commit": "abc123+dirty",
           "software_version": "0.1.0", "host": "rig-pc", "stop_reason": flat["stop_reason"],
           "start_time": "2026-12-01T10:00:00+00:00", "stop_time": "2026-12-01T10:00:05+00:00",
           "recorder": {"storage": "mcap", "compression": "zstd", "topics": ["/x"]},
           "run": {**{k: v for k, v in flat.items() if k != "stop_reason"}, "settle_time": 0.5,
                   "sequencer": {"pre_roll": 0.3, "drive_timeout": 0.5, "other": 1},
                   "planned": {"planned_peak_torque_nm": 15.5},
                   "simulated_plant": {"as_built_name": "thesis", "as_built_sha256": SHA}}}
    (run_dir / "run.yaml").write_text(yaml.safe_dump(doc))


def _campaign(root: Path) -> Path:
    write_run(root, SyntheticRunSpec(run_id="u", campaign="c", build="unbalanced"))
    write_run(root, SyntheticRunSpec(run_id="b", campaign="c", build="balanced",
                                     stop_reason="aborted: drive fault", seed=2))
    write_run(root, SyntheticRunSpec(run_id="b-retry1", campaign="c", build="balanced", seed=3))
    for run in ("u", "b", "b-retry1"):
        _as_recorded(root / "c" / run)
    (root / "c" / "campaign.yaml").write_text(yaml.safe_dump({
        "campaign": "c", "plan": "/x/plans/thesis.yaml", "description": "the thesis",
        "started": "2026-12-01T09:59:00+00:00", "finished": "2026-12-01T10:10:00+00:00",
        "runs": [{"run_id": "u", "attempt": 1, "success": True, "message": "completed"},
                 {"run_id": "b", "attempt": 1, "success": False, "message": "aborted: fault"},
                 {"run_id": "b-retry1", "attempt": 2, "success": True,
                  "message": "completed 1 repetition(s)", "duration_s": 4.2}]}))
    return root / "c"


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _campaign(tmp_path_factory.mktemp("bags"))


def test_provenance_from_campaign_and_run_yaml(campaign: Path) -> None:
    info = campaign_info(campaign)
    assert (info.name, info.plan_name, info.description) == ("c", "thesis", "the thesis")
    assert info.started == "2026-12-01T09:59:00+00:00"
    assert info.unique("git_commit") == ["abc123+dirty"]
    assert info.unique("as_built") == [("thesis", SHA)]
    s = info.settings()
    assert s["SYNC / setpoint rate [Hz]"] == [1000.0] and s["velocity limit [rad/s]"] == [30.0]
    assert s["sequencer pre_roll [s]"] == [0.3] and s["recorder compression"] == ["zstd"]
    assert not [k for k in s if "other" in k or "topics" in k]
    retry = info.attempts_of("b-retry1")
    assert retry is not None and (retry.attempt, retry.duration_s) == (2, 4.2)
    assert info.notes == []


def test_page_names_the_campaign_and_its_retry(campaign: Path) -> None:
    rep = build_report(campaign)
    page = render(rep)
    for text in ("abc123+dirty", "thesis", SHA[:16], "rig-pc", "aborted: drive fault",
                 "completed 1 repetition(s)", "thesis measured force"):
        assert text in page, text
    # the retry is attempt 2, the failed attempt's row is marked
    row = re.search(r'<tr data-run="b-retry1"[^>]*>(.*?)</tr>', page)
    assert row and 'data-key="attempt" data-value="2"' in row.group(1)
    assert 'data-key="planned_torque_nm" data-value="15.5"' in row.group(1)
    assert re.search(r'<tr data-run="b" data-status="aborted" class="bad">', page)
    # self-contained: no script, nothing to fetch
    assert "<script" not in page and not re.search(r'(src|href)="(?!#)', page)
    assert "default-src 'none'" in page


def test_reaction_figure_survives_greyscale(tmp_path: Path) -> None:
    root = tmp_path
    write_run(root, SyntheticRunSpec(run_id="u", campaign="c", build="unbalanced"))
    write_run(root, SyntheticRunSpec(run_id="b", campaign="c", build="balanced", seed=2))
    runs = [analyze_run(root / "c" / "u"), analyze_run(root / "c" / "b")]
    svg = reactions_svg(runs, "fig-1")
    # four curves per axis (measured and model of each build): each with its own dashes
    styles = re.findall(r'<path d="[^"]{200,}"[^>]*?style="([^"]*)"', svg)
    dashes = {re.search(r"stroke-dasharray: ([^;]+)", s).group(1) if "dasharray" in s
              else "solid" for s in styles}
    assert len(styles) >= 6 and len(dashes) == 4, dashes
    # labelled axes with units; ids prefixed, so figures do not collide in one page
    assert "|F| [N]" in svg and "[N m]" in svg and "[s]" in svg
    ids = re.findall(r'id="([^"]+)"', svg)
    assert ids and all(i.startswith("fig-1-") for i in ids)


def test_report_runs_without_ros(campaign: Path, tmp_path: Path) -> None:
    """The whole command, from parsing to the written page, with every ROS module unimportable."""
    code = """
import importlib.abc, sys
class NoRos(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split('.')[0] in ('rclpy', 'rcl_interfaces', 'rosidl_runtime_py', 'superb_msgs'):
            raise ImportError('no ROS here: ' + name)
sys.meta_path.insert(0, NoRos())
from superb_experiments.report.cli import main
rc = main([sys.argv[1], '--out', sys.argv[2]])
assert not [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'superb_msgs')]
sys.exit(rc)
"""
    out = tmp_path / "page.html"
    proc = subprocess.run([sys.executable, "-c", code, str(campaign), str(out)],
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert out.stat().st_size > 10_000
