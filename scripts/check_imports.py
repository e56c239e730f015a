#!/usr/bin/env python3
"""Find import circles among the project's modules, and the modules that are too long.

    python scripts/check_imports.py [ROOT] [--max-lines N] [--fail-long]

Two graphs are read from the source with ``ast`` (nothing is imported): the modules of every
package under ``ROOT/src/*/<pkg>/`` (dotted names, packages and their ``__init__`` included), and
the scripts ``ROOT/benchmarks/*.py`` (which import each other by their bare names). An edge is
any ``import`` or ``from ... import`` of a module of the same graph, at module level or inside a
function or class (a function-level import is how a circle hides); imports under
``if TYPE_CHECKING:`` are not edges (they never run). ``from a.b import c`` is an edge to the
module ``a.b.c`` when it exists, else to ``a.b``; importing ``a.b.c`` is not counted as
importing ``a.b``'s ``__init__`` (a package re-exporting its modules is not a circle). With
``--type-checking`` the ``TYPE_CHECKING`` imports count too (a circle of annotations only).

Every circle is a strongly connected component of a graph: each is printed with its modules and
one cycle through them. Exit status: 1 if a circle was found (or, with ``--fail-long``, a module
is longer than ``--max-lines``), else 0. Modules over ``--max-lines`` lines are listed, as a
report only unless ``--fail-long``.
"""

from __future__ import annotations

import argparse
import ast
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class Graph:
    """Modules (dotted name -> file) and their import edges (name -> names imported)."""

    name: str
    files: dict[str, Path] = field(default_factory=dict)
    edges: dict[str, set[str]] = field(default_factory=dict)


