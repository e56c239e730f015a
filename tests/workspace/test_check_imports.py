"""scripts/check_imports.py: no import circle in src/ nor benchmarks/ and no module over 400
lines, and it finds a circle where there is one."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "check_imports.py"


def load_checker():
    spec = importlib.util.spec_from_file_location("check_imports", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules["check_imports"] = module  # its dataclasses look their module up
    assert spec.loader is not None
    spec.loader.exec_module(module)
    return module


def test_the_tree_has_no_import_circle_and_no_module_over_400_lines() -> None:
    out = _check("--type-checking", "--max-lines", "400", "--fail-long")
    assert out.returncode == 0, out.stdout + out.stderr
    assert "src: " in out.stdout and "benchmarks: " in out.stdout
    assert "0 circle(s)" in out.stdout and "circle:" not in out.stdout
    assert out.stdout.count("0 module(s) over 400 lines") == 2, out.stdout


def _check(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), *args], check=False,
                          capture_output=True, text=True, timeout=120)


def _tree(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root


def test_finds_a_circle_hidden_in_a_function(tmp_path: Path) -> None:
    root = _tree(tmp_path, {
        "src/dist/pkg/__init__.py": "",
        "src/dist/pkg/sub/__init__.py": "",
        "src/dist/pkg/sub/a.py": "from pkg.sub.b import B\n",
        # the edge back: inside a function, relative
        "src/dist/pkg/sub/b.py": "B = 1\n\ndef f():\n    from . import a\n    return a\n",
        "src/dist/pkg/c.py": "import pkg.sub.a\n",
        "benchmarks/run.py": "import harness\n",
        "benchmarks/harness.py": "def main():\n    import run\n",
    })
    out = _check(str(root))
    assert out.returncode == 1
    assert "circle: pkg.sub.a -> pkg.sub.b -> pkg.sub.a" in out.stdout
    assert "circle: harness -> run -> harness" in out.stdout
    assert "pkg.c" not in out.stdout  # it imports the circle, it is not in it


def test_type_checking_imports_are_no_edges_unless_asked(tmp_path: Path) -> None:
    checker = load_checker()
    root = _tree(tmp_path, {
        "src/dist/pkg/__init__.py": "",
        "src/dist/pkg/a.py": "from pkg.b import B\n",
        "src/dist/pkg/b.py": ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                              "    from pkg.a import A\nB = 1\n"),
    })
    assert checker.circles(checker.source_graph(root)) == []
    assert checker.circles(checker.source_graph(root, type_checking=True)) == [["pkg.a",
                                                                                  "pkg.b"]]


def test_long_modules_are_reported_and_fail_only_when_asked(tmp_path: Path) -> None:
    root = _tree(tmp_path, {"src/dist/pkg/__init__.py": "",
                            "src/dist/pkg/long.py": "x = 1\n" * 12})
    report = _check(str(root), "--max-lines", "10")
    assert report.returncode == 0
    assert "1 module(s) over 10 lines" in report.stdout
    assert "12  src/dist/pkg/long.py" in report.stdout
    strict = _check(str(root), "--max-lines", "10", "--fail-long")
    assert strict.returncode == 1
