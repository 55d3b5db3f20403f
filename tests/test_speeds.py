"""Speeds of a route (proute.speeds, SPEC.md section 7): v' of one representative, the pair
table, scaling with the intruder's speed.

Moved from tests/test_planner.py unchanged (issue 14: a test file per module).
"""

from __future__ import annotations

import math

from proute.pipeline import plan
from proute.speeds import compute_speeds
from tests.scenes import SCENES


def test_l_shape_speed_is_zero_with_one_representative() -> None:
    # one reflex vertex: one representative, no pair, v' = 0 (SPEC.md section 7)
    p = plan(SCENES["l_shape"], seed=0)
    assert len(p.route.representatives) == 1
    assert p.v_prime == 0.0 and p.speeds.pairs == ()


def test_comb_pair_table_is_complete_and_consistent() -> None:
    p = plan(SCENES["comb"], seed=0)
    k = len(p.route.representatives)
    assert len(p.speeds.pairs) == k * (k - 1) // 2
    for row in p.speeds.pairs:
        assert row.length >= 0
        if row.distance is not None and row.distance > 0:
            assert math.isclose(row.speed, p.intruder_speed * row.length / row.distance)
    assert p.v_prime == max(r.speed for r in p.speeds.pairs)


def test_speeds_scale_with_intruder_speed() -> None:
    p = plan(SCENES["comb"], seed=0)
    faster = compute_speeds(p.env, p.route, intruder_speed=2.0)
    assert math.isclose(faster.v_prime, 2.0 * p.v_prime)
    assert math.isclose(faster.rho, p.speeds.rho)