def _is_type_checking(test: ast.expr) -> bool:
    """``TYPE_CHECKING`` or ``typing.TYPE_CHECKING`` (any ``x.TYPE_CHECKING``)."""
    return ((isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
            or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"))


def _imports(tree: ast.AST, type_checking: bool) -> Iterator[ast.Import | ast.ImportFrom]:
    """Every import statement of ``tree`` at any depth, except under ``if TYPE_CHECKING:``
    (unless ``type_checking``)."""
    stack: list[ast.AST] = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
            continue
        if not type_checking and isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
            continue
        stack.extend(ast.iter_child_nodes(node))


def _targets(node: ast.Import | ast.ImportFrom, module: str, is_package: bool) -> Iterator[str]:
    """The dotted names ``node`` may import (modules or, for ``from``, attributes of one)."""
    if isinstance(node, ast.Import):
        for alias in node.names:
            yield alias.name
        return
    if node.level:
        parts = module.split(".") if is_package else module.split(".")[:-1]
        if node.level > 1:
            parts = parts[:len(parts) - (node.level - 1)]
        base = ".".join([*parts, node.module] if node.module else parts)
    else:
        base = node.module or ""
    for alias in node.names:
        yield f"{base}.{alias.name}" if alias.name != "*" else base
    yield base


def _resolve(name: str, known: dict[str, Path]) -> str | None:
    """The longest prefix of ``name`` that is a module of the graph, or None."""
    parts = name.split(".")
    for n in range(len(parts), 0, -1):
        candidate = ".".join(parts[:n])
        if candidate in known:
            return candidate
    return None


def _add_edges(graph: Graph, type_checking: bool) -> None:
    for module, path in graph.files.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        is_package = path.name == "__init__.py"
        out: set[str] = set()
        for node in _imports(tree, type_checking):
            names = list(_targets(node, module, is_package))
            if isinstance(node, ast.ImportFrom):
                # ``from a.b import c, d``: each of a.b.c / a.b.d if a module, else a.b itself
                *members, base = names
                found = {m for m in members if m in graph.files}
                if len(found) < len(members):
                    found.add(base)
                targets = {_resolve(f, graph.files) for f in found}
            else:
                targets = {_resolve(n, graph.files) for n in names}
            out.update(t for t in targets if t is not None and t != module)
        graph.edges[module] = out


def source_graph(root: Path, type_checking: bool = False) -> Graph:
    """The modules of every package ``root/src/*/<pkg>/`` (a folder with ``__init__.py``)."""
    graph = Graph("src")
    for init in sorted(root.glob("src/*/*/__init__.py")):
        top = init.parent
        for path in sorted(top.rglob("*.py")):
            rel = path.relative_to(top.parent).with_suffix("")
            parts = list(rel.parts)
            if any(p in {"test", "tests"} for p in parts):
                continue
            if not all((top.parent.joinpath(*parts[:i]) / "__init__.py").exists()
                       for i in range(1, len(parts))):
                continue  # a folder that is no package (data, scripts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            graph.files[".".join(parts)] = path
    _add_edges(graph, type_checking)
    return graph


def benchmarks_graph(root: Path, type_checking: bool = False) -> Graph:
    """The scripts ``root/benchmarks/*.py``, named by their stems."""
    graph = Graph("benchmarks")
    for path in sorted(root.glob("benchmarks/*.py")):
        graph.files[path.stem] = path
    _add_edges(graph, type_checking)
    return graph


def circles(graph: Graph) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    found: list[list[str]] = []
    counter = 0
    for start in sorted(graph.edges):
        if start in index:
            continue
        work: list[tuple[str, Iterator[str]]] = [(start, iter(sorted(graph.edges[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.edges.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return sorted(found)


def one_cycle(graph: Graph, component: Iterable[str]) -> list[str]:
    """A shortest cycle through the first module of ``component``, inside it (breadth first)."""
    members = set(component)
    start = min(members)
    previous: dict[str, str] = {}
    frontier = [start]
    while frontier:
        following = []
        for node in frontier:
            for child in sorted(graph.edges[node] & members):
                if child == start:
                    path = [node]
                    while path[-1] != start:
                        path.append(previous[path[-1]])
                    return [*reversed(path), start]
                if child not in previous:
                    previous[child] = node
                    following.append(child)
        frontier = following
    return [start]


def long_modules(graph: Graph, max_lines: int) -> list[tuple[str, int]]:
    """The modules of ``graph`` longer than ``max_lines`` lines, longest first."""
    lengths = [(m, len(p.read_text(encoding="utf-8").splitlines()))
               for m, p in graph.files.items()]
    return sorted(((m, n) for m, n in lengths if n > max_lines), key=lambda x: (-x[1], x[0]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("root", nargs="?", type=Path, default=Path(__file__).resolve().parent.parent,
                    help="the project's root folder (default: this script's checkout)")
    ap.add_argument("--max-lines", type=int, default=None, metavar="N",
                    help="also list the modules longer than N lines")
    ap.add_argument("--type-checking", action="store_true",
                    help="count the imports under `if TYPE_CHECKING:` as edges too")
    ap.add_argument("--fail-long", action="store_true",
                    help="exit 1 if a module is longer than --max-lines (default: report only)")
    args = ap.parse_args(argv)
    if args.fail_long and args.max_lines is None:
        ap.error("--fail-long needs --max-lines")
    if not args.root.is_dir():
        ap.error(f"{args.root}: not a folder")
    failed = False
    for graph in (source_graph(args.root, args.type_checking),
                  benchmarks_graph(args.root, args.type_checking)):
        found = circles(graph)
        edges = sum(len(e) for e in graph.edges.values())
        print(f"{graph.name}: {len(graph.files)} modules, {edges} imports, "
              f"{len(found)} circle(s)")
        for component in found:
            failed = True
            print(f"  circle: {' -> '.join(one_cycle(graph, component))}"
                  + (f"  (component: {', '.join(component)})" if len(component) > 2 else ""))
        if args.max_lines is not None:
            long = long_modules(graph, args.max_lines)
            print(f"  {len(long)} module(s) over {args.max_lines} lines")
            for module, lines in long:
                print(f"    {lines:5d}  {graph.files[module].relative_to(args.root)}")
            failed = failed or (args.fail_long and bool(long))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
