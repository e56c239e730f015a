"""Open a report page (superb_experiments.report) in headless Chromium and read it back.

Debian's ``chromium`` driven by the pinned ``playwright`` package through ``executable_path``
(``make setup`` installs chromium where the machine allows: scripts/setup.sh). Every request
the page makes is routed: the page file itself is let through, anything else is refused and
recorded, so a test can assert that none happened. What the page shows is read back from
the DOM: the sections, every inline figure's rendered size, and every table row's ``data-*``
attributes with its number cells (``data-key`` -> ``data-value``).
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

#: set to 1 to (re)write the screenshots of docs/report.md from the test that opens a report
UPDATE_SCREENSHOTS = "SUPERB_UPDATE_DOC_SCREENSHOTS"
DOCS = Path(__file__).resolve().parents[2] / "docs"

READ_PAGE = """() => {
  const sections = [...document.querySelectorAll('section[data-section]')].map(s => s.id);
  const figures = [...document.querySelectorAll('svg.figure')].map(s => {
    const r = s.getBoundingClientRect();
    return {figure: s.dataset.figure, section: s.closest('section').id,
            width: r.width, height: r.height,
            drawn: s.querySelectorAll('path, use, line, polyline').length};
  });
  const rows = [...document.querySelectorAll('section[data-section] tr')].map(tr => {
    const cells = {};
    tr.querySelectorAll('td[data-key]').forEach(td => {
      cells[td.dataset.key] = td.dataset.value;
    });
    const data = {...tr.dataset};
    return {section: tr.closest('section').id,
            table: tr.closest('table').className, data: data, cells: cells};
  }).filter(r => Object.keys(r.cells).length + Object.keys(r.data).length > 0);
  const unidentified = [...document.querySelectorAll(
    'section[data-section] table.not-identifiable li[data-name]')].map(li => ({
      section: li.closest('section').id, name: li.dataset.name}));
  return {sections, figures, rows, unidentified, scripts: document.scripts.length,
          text: document.body.innerText};
}"""


def chromium_executable() -> str | None:
    """The system's Chromium (``SUPERB_CHROMIUM`` overrides), or None."""
    exe = os.environ.get("SUPERB_CHROMIUM") or shutil.which("chromium") \
        or shutil.which("chromium-browser")
    return exe if exe and Path(exe).exists() else None


def require_browser() -> str:
    """Chromium's path; skips the test (saying why) where there is no browser to drive."""
    exe = chromium_executable()
    if exe is None:
        pytest.skip("no chromium on this machine (make setup installs Debian's chromium where "
                    "it runs as root with apt-get; SUPERB_CHROMIUM=/path selects another)")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError as err:
        pytest.skip(f"the playwright package is not installed ({err}): make setup")
    return exe


@dataclass
class PageReading:
    sections: list[str]
    figures: list[dict[str, Any]]
    rows: list[dict[str, Any]]
    unidentified: list[dict[str, str]]   # section, name of every "not identifiable" item
    scripts: int
    text: str
    requests: list[str] = field(default_factory=list)   # every request the page made
    refused: list[str] = field(default_factory=list)    # requests other than the file
    console: list[str] = field(default_factory=list)    # console errors and warnings
    page_errors: list[str] = field(default_factory=list)

    def table(self, section: str, table: str) -> list[dict[str, Any]]:
        """Rows of one table: ``{"data": tr's data-*, "cells": data-key -> data-value}``."""
        return [r for r in self.rows if r["section"] == section and r["table"] == table]


def value(raw: str) -> Any:
    """A number cell's ``data-value`` as the JSON documents hold it (number, bool, null,
    list of numbers)."""
    return json.loads(raw)


