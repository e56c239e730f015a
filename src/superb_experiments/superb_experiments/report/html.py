"""HTML building blocks of the report: escaping, number cells, tables, the page itself.

The page is one file: its style sheet inline, its figures inline SVG, no script and no
reference to anything outside it (no font, image or style sheet to fetch), so it opens from
disk, reads in any browser and prints to PDF. Every number cell carries its exact value in
``data-value`` (Python's ``repr`` of the float, so it equals the JSON documents' number) and
its field in ``data-key``: what the browser test compares with ``analyze --json`` and
``identify --json``.
"""

from __future__ import annotations

import html
import math
from collections.abc import Iterable, Sequence
from typing import Any

CSS = """
:root { --ink: #111; --muted: #555; --rule: #bbb; --bad: #8b0000; }
* { box-sizing: border-box; }
body { font: 11pt/1.4 "DejaVu Sans", Arial, Helvetica, sans-serif; color: var(--ink);
       margin: 1.5em auto; max-width: 72em; padding: 0 1em; }
h1 { font-size: 1.6em; margin: 0 0 .2em; }
h2 { font-size: 1.25em; border-bottom: 1px solid var(--rule); margin-top: 1.8em; }
h3 { font-size: 1.05em; margin-top: 1.3em; }
table { border-collapse: collapse; margin: .6em 0; font-size: .88em; }
th, td { border: 1px solid var(--rule); padding: .2em .45em; text-align: left;
         vertical-align: top; }
th { background: #eee; }
table.runlog td:nth-child(7) { max-width: 18em; overflow-wrap: anywhere; }
table.runlog td:first-child { min-width: 9em; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
tr.bad td { color: var(--bad); }
p.note, figcaption, .muted { color: var(--muted); font-size: .9em; }
figure { margin: 1em 0; break-inside: avoid; page-break-inside: avoid; }
figure svg.figure { width: 100%; height: auto; display: block; }
.pair { display: grid; grid-template-columns: 1fr 1fr; gap: 1em; }
.pair > figure { margin: 0; }
code { font-size: .95em; }
nav ol { padding: 0; margin: .3em 0; }
nav li { display: inline; margin-right: 1.2em; }
table.runlog, table.identified { font-size: .8em; }
dl.facts { display: grid; grid-template-columns: max-content auto; gap: .15em 1em; }
dl.facts.wide { grid-template-columns: max-content auto max-content auto; font-size: .9em; }
dl.facts dt { font-weight: bold; }
dl.facts dd { margin: 0; }
ul.problems li { color: var(--bad); }
@media print {
  body { margin: 0; max-width: none; font-size: 10pt; }
  h2 { break-after: avoid; page-break-after: avoid; }
  table { break-inside: auto; }
  tr { break-inside: avoid; }
  .pair { grid-template-columns: 1fr; }  /* before above after: full width, legible */
}
"""


def esc(v: Any) -> str:
    return html.escape(str(v), quote=True)


def fmt(v: Any, digits: int = 4) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return "–" if not math.isfinite(v) else f"{v:.{digits}g}"
    return str(v)


def pct(v: float | None) -> str:
    return "–" if v is None or not math.isfinite(v) else f"{100 * v:.1f} %"


def num(v: Any, key: str, text: str | None = None) -> str:
    """A number cell: shown as ``text`` (default :func:`fmt`), exact in ``data-value``."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        raw = "null"
    elif isinstance(v, bool):
        raw = "true" if v else "false"
    else:
        raw = repr(float(v)) if isinstance(v, float) else str(v)
    shown = fmt(v) if text is None else text
    return f'<td class="num" data-key="{esc(key)}" data-value="{esc(raw)}">{esc(shown)}</td>'


def cell(v: Any, key: str | None = None) -> str:
    attr = f' data-key="{esc(key)}" data-value="{esc("" if v is None else v)}"' if key else ""
    return f"<td{attr}>{esc(fmt(v))}</td>"


def raw_cell(markup: str) -> str:
    return f"<td>{markup}</td>"


def table(headers: Sequence[str], rows: Iterable[tuple[str, Sequence[str]] | Sequence[str]],
          cls: str = "") -> str:
    """A table; each row is its cells' markup, or (tr attributes, cells)."""
    out = [f'<table class="{esc(cls)}"><thead><tr>'
           + "".join(f"<th>{esc(h)}</th>" for h in headers) + "</tr></thead><tbody>"]
    n = 0
    for row in rows:
        attrs, cells = row if isinstance(row, tuple) else ("", row)
        out.append(f"<tr{(' ' + attrs) if attrs else ''}>{''.join(cells)}</tr>")
        n += 1
    if n == 0:
        out.append(f'<tr><td colspan="{len(headers)}" class="muted">none</td></tr>')
    out.append("</tbody></table>")
    return "".join(out)


def attrs(**kw: Any) -> str:
    """``data-*`` attributes of a row (underscores become dashes; ``None`` left out)."""
    return " ".join(f'data-{k.replace("_", "-")}="{esc(v)}"' for k, v in kw.items()
                    if v is not None)


def section(sid: str, title: str, body: Sequence[str]) -> str:
    return (f'<section id="{esc(sid)}" data-section="{esc(sid)}"><h2>{esc(title)}</h2>'
            + "".join(body) + "</section>")


def facts(items: Iterable[tuple[str, str]], cls: str = "") -> str:
    """A definition list of (label, markup); ``cls="wide"``: two pairs per line."""
    inner = "".join(f"<dt>{esc(k)}</dt><dd>{v}</dd>" for k, v in items)
    return f'<dl class="facts {esc(cls)}">{inner}</dl>'


def document(title: str, body: Sequence[str]) -> str:
    """The whole page. The content security policy forbids fetching anything at all."""
    csp = "default-src 'none'; style-src 'unsafe-inline'; img-src data:"
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f'<meta http-equiv="Content-Security-Policy" content="{csp}">'
            '<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{esc(title)}</title><style>{CSS}</style></head><body>"
            + "".join(body) + "</body></html>\n")
