"""The result of a commissioning check: one :class:`Check` per item, a table and a JSON object."""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class Check:
    """One checked item. ``value`` is what was found, ``expected`` what passes (both readable
    text with units); ``detail`` says why it failed, or what else was seen."""

    name: str
    device: str
    passed: bool
    value: str
    expected: str
    detail: str = ""


def all_passed(checks: Iterable[Check]) -> bool:
    """True when there is at least one check and none failed."""
    checks = list(checks)
    return bool(checks) and all(c.passed for c in checks)


def failures(checks: Iterable[Check]) -> list[Check]:
    return [c for c in checks if not c.passed]


def to_json(checks: Sequence[Check]) -> str:
    """One JSON object: ``passed`` (all of them), ``failed`` (count) and every check."""
    return json.dumps({"passed": all_passed(checks), "failed": len(failures(checks)),
                       "checks": [asdict(c) for c in checks]}, indent=2)


def _clip(text: str, width: int) -> str:
    return text if len(text) <= width else text[: width - 3] + "..."


def to_table(checks: Sequence[Check], verbose: bool = False) -> str:
    """A PASS/FAIL table; the detail of every failed check (of every check with ``verbose``)
    follows its row, indented."""
    header = ("DEVICE", "CHECK", "RESULT", "VALUE", "EXPECTED")
    rows = [(c.device, c.name, "PASS" if c.passed else "FAIL", _clip(c.value, 48),
             _clip(c.expected, 40)) for c in checks]
    widths = [max(len(r[k]) for r in [header, *rows]) for k in range(len(header))]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)).rstrip()]
    for check, row in zip(checks, rows, strict=True):
        lines.append("  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True)).rstrip())
        if check.detail and (verbose or not check.passed):
            lines.append(f"    {check.detail}")
    failed = failures(checks)
    lines.append(f"{len(checks) - len(failed)} of {len(checks)} checks passed"
                 + (f"; FAILED: {', '.join(f'{c.device}: {c.name}' for c in failed)}"
                    if failed else ""))
    return "\n".join(lines)
