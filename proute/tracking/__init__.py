"""Tracking on a p-route: Algorithms 3 and 4 and the guard's motion (SPEC.md section 10).

A :class:`TrackingContext` holds everything a step needs, computed once per plan: the
pair paths gamma_ij (SPEC.md section 6) with their arc-length coordinates, the regions
R'_ij(p_i), R'_ij(p_j) (section 4) as ids into a table of unique pockets, the per-pocket
geodesic vectors of section 5, and which pair paths pass through every tree edge and
vertex. A step then costs one reflex-leg query from the intruder's position plus a few
batched line-of-sight tests, independent of the number of pairs. The costly part of the
context (pair paths, regions, cores, reach vectors) can be kept as bytes with the plan
(:meth:`TrackingContext.to_bytes`, :meth:`TrackingContext.from_stored`, issue 15).

The tracking *state* is a small JSON value (guard edge and parameter, the previous
intruder position, the active pair, a fingerprint of the plan, the step count), so the
HTTP service can stay stateless; :func:`track_step` validates any state it receives.

The package, by job (each module's docstring says what it holds; a module imports only
modules above it in this list, so the import graph has no cycle)::

    kernels    the compiled (numba) kernels and warm_up        (no package imports)
    pairs      pair paths gamma_ij, their regions R' and cores   (SPEC.md 4, 6, 7)
    stored     the context's costly part, computed and as bytes  (issue 15)
    distances  region distances d(x, R'_ij(p_e)), batched        (SPEC.md 5)
    context    TrackingContext, its caches, plan_fingerprint     (SPEC.md 4-7, 10)
    state      the JSON state, StepResult, the input checks      (API.md POST /track)
    paths      positions on the route and along pair paths       (decisions 1, 4, 6, 7)
    rules      Algorithm 4's rules "paper", "urgent", "margin"   (decisions 2, 3)
    start      Algorithm 3, the guard's start                    (its own decisions)
    step       Algorithm 4, one step: track_step                 (decision 6)

Names with a leading underscore are private to the package (its modules share them);
the public names are re-exported here.

Decisions where the paper (Algorithm 4) is ambiguous
----------------------------------------------------
Let rho = v'/v_I and, for an end e of a pair (i, j), d_e(x) = d(x, R'_ij(p_e)).

1. *Candidate pairs.* Every pair with L_ij > 0 and at least one non-empty region. A
   pair with one empty region (SPEC.md section 7 gives it v'_ij = 0: it adds nothing to
   v') is kept *one-ended*: only its non-empty end constrains the guard (the empty end's
   distance is ``inf``). Dropping it, as we did before, left the other vertex unwatched
   wherever gamma_ij is the only pair path of that vertex through the guard: on
   officelike_scot general_40_2 (refined plan, seed 1), the leaf edge from p(v(9, 21)) to
   p(v(9, 19)) carries only pairs of v(9, 21), so nothing pulled the guard to p(v(9, 19))
   when the intruder entered the corridor behind (9, 19). The candidates
   of a step are the pair paths through the guard's position: through the interior of its
   edge, or, when the guard is at a tree vertex (within ``eps``; e.g. a branching
   vertex), through that vertex, whichever edge the state names.
2. *Selection* (``rule``). ``"margin"`` (the default, ours, issue 13). For a route
   point x and a candidate (pair q, end e) let slack_qe(x) = rho_g d_e(x_I(t+)) -
   max(0, d_tree(x, core_e)) along gamma_q (decision 7), with rho_g = v_g / v_I (v' by
   default), and let the *margin* be
   Phi(x) = min over reflex vertices v of max over the candidate pairs q through x with
   an end e serving v of slack_qe(x)
   (+inf for an end whose region is empty: v hides nothing from gamma_q; -inf for a
   point that no pair path passes). Why Phi >= 0 means line of sight: if v hides x_I
   from x, then x is outside R(v), so outside every core of v, and x_I lies in the
   shadow A_v(x), which is inside R'_q(p_v) for *every* pair path q through x (R' is the
   union of the shadows along gamma_q, SPEC.md section 4), so every slack of v is
   -d_tree(x, core) < 0. If x lies on some pair path, every reflex vertex v with a
   representative has one through x: representatives of two vertices lie on two sides
   of x, so p_v and one of them are on different sides (not argued: a v whose only
   counterpart beyond x is its own second representative); a pair dropped because both
   its regions are empty is one along which v hides nothing. So Phi(x) >= 0 implies
   that x sees x_I. The step: among sampled route points within tree distance
   v_g dt (:data:`~.rules._MARGIN_SAMPLES` per piece, the guard's own point included), go to the
   one that sees x_I(t+) with the largest Phi, ties to the shorter move, and move only
   for a gain of more than eps. *Progress*: while the intruder stands still Phi is a
   fixed function and every move raises it by more than eps, so no position repeats (no
   two-cycle, no chattering); when it moves by v_I dt every d_e changes by at most
   v_I dt (geodesic distance is 1-Lipschitz), so Phi at the guard drops by at most
   v_g dt, and the guard's move of up to v_g dt along a slope of 1 toward the binding
   core wins that back: a single pair's interval of positions
   [L - rho d_j, rho d_i] (non-empty since L_ij <= rho D_ij <= rho (d_i + d_j)) moves
   by at most v' dt per step, which is the paper's argument and the reason v' suffices.
   The guard loses only where constraints of different pairs pull apart, which is what
   a bound over pairs cannot see; bench/track.py --adversary measures it.
   The older rules stay selectable. ``"urgent"``: the (pair, end) with the least slack,
   the guard walking to that end's target. It chattered (issue 13): its target is the
   boundary of one constraint's ball, so the guard overshoots the balance point of two
   opposing constraints by a whole step and the least-slack pair flips every step; and it
   follows one constraint while ignoring every other, so the guard sat at slack 0 of one
   ball while another pair's slack ran from +7 to -4 (the adversary's 45-vertex radial
   polygon, steps 40-150, before LOS was lost for good at step 158, at v', 2 v' and
   10 v' alike, as its target does not depend on v_g). ``"paper"``: an end e is
   approached when d_e(x_I(t)) - d_e(x_I(t+)) > eps; the active (pair, end) is the one
   with the largest decrease ("fastest approach"); ties go to the smaller d_e(x_I(t+)),
   then to the lower (pair index, end). With the paper's rule the target jumps when the
   active pair switches, the guard lags behind it, and once the intruder is inside
   R'_ij(p_i) (d = 0, no longer "approaching") a faster approach to another region
   takes over, so the guard never goes to p_i; on the comb scene (seed 1, random
   waypoints, seed 3) LOS is lost at v_g = v' at step 93 at the reflex vertex (3, 2).
   *Recovery* (``"margin"``): when no point in reach sees x_I(t+) (a start outside the
   guarantee, v_g below v', noisy positions) the guard walks along the tree toward the
   nearest route point that sees it and the step says ``recovering``; a guard off every
   pair path (a pair-free leaf edge: issue 13's frozen guard) walks toward the nearest
   vertex of a pair path.
3. *No approached region* (``"paper"`` only). The previous active (pair, end) is kept
   if its path still passes through the guard (the guard keeps converging to its
   target, which moves with the intruder); otherwise the guard holds its position (every constraint
   d_tree(x_g, p_e) <= rho d_e that held still holds, as no distance decreased).
4. *Target beyond the path's end.* The target is at tree distance a_e + rho d_e(x_I(t+))
   from p_e (decision 7), clamped to the far end's core: at most L_ij - a_f (a_f of the
   other end f) from p_e, or a_e when the two cores overlap.
5. *v' unbounded* (rho = inf): the formula is kept, with inf * 0 = 0: the target is p_e
   while the intruder is inside R'_ij(p_e), else the far end; the default guard speed
   is unbounded too (the guard jumps to the target). *v' = 0* (or, more generally, no
   candidate pair): the guard never moves, so Algorithm 3's start is its position for
   ever. The paper's constraints are vacuous then, but a route point that sees x_I(0)
   need not see the rest of P (SPEC.md section 7 gives v'_ij = 0 to a pair with one
   empty region, while the other end's region is not empty), so the start is a route
   point in the kernel of P when the route meets it (it sees all of P), else the sampled
   route point that sees x_I(0) and the largest area of P (:func:`~.start._still_start`). With
   the nearest visible route point instead, a greedy intruder broke LOS at v_g = v' = 0
   on cgshop2025 simple-polygon_10_297edd18 (refined plan, seed 1, step 641) although
   the route meets the kernel.
6. *Motion.* The guard moves along gamma_ij (a tree path through its position) toward
   the target by at most v_g dt of tree distance; ``reached`` means it is within
   ``eps`` of the target after the move. A move that would pass a tree vertex stops
   there, and the selection is made again at the vertex (its candidates: every pair path
   through it) with the rest of the budget, at most ``_MAX_HOPS`` times per step. Without
   this the guard passed p(v(12, 12)) on sbgdb_ortho srpg_iso_aligned0000041 (refined
   plan, seed 1, random waypoints seed 1, step 875) onto an edge whose pairs require it to
   stay at p(v(12, 12)) (the intruder was on the wall y = 12, in their region): the
   step's candidates came from the edge it started on, which those pairs do not use.
7. *Cores.* For an end e of gamma_ij, the core is the piece of gamma_ij from p_e that
   stays in R(v(e)) (grown by eps), of length a_e: from any point of it v(e) casts no
   shadow (SPEC.md section 4, closed wedge), so the guard serves v(e) there as well as
   at p_e. Algorithm 4 measures the guard's distance to the core instead of to p_e (so
   d_tree(x_g, core_e) <= rho d_e is the constraint, and the target is rho d_e beyond
   the core). The paper's argument is unchanged (a path shortened at both ends by the
   cores needs at most v'_ij), and the guard no longer walks past a representative of
   another vertex that sits on the core: in officelike general_40_2 the whole leaf edge
   below (9, 19) is in R(v(9, 21)), so no target lies inside that edge: the guard stays
   at its top (p(v(9, 19)), or beyond on the edge across the corridor), which sees the
   corridor behind (9, 19) and the room behind (9, 21), instead of walking down to
   p(v(9, 21)) (random waypoints seed 1: LOS lost at step 969 before, at (9, 18.796)).
   Algorithm 3 keeps the balls around p_e (stricter, so its guarantee still holds).

Known limitations
-----------------
- The regions R' and the cores are exact only up to eps, and a guard on the boundary of
  R(v) (on the line of a wall through v) sees an intruder on that wall only along the
  boundary: LOS there holds within the eps of :meth:`TrackingContext.sees`. Growing R(v)
  by 10 eps instead of eps for the cores let greedy intruders on walls break LOS at
  v_g = v' on both polygons above (e.g. officelike general_40_2, greedy seed 1: LOS
  fraction 0.03), so the tolerance is load-bearing.
- Nothing here proves the paper's claim for the discrete steps of the simulator; the
  v_g = v' losses of bench/track.py analysed so far (the two above) were ours
  (decisions 1, 6, 7), not counterexamples to the bound.

Algorithm 3's decisions (the start rules ``"strict"`` and ``"margin"``) are in
:mod:`proute.tracking.start`.
"""

from __future__ import annotations

from proute.tracking.context import TrackingContext, plan_fingerprint
from proute.tracking.kernels import warm_up
from proute.tracking.pairs import PairPath
from proute.tracking.start import START_RULES, start_tracking
from proute.tracking.state import STATE_VERSION, StepResult
from proute.tracking.step import DEFAULT_RULE, RULES, track_step

__all__ = [
    "DEFAULT_RULE",
    "RULES",
    "START_RULES",
    "STATE_VERSION",
    "PairPath",
    "StepResult",
    "TrackingContext",
    "plan_fingerprint",
    "start_tracking",
    "track_step",
    "warm_up",
]
