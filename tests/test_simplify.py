"""Route simplification (proute.simplify, SPEC.md section 8): shortcuts, protected vertices,
the accept hook, and the simplified stage never raising v'.

Moved from tests/test_planner.py unchanged (issue 14: a test file per module).
"""

from __future__ import annotations

import numpy as np

from proute.geometry import Environment
from proute.pipeline import plan
from proute.route import Representative, Route
from proute.simplify import simplify
from tests.scenes import SCENES


def test_simplify_shortcuts_to_fixed_point_and_keeps_protected() -> None:
    env = Environment(SCENES["square"])
    verts = np.array([[0.5, 0.5], [1, 1], [1.5, 1.2], [2, 2], [3, 3]], dtype=float)
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 4]])
    route = Route(verts, edges, {0: 0, 1: 4}, (Representative(0, 3),))
    out = simplify(env, route)
    # vertex 3 is a representative: kept; 1 and 2 go
    assert out.n_vertices == 3
    assert out.length <= route.length


def test_simplify_veto_keeps_the_route_when_every_pass_is_refused() -> None:
    """The accept hook the pipeline uses when a shortcut raised v' (SPEC.md section 11)."""
    env = Environment(SCENES["square"])
    verts = np.array([[0.5, 0.5], [1, 1], [1.5, 1.2], [2, 2], [3, 3]], dtype=float)
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 4]])
    route = Route(verts, edges, {0: 0, 1: 4})
    assert simplify(env, route, accept=lambda before, after: False).n_vertices == 5
    assert simplify(env, route, accept=lambda before, after: True).n_vertices == 2


def test_simplified_stage_never_raises_v_prime_on_scenes() -> None:
    for name in ("comb", "spiral", "rooms_corridor", "two_rooms_corridor"):
        stages = {s.name: s for s in plan(SCENES[name], seed=5).stages}
        assert stages["simplified"].v_prime <= stages["pruned"].v_prime, name
