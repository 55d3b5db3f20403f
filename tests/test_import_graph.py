"""The import graph of proute, optim and service is a DAG, and points one way (issue 14).

The graph is built from the source, not by importing it: every ``.py`` file under
``proute/``, ``optim/`` and ``service/`` is parsed with :mod:`ast` and every ``Import``
and ``ImportFrom`` node anywhere in the file is an edge, so lazy imports inside
functions count (they hid the ``environment <-> visibility/shadows/geodesic`` cycle).

Rules (decisions, written down once):

- **Modules.** ``pkg/__init__.py`` is the module ``pkg``; ``pkg/mod.py`` is ``pkg.mod``.
  Only modules of the three packages are nodes; third-party imports are ignored.
- **Resolution.** ``import a.b.c`` is an edge to ``a.b.c``. ``from a.b import c`` is an
  edge to the module ``a.b.c`` when it exists (importing a submodule), else to ``a.b``
  (a name defined or re-exported by it). Relative imports are resolved against the
  importing module's package first.
- **Packages and ``__init__`` re-exports.** Importing ``a.b.c`` runs ``a/__init__`` and
  ``a/b/__init__`` first; that implicit step is *not* an edge, so a package's
  ``__init__`` importing its own submodules (to re-export them) is not a cycle by
  itself. A module that imports a name *through* a package's ``__init__`` (``from
  proute.geometry import Environment``) does get the edge to that ``__init__``, and with
  it everything the ``__init__`` imports: if the module is itself one of those, that is
  a real cycle (at import time it would see a half-initialised package) and it fails.
- **TYPE_CHECKING.** Imports under ``if TYPE_CHECKING:`` (or ``typing.TYPE_CHECKING``)
  never run, so they do not count for the runtime graph. The geometry package is held
  to the stricter rule as well (:func:`test_geometry_layers_have_no_cycle_even_for_types`):
  its layers are a DAG with type-only imports counted, so a lower layer never names the
  facade even in an annotation.
- **Direction** (the design card): ``service -> optim -> proute``; proute imports neither
  optim nor service, optim does not import service.

Cycles that remain outside the geometry (modules other engineers are reworking) are
listed in :data:`KNOWN_CYCLES`: each entry is a strongly connected component as found
today. The check is strict both ways: a new cycle fails, and so does an entry that no
longer exists, so the list only shrinks (the lead empties it as the cycles are fixed).
"""

from __future__ import annotations

import ast
import itertools
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("proute", "optim", "service")

#: Strongly connected components of the runtime graph that exist outside proute.geometry
#: and are left to their owners (issue 14): the lead empties this set.
KNOWN_CYCLES: set[frozenset[str]] = set()  # emptied: service.stores, service.cli_input


@dataclass(frozen=True)
class Edge:
    """``source`` imports ``target`` at ``line`` (``type_only``: under TYPE_CHECKING)."""

    source: str
    target: str
    line: int
    type_only: bool


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


@cache
def _modules() -> dict[str, Path]:
    out: dict[str, Path] = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            out[_module_name(path)] = path
    return out


def _is_type_checking(test: ast.expr) -> bool:
    if isinstance(test, ast.Name):
        return test.id == "TYPE_CHECKING"
    return isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"


def _imports(tree: ast.AST) -> Iterator[tuple[ast.Import | ast.ImportFrom, bool]]:
    """Every import node of the tree, and whether it sits under ``if TYPE_CHECKING:``."""

    def walk(node: ast.AST, type_only: bool) -> Iterator[tuple[ast.Import | ast.ImportFrom, bool]]:
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node, type_only
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for statement in node.body:
                yield from walk(statement, True)
            for statement in node.orelse:
                yield from walk(statement, type_only)
            return
        for child in ast.iter_child_nodes(node):
            yield from walk(child, type_only)

    yield from walk(tree, False)


