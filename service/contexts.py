"""Per-plan tracking precomputation, cached in memory (bounded LRU), rebuilt on a miss.

/track must never wait behind planning: the context is built in a thread (not in the
event loop, not in the planning pool) from the stored document, and concurrent misses on
the same plan share one build.
"""

from __future__ import annotations

import asyncio
import json
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

from starlette.concurrency import run_in_threadpool

from service.errors import PlanNotFound
from service.store import PlanStore

__all__ = ["CachedPlan", "ContextCache"]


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
    """

    def __init__(self, store: PlanStore, size: int) -> None:
        self.store = store
        self.size = size
        self._entries: OrderedDict[str, CachedPlan] = OrderedDict()
        self._building: dict[tuple[str, bool], asyncio.Future[CachedPlan]] = {}

    def _remember(self, plan_id: str, entry: CachedPlan) -> None:
        self._entries[plan_id] = entry
        self._entries.move_to_end(plan_id)
        while len(self._entries) > self.size:
            self._entries.popitem(last=False)

    def _build(self, plan_id: str, entry: CachedPlan | None, with_context: bool) -> CachedPlan:
        if entry is None:
            raw = self.store.get(plan_id)
            if raw is None:
                raise PlanNotFound(f"no plan with id {plan_id!r}", plan_id=plan_id)
            entry = CachedPlan(json.loads(raw))
        if with_context and entry.context is None:
            from proute.tracking import TrackingContext

            entry = CachedPlan(entry.document, TrackingContext.from_document(entry.document))
        return entry

    async def get(self, plan_id: str, *, with_context: bool) -> CachedPlan:
        """The cached plan, reading (and building the tracking context) on a miss.

        Raises
        ------
        PlanNotFound
            No such plan.
        ImportError
            ``with_context`` while ``proute.tracking`` has not landed.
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
            built = await run_in_threadpool(self._build, plan_id, entry, with_context)
        except BaseException as exc:
            future.set_exception(exc)
            future.exception()  # retrieved: no "never retrieved" warning without waiters
            raise
        else:
            future.set_result(built)
            self._remember(plan_id, built)
            return built
        finally:
            del self._building[key]
