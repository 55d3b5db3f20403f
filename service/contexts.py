"""Per-plan tracking precomputation, cached in memory (bounded LRU), rebuilt on a miss.

/track must never wait behind planning: the context is built in a thread (not in the
event loop, not in the planning pool) from the stored document, and concurrent misses on
the same plan share one build. A plan stored with its tracking context (issue 15: the
planning worker computes it, :func:`service.planning.run_plan_job`) is loaded from those
bytes instead (:meth:`proute.tracking.TrackingContext.from_stored`), without computing
the pair paths, regions and reach vectors again.

The cache is bounded by entries (``PROUTE_TRACK_CACHE_SIZE``) and by bytes
(``PROUTE_TRACK_CACHE_BYTES``, issue 17): one 400-vertex comb's context held hundreds of
megabytes, so a count alone did not bound memory. Each entry's size is measured once, in
a thread, by :func:`approx_bytes` (within 10 % of tracemalloc on a 100-vertex
comb: 4.3 MB estimated, 4.7 MB traced; 0.37 s at load 12 on 2 cores): a document at
once, a tracking context after the /track that needed it has been answered (issue 15:
3-5 s for a 400-vertex comb's 120 MB, longer than loading it). The newest entry is
always kept, even when it alone is over the limit.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import logging
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

from starlette.concurrency import run_in_threadpool

from service.errors import PlanNotFound
from service.store import PlanStore

logger = logging.getLogger("proute.track")

__all__ = ["CachedPlan", "ContextCache", "approx_bytes", "build_game_grid"]

#: Objects :func:`approx_bytes` visits at most (its loop's bound).
MAX_SIZED_OBJECTS = 5_000_000


def approx_bytes(root: Any, *, max_objects: int = MAX_SIZED_OBJECTS) -> int:
    """Memory held by ``root`` and everything it references, shared objects counted once.

    ``sys.getsizeof`` of each object reached through containers, ``__dict__`` and
    ``__slots__``, plus ``nbytes`` of numpy arrays that own their data (a view counts its
    base once). Modules, classes and functions are not followed (they are shared by
    every plan). Floats inside containers of scalars count per reference
    (:func:`_scalars_bytes`). Stops after ``max_objects`` objects (then an
    underestimate).
    """
    import sys
    import types

    import numpy as np

    seen: set[int] = set()
    stack = [root]
    total = 0
    skip = (type, types.ModuleType, types.FunctionType, types.BuiltinFunctionType)
    while stack and len(seen) < max_objects:
        obj = stack.pop()
        if id(obj) in seen or isinstance(obj, skip):
            continue
        seen.add(id(obj))
        if isinstance(obj, np.ndarray):
            base = obj
            while isinstance(base.base, np.ndarray):
                base = base.base
            if base is obj:
                total += sys.getsizeof(obj) if obj.flags.owndata else obj.nbytes
            else:
                stack.append(base)
                total += 112  # the view's header
            if obj.dtype == object:
                stack.extend(obj.ravel().tolist())
            continue
        total += sys.getsizeof(obj)
        if isinstance(obj, dict):
            if _all_scalars(obj.keys()) and _all_scalars(obj.values()):
                total += _scalars_bytes(itertools.chain(obj.keys(), obj.values()), seen)
                continue
            stack.extend(obj.keys())
            stack.extend(obj.values())
        elif isinstance(obj, (list, tuple, set, frozenset)):
            if _all_scalars(obj):
                total += _scalars_bytes(obj, seen)
                continue
            stack.extend(obj)
        else:
            attrs = getattr(obj, "__dict__", None)
            if attrs is not None:
                stack.append(attrs)
            for name in getattr(type(obj), "__slots__", ()):
                value = getattr(obj, name, None)
                if value is not None:
                    stack.append(value)
    return total


#: Types whose objects reference nothing :func:`approx_bytes` follows.
_SCALARS = frozenset({int, float, bool, complex, str, bytes, type(None)})


#: ``sys.getsizeof`` of every float.
_FLOAT_BYTES = 24


def _all_scalars(values: Any) -> bool:
    """Whether every value is of a :data:`_SCALARS` type (an empty container: yes)."""
    return set(map(type, values)) <= _SCALARS


def _scalars_bytes(values: Any, seen: set[int]) -> int:
    """What :func:`approx_bytes`'s loop counts for these values, in bulk.

    They reference nothing it follows. Floats are counted per reference (24 bytes
    each, an overestimate where a float is shared), the other values once each by id
    (added to ``seen``). Why: a 400-vertex comb's tracking context holds a million
    floats in tuples and millions of references to ints (issue 15): measuring it one
    object at a time took 11 s of the plan's first /track, keeping every float's id
    in ``seen`` 4 s of that.
    """
    import sys

    values = list(values)
    others = [v for v in values if type(v) is not float]
    fresh = dict(zip(map(id, others), others, strict=True))
    new = fresh.keys() - seen
    seen.update(new)
    floats = len(values) - len(others)
    return floats * _FLOAT_BYTES + sum(map(sys.getsizeof, map(fresh.__getitem__, new)))


@dataclass(frozen=True)
class CachedPlan:
    """A stored plan as /track needs it.

    Attributes
    ----------
    document
        The plan document.
    context
        ``proute.tracking.TrackingContext`` built from it (None until first needed).
    """

    document: dict[str, Any]
    context: Any = None


class ContextCache:
    """LRU of :class:`CachedPlan` by plan id.

    Parameters
    ----------
    store
        Where documents are read on a miss.
    size
        Plans kept.
    max_bytes
        Memory the kept plans may hold (:func:`approx_bytes`); None: no byte limit.
    """

    def __init__(self, store: PlanStore, size: int, max_bytes: int | None = None) -> None:
        self.store = store
        self.size = size
        self.max_bytes = max_bytes
        self._entries: OrderedDict[str, CachedPlan] = OrderedDict()
        self._bytes: dict[str, int] = {}
        self._building: dict[tuple[str, bool], asyncio.Future[CachedPlan]] = {}
        self._measuring: set[asyncio.Future[None]] = set()
        # issue 8: game grids per plan, game policies per (plan, guard_speed, dt)
        self._game: OrderedDict[tuple[Any, ...], Any] = OrderedDict()
        self._game_building: dict[tuple[Any, ...], asyncio.Future[Any]] = {}

    @property
    def bytes_held(self) -> int:
        """Measured bytes of the kept entries."""
        return sum(self._bytes.values())

    def _remember(self, plan_id: str, entry: CachedPlan, nbytes: int = 0) -> None:
        self._entries[plan_id] = entry
        self._entries.move_to_end(plan_id)
        self._bytes[plan_id] = nbytes
        self._evict()

    def _evict(self) -> None:
        while len(self._entries) > 1 and (
            len(self._entries) > self.size
            or (self.max_bytes is not None and self.bytes_held > self.max_bytes)
        ):
            evicted, _ = self._entries.popitem(last=False)
            self._bytes.pop(evicted, None)

    def _build_sized(
        self, plan_id: str, entry: CachedPlan | None, with_context: bool
    ) -> tuple[CachedPlan, int]:
        built = self._build(plan_id, entry, with_context)
        if self.max_bytes is None:
            return built, 0
        if with_context:  # measured after the answer (_measure)
            return built, self._bytes.get(plan_id, 0)
        return built, approx_bytes(built)

    async def _measure(self, plan_id: str, entry: CachedPlan) -> None:
        """Measure a context entry in a thread, then evict by bytes if need be.

        After the first /track's answer, not before it (issue 15): measuring a
        400-vertex comb's context (~120 MB of Python objects) takes seconds, while
        loading it from its stored bytes takes about one. Until then the entry counts
        with its document's size.
        """
        nbytes = await run_in_threadpool(approx_bytes, entry)
        if self._entries.get(plan_id) is entry:
            self._bytes[plan_id] = nbytes
            self._evict()

    async def measured(self) -> None:
        """Wait for the pending measurements of :meth:`_measure` (tests, shutdown)."""
        while self._measuring:
            await asyncio.wait(set(self._measuring))

    def forget(self, plan_id: str) -> None:
        """Drop a deleted plan (this replica only: others keep theirs until evicted)."""
        self._entries.pop(plan_id, None)
        for key in [k for k in self._game if len(k) > 1 and k[1] == plan_id]:
            self._game.pop(key, None)

    def _build(self, plan_id: str, entry: CachedPlan | None, with_context: bool) -> CachedPlan:
        if entry is None:
            raw = self.store.get(plan_id)
            if raw is None:
                raise PlanNotFound(f"no plan with id {plan_id!r}", plan_id=plan_id)
            entry = CachedPlan(json.loads(raw))
        if with_context and entry.context is None:
            entry = CachedPlan(entry.document, self._context(plan_id, entry.document))
        return entry

    def _context(self, plan_id: str, document: dict[str, Any]) -> Any:
        """The plan's tracking context: from the bytes stored with it, else built (issue 15).

        Stored bytes that do not fit the document (another format, corrupted) are
        logged and the context is built, as for a plan stored without them.
        """
        from proute.errors import InvalidState
        from proute.tracking import TrackingContext

        blob = self.store.get_context(plan_id)
        if blob is not None:
            try:
                return TrackingContext.from_stored(document, blob)
            except InvalidState as exc:
                logger.warning(
                    "plan %s: stored tracking context not used (%s); building it",
                    plan_id,
                    exc.message,
                )
        return TrackingContext.from_document(document)

    async def get(self, plan_id: str, *, with_context: bool) -> CachedPlan:
        """The cached plan, reading (and building the tracking context) on a miss.

        Raises
        ------
        PlanNotFound
            No such plan.
        InvalidState
            ``with_context`` and a malformed stored document.
        """
        entry = self._entries.get(plan_id)
        if entry is not None and (entry.context is not None or not with_context):
            self._entries.move_to_end(plan_id)
            return entry
        key = (plan_id, with_context)
        pending = self._building.get(key)
        if pending is not None:
            return await asyncio.shield(pending)
        future: asyncio.Future[CachedPlan] = asyncio.get_running_loop().create_future()
        self._building[key] = future
        try:
            built, nbytes = await run_in_threadpool(self._build_sized, plan_id, entry, with_context)
        except BaseException as exc:
            future.set_exception(exc)
            future.exception()  # retrieved: no "never retrieved" warning without waiters
            raise
        else:
            future.set_result(built)
            self._remember(plan_id, built, nbytes)
            if with_context and self.max_bytes is not None:
                task = asyncio.ensure_future(self._measure(plan_id, built))
                self._measuring.add(task)
                task.add_done_callback(self._measuring.discard)
            return built
        finally:
            del self._building[key]


def build_game_grid(document: dict[str, Any]) -> Any:
    """The pursuit game's grid of a stored plan (issue 8), as ``speeds.game`` was computed.

    Uses the document's polygon, route, ``intruder_speed`` (default 1.0) and
    ``speeds.game.grid`` (the grid's options, :func:`proute.game.grid.grid_options`), read
    by :func:`proute.document.read_plan`; a document from before ``speeds.game.grid`` gives
    only ``speeds.game.resolution``, and its grid was then issue 8's uniform one.

    Raises
    ------
    InvalidState
        A malformed document.
    """
    from proute.document import read_plan
    from proute.errors import InvalidState
    from proute.game import build_grid
    from proute.game.grid import UNIFORM_GRID, grid_options

    plan = read_plan(document)
    if plan.game_resolution is None:
        raise InvalidState("malformed plan document: no speeds.game (planned without the game)")
    described = (document["speeds"]["game"] or {}).get("grid")
    if described is None:
        # planned before speeds.game.grid existed (issue 19): the grid was issue 8's
        # uniform one at the document's resolution, whatever the defaults are now
        described = {"resolution": plan.game_resolution, **UNIFORM_GRID}
    # issue 19: the grid the speeds were solved on, as the document describes it
    return build_grid(
        plan.env, plan.route, intruder_speed=plan.intruder_speed, **grid_options(described)
    )


async def _game_get(cache: ContextCache, key: tuple[Any, ...], build: Any) -> Any:
    """LRU lookup in the game cache; concurrent misses on one key share one build."""
    hit = cache._game.get(key)
    if hit is not None:
        cache._game.move_to_end(key)
        return hit
    pending = cache._game_building.get(key)
    if pending is not None:
        return await asyncio.shield(pending)
    future: asyncio.Future[Any] = asyncio.get_running_loop().create_future()
    cache._game_building[key] = future
    try:
        built = await run_in_threadpool(build)
    except BaseException as exc:
        future.set_exception(exc)
        future.exception()
        raise
    else:
        future.set_result(built)
        cache._game[key] = built
        cache._game.move_to_end(key)
        while len(cache._game) > 2 * cache.size:
            cache._game.popitem(last=False)
        return built
    finally:
        del cache._game_building[key]


async def game_policy(
    cache: ContextCache, plan_id: str, document: dict[str, Any], guard_speed: float, dt: float
) -> Any:
    """The cached :class:`proute.game.GamePolicy` of a plan for (guard_speed, dt).

    The grid is built once per plan and the policy (its fixed point) once per
    ``(plan_id, guard_speed, dt)``, in a thread (never in the event loop).
    """
    from proute.game import GamePolicy

    grid = await _game_get(cache, ("grid", plan_id), lambda: build_game_grid(document))
    return await _game_get(
        cache,
        ("policy", plan_id, float(guard_speed), float(dt)),
        lambda: GamePolicy(grid, float(guard_speed), dt=float(dt)),
    )