def _resolve(module: str, node: ast.ImportFrom) -> str:
    """The absolute base module of a ``from ... import`` (relative levels resolved)."""
    if not node.level:
        return node.module or ""
    is_package = _modules()[module].name == "__init__.py"
    package = module.split(".") if is_package else module.split(".")[:-1]
    base = package[: len(package) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


@cache
def _edges() -> tuple[Edge, ...]:
    modules = _modules()
    out: list[Edge] = []
    for module, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node, type_only in _imports(tree):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            else:
                base = _resolve(module, node)
                for alias in node.names:
                    sub = f"{base}.{alias.name}"
                    targets.append(sub if sub in modules else base)
            for target in targets:
                if target in modules and target != module:
                    out.append(Edge(module, target, node.lineno, type_only))
    return tuple(out)


def _graph(*, type_only: bool) -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {m: set() for m in _modules()}
    for edge in _edges():
        if type_only or not edge.type_only:
            graph[edge.source].add(edge.target)
    return graph


def _components(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with a cycle (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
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
    return found


def _cycle_in(component: list[str], graph: dict[str, set[str]]) -> list[str]:
    """One cycle through the component's first module (for the failure message)."""
    members = set(component)
    start = component[0]
    previous: dict[str, str] = {}
    frontier = [start]
    while frontier:  # breadth first, back to start
        nxt = []
        for node in frontier:
            for child in sorted(graph[node] & members):
                if child == start:
                    path = [node]
                    while path[-1] != start:
                        path.append(previous[path[-1]])
                    return [*reversed(path), start]
                if child not in previous:
                    previous[child] = node
                    nxt.append(child)
        frontier = nxt
    return component  # pragma: no cover - a component always has a cycle


def _describe(component: list[str], graph: dict[str, set[str]], *, type_only: bool) -> str:
    cycle = _cycle_in(component, graph)
    lines = []
    for source, target in itertools.pairwise(cycle):
        where = sorted(
            {
                e.line
                for e in _edges()
                if e.source == source and e.target == target and (type_only or not e.type_only)
            }
        )
        lines.append(f"  {source} -> {target} (line {', '.join(map(str, where))})")
    return f"cycle through {len(component)} modules {component}:\n" + "\n".join(lines)


def test_the_graph_sees_every_module_and_its_lazy_imports() -> None:
    """Sanity: the parser finds the packages, function-level and TYPE_CHECKING imports."""
    modules = _modules()
    assert {"proute", "proute.geometry", "proute.geometry.core", "optim", "service"} <= set(modules)
    edges = _edges()
    assert any(
        e.source == "proute.geometry" and e.target == "proute.geometry.environment" for e in edges
    )
    # proute/render.py imports the Environment inside a function (a lazy import)
    assert any(e.source == "proute.render" and e.target == "proute.geometry" for e in edges)


def test_runtime_import_graph_has_no_new_cycle() -> None:
    graph = _graph(type_only=False)
    components = _components(graph)
    new = [c for c in components if frozenset(c) not in KNOWN_CYCLES]
    gone = [sorted(c) for c in KNOWN_CYCLES if list(sorted(c)) not in components]
    message = "\n".join(_describe(c, graph, type_only=False) for c in new)
    assert not new, f"import cycles (lazy imports included):\n{message}"
    assert not gone, f"known cycles that no longer exist, remove them from KNOWN_CYCLES: {gone}"


def test_geometry_layers_have_no_cycle_even_for_types() -> None:
    graph = _graph(type_only=True)
    geometry = {m: {t for t in ts if t.startswith("proute.geometry")} for m, ts in graph.items()}
    geometry = {m: ts for m, ts in geometry.items() if m.startswith("proute.geometry")}
    components = _components(geometry)
    message = "\n".join(_describe(c, geometry, type_only=True) for c in components)
    assert not components, f"geometry import cycles (TYPE_CHECKING included):\n{message}"


def test_geometry_core_imports_nothing_above_it() -> None:
    """The frozen core sits at the bottom: only kernels and the line-of-sight module."""
    below = {
        "proute.geometry.predicates",
        "proute.geometry.polygon",
        "proute.geometry.sight",
        "proute.geometry.batch",
        "proute.geometry.fan",
        "proute.jit",
        "proute.errors",
    }
    graph = _graph(type_only=True)
    reach: set[str] = set()
    todo = ["proute.geometry.core"]
    while todo:
        for target in graph[todo.pop()]:
            if target not in reach:
                reach.add(target)
                todo.append(target)
    assert reach <= below, f"the core reaches {sorted(reach - below)}"


def test_packages_import_in_one_direction() -> None:
    """service -> optim -> proute: proute imports neither, optim does not import service."""
    forbidden = {"proute": ("optim", "service"), "optim": ("service",), "service": ()}
    bad = [
        f"{e.source} -> {e.target} (line {e.line})"
        for e in _edges()
        if e.target.split(".")[0] in forbidden[e.source.split(".")[0]]
    ]
    assert not bad, "imports against the design card's direction:\n" + "\n".join(bad)
