"""The docs: the generated ones are current, and every doc stands alone (refers only to files
in the repo)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_interfaces_doc_is_generated_from_the_current_definitions() -> None:
    result = subprocess.run([sys.executable, "scripts/gen_interfaces_doc.py", "--check"],
                            cwd=ROOT, capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr


def test_every_interface_file_is_listed_in_cmakelists() -> None:
    cmake = (ROOT / "src/superb_msgs/CMakeLists.txt").read_text()
    files = sorted(
        str(p.relative_to(ROOT / "src/superb_msgs"))
        for kind in ("msg", "srv", "action")
        for p in (ROOT / "src/superb_msgs" / kind).glob(f"*.{kind}")
    )
    missing = [f for f in files if f'"{f}"' not in cmake]
    assert missing == []


def test_architecture_doc_names_every_package_and_subpackage() -> None:
    """docs/architecture.md matches the tree: every package and subpackage is placed in it."""
    text = (ROOT / "docs/architecture.md").read_text()
    packages = sorted(p.parent.name for p in (ROOT / "src").glob("*/package.xml"))
    assert [p for p in packages if f"`{p}`" not in text] == []
    subpackages = sorted(
        f"{init.parent.parent.name}/{init.parent.name}/"
        for init in (ROOT / "src").glob("*/superb_*/*/__init__.py"))
    assert subpackages, "no subpackages found"
    assert [s for s in subpackages if s not in text] == []
def _docs() -> list[Path]:
    """README.md, docs/*.md and the Markdown files under src/ (not in hidden folders: caches)."""
    in_src = [p for p in sorted((ROOT / "src").glob("**/*.md"))
              if not any(part.startswith(".") for part in p.relative_to(ROOT).parts)]
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), *in_src]


def test_docs_refer_only_to_files_inside_the_repo() -> None:
    problems = []
    for doc in _docs():
        text = doc.read_text(encoding="utf-8")
        name = doc.relative_to(ROOT)
        problems += [f"{name}: path out of its folder '{m.group(0)}'"
                     for m in re.finditer(r"(?<![\w.])\.\./\S*", text)]
        for m in re.finditer(r"(?<![\w./-])[\w./-]*\w\.(?:md|txt|pdf)\b", text):
            ref = m.group(0)
            inside = not ref.startswith("/") and any(
                (base / ref).is_file() and (base / ref).resolve().is_relative_to(ROOT)
                for base in (ROOT, doc.parent))
            if not inside:
                problems.append(f"{name}: '{ref}' is not a file of the repo")
    assert problems == [], "\n".join(problems)