def open_report(page_file: Path, screenshots: dict[str, str] | None = None,
                width: int = 1100, height: int = 1400, pdf: Path | None = None) -> PageReading:
    """Load ``page_file`` from disk in headless Chromium and read it back.

    ``pdf``: also print the page to this file (A4, the page's print style sheet).
    ``screenshots``: file name in docs/ -> CSS selector (``"viewport"``: the first screen),
    written only when the environment sets SUPERB_UPDATE_DOC_SCREENSHOTS=1.
    """
    from playwright.sync_api import sync_playwright

    exe = require_browser()
    url = page_file.resolve().as_uri()
    refused: list[str] = []
    requests: list[str] = []
    console: list[str] = []
    errors: list[str] = []

    def route(r: Any) -> None:
        if r.request.url == url:
            r.continue_()
        else:
            refused.append(r.request.url)
            r.abort()

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=exe, args=["--no-sandbox"])
        try:
            ctx = browser.new_context(viewport={"width": width, "height": height},
                                      java_script_enabled=True, offline=True)
            page = ctx.new_page()
            page.route("**/*", route)
            page.on("request", lambda req: requests.append(req.url))
            page.on("console", lambda m: console.append(f"{m.type}: {m.text}")
                    if m.type in ("error", "warning") else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(url, wait_until="load")
            doc = page.evaluate(READ_PAGE)
            if pdf is not None:
                page.pdf(path=str(pdf), format="A4", margin={"top": "15mm", "bottom": "15mm",
                                                             "left": "15mm", "right": "15mm"})
            if screenshots and os.environ.get(UPDATE_SCREENSHOTS) == "1":
                for name, selector in screenshots.items():
                    if selector == "viewport":
                        page.screenshot(path=str(DOCS / name))
                    else:
                        page.locator(selector).first.screenshot(path=str(DOCS / name))
        finally:
            browser.close()
    return PageReading(sections=doc["sections"], figures=doc["figures"], rows=doc["rows"],
                       unidentified=doc["unidentified"], scripts=doc["scripts"],
                       text=doc["text"], requests=requests, refused=refused, console=console,
                       page_errors=errors)


def _one(rows: list[dict[str, Any]], **data: str) -> dict[str, str]:
    found = [r["cells"] for r in rows if all(r["data"].get(k) == v for k, v in data.items())]
    assert len(found) == 1, (data, rows)
    return found[0]


def check_page(page: PageReading, sections: list[str]) -> None:
    """Every section present, every figure drawn with a non-zero size, nothing but the file
    requested, no script, no console error or page error."""
    assert page.sections == sections
    assert page.figures, "no figure on the page"
    for f in page.figures:
        assert f["width"] > 100 and f["height"] > 100 and f["drawn"] > 10, f
    assert page.refused == [] and len(set(page.requests)) == 1, (page.refused, page.requests)
    assert page.scripts == 0
    assert page.console == [] and page.page_errors == [], (page.console, page.page_errors)


def check_tables(page: PageReading, analysis: dict[str, Any], identification: dict[str, Any],
                 prefix: str = "") -> int:
    """The page's numbers equal ``analyze --json`` and ``identify --json`` of the campaign
    (exactly: the page carries each float's repr). Returns the number of values compared."""
    n = 0
    red_rows = page.table(prefix + "reductions", "reductions")
    assert len(red_rows) == len(analysis["reductions"]), (red_rows, analysis["reductions"])
    for x in analysis["reductions"]:
        cells = _one(red_rows, dof=str(x["dof"]), g=repr(x["peak_tip_accel_g"]))
        for key in ("peak_tip_accel_g", "measured_peak_tip_accel_g", "force_reduction",
                    "moment_reduction", "model_force_reduction", "model_moment_reduction"):
            assert value(cells[key]) == x[key], (key, cells, x)
            n += 1
    log = page.table(prefix + "runlog", "runlog")
    settle = page.table(prefix + "settling", "settling")
    for r in analysis["runs"]:
        cells = _one(log, run=r["id"])
        assert cells["status"] == r["status"] and cells["stop_reason"] == (r["stop_reason"]
                                                                            or ""), (cells, r)
        if "lost_samples" in r:  # an analysed run (not a skipped one)
            for key in ("dof", "lost_samples", "gaps", "saturated", "planned_peak_tip_accel_g",
                        "peak_tip_accel_g"):
                assert value(cells[key]) == r[key], (key, cells, r)
                n += 1
            if r["kind"] != "sweep":
                s = _one(settle, run=r["id"])
                for key in ("settling_force_s", "settling_moment_s", "settling_tip_s"):
                    assert value(s[key]) == r[key], (key, s, r)
                    n += 1
    sweeps = page.table(prefix + "sweeps", "sweeps")
    assert len(sweeps) == len(analysis["sweeps"])
    for s in analysis["sweeps"]:
        assert value(_one(sweeps, run=s["id"])["eigenfrequencies_hz"]) == \
            s["eigenfrequencies_hz"]
        n += 1
    cms = page.table(prefix + "identification", "counter-masses")
    assert len(cms) == len(identification["counter_masses"])
    for c in identification["counter_masses"]:
        cells = _one(cms, dof=str(c["dof"]), name=c["name"])
        for key in ("delta_mass_kg", "sigma_kg", "position_m", "angle_deg",
                    "delta_inertia_kgm2"):
            assert value(cells[key]) == c[key], (key, cells, c)
            n += 1
    after = page.table(prefix + "identification", "predicted-after")
    assert len(after) == len(identification["predicted_after"])
    for dof, red in identification["predicted_after"].items():
        cells = _one(after, dof=dof.removeprefix("dof"))
        for key in ("force_reduction", "moment_reduction"):
            assert value(cells[key]) == red[key], (key, cells, red)
            n += 1
    ident = page.table(prefix + "identification", "identified")
    assert len(ident) == len(identification["identified"])
    for i in identification["identified"]:
        cells = _one(ident, parameter=i["parameter"])
        assert (value(cells["value"]), value(cells["sigma"])) == (i["value"], i["sigma"]), i
        n += 2
    names = [u["name"] for u in page.unidentified if u["section"] == prefix + "identification"]
    assert sorted(names) == sorted(i["name"] for i in identification["not_identifiable"])
    n += len(names)
    return n
