#!/usr/bin/env python3
"""Write docs/interfaces.md from the superb_msgs definitions (their comments carry the units).

    python scripts/gen_interfaces_doc.py          # rewrite docs/interfaces.md
    python scripts/gen_interfaces_doc.py --check  # exit 1 if the doc is out of date
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "src" / "superb_msgs"
DOC = ROOT / "docs" / "interfaces.md"

INTRO = """# Interfaces (`superb_msgs`)

Generated from `src/superb_msgs/` by `scripts/gen_interfaces_doc.py` (a test checks it is current):
edit the definitions, then rerun the script. Units are SI and radians throughout (REP 103); every
field's unit is in its comment. Topic and service *names* are in `docs/graph.md`.

Standard interfaces used where they fit: `sensor_msgs/JointState` (`joint_states`,
`drive/setpoints`), `geometry_msgs/WrenchStamped` (`loadcell/wrench`),
`trajectory_msgs/JointTrajectory` (profiles: positions rad, velocities rad/s, accelerations
rad/s^2, effort = torque feedforward Nm), `diagnostic_msgs/DiagnosticArray` (`diagnostics`),
`rosgraph_msgs/Clock` (replay). `superb_experiments interface_probe` round-trips every interface
below over DDS between two processes.
"""

KINDS = [("msg", "Messages"), ("srv", "Services"), ("action", "Actions")]


def render() -> str:
    parts = [INTRO]
    for kind, title in KINDS:
        parts.append(f"\n## {title}\n")
        for path in sorted((PKG / kind).glob(f"*.{kind}")):
            parts.append(f"\n### `superb_msgs/{kind}/{path.stem}`\n\n```\n"
                         f"{path.read_text().rstrip()}\n```\n")
    return "".join(parts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only check that the doc is current")
    args = parser.parse_args(argv)
    text = render()
    if args.check:
        if not DOC.exists() or DOC.read_text() != text:
            print(f"{DOC} is out of date: run scripts/gen_interfaces_doc.py", file=sys.stderr)
            return 1
        return 0
    DOC.write_text(text)
    print(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
