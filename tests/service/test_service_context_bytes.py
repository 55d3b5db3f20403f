"""The tracking-context cache is bounded by bytes as well as entries (issue 17)."""

from __future__ import annotations

import asyncio
import json
import sys

import numpy as np

from service.contexts import ContextCache, approx_bytes
from service.stores import open_store


def test_approx_bytes_counts_arrays_and_shared_objects_once() -> None:
    big = np.zeros(1_000_000)  # 8 MB
    assert 8_000_000 <= approx_bytes(big) < 8_001_000
    shared = {"a": big, "b": big, "view": big[10:20]}
    assert approx_bytes(shared) < approx_bytes(big) + 2_000  # the view and big once
    nested = [[float(k)] for k in range(1000)]
    expected = sys.getsizeof(nested) + sum(sys.getsizeof(x) + sys.getsizeof(x[0]) for x in nested)
    assert approx_bytes(nested) == expected


def test_approx_bytes_is_bounded() -> None:
    chain: list[object] = []
    for _ in range(10_000):
        chain = [chain]
    assert approx_bytes(chain, max_objects=100) <= 100 * sys.getsizeof([[]])


def _document(k: int) -> bytes:
    # ~1 MB of distinct floats per document
    return json.dumps({"polygon": [[float(k), float(i)] for i in range(12_000)]}).encode()


def test_cache_evicts_by_bytes_and_keeps_the_newest() -> None:
    store = open_store("memory://")
    for k in range(5):
        store.put(f"p_{k}", _document(k))
    one = approx_bytes(json.loads(_document(0)))
    cache = ContextCache(store, size=100, max_bytes=int(2.5 * one))

    async def scenario() -> None:
        for k in range(5):
            await cache.get(f"p_{k}", with_context=False)
        assert list(cache._entries) == ["p_3", "p_4"]  # two fit, the oldest went first
        assert cache.bytes_held <= cache.max_bytes
        await cache.get("p_3", with_context=False)  # a hit makes p_3 the newest
        await cache.get("p_0", with_context=False)
        assert list(cache._entries) == ["p_3", "p_0"]
        tiny = ContextCache(store, size=100, max_bytes=one // 10)
        await tiny.get("p_1", with_context=False)
        assert list(tiny._entries) == ["p_1"]  # alone over the limit, still kept

    asyncio.run(scenario())
    store.close()


def test_contexts_are_measured_after_the_answer_then_evicted() -> None:
    from proute.document import encode_document, finite
    from proute.pipeline import plan
    from tests.scenes import SCENES

    store = open_store("memory://")
    for name in ("comb", "spiral"):
        store.put(name, encode_document(finite(plan(SCENES[name], seed=1).to_dict())))
    cache = ContextCache(store, size=100, max_bytes=2**40)

    async def scenario() -> None:
        comb = await cache.get("comb", with_context=True)
        assert comb.context is not None  # answered before its measurement
        await cache.measured()
        assert cache._bytes["comb"] == approx_bytes(comb)
        cache.max_bytes = cache._bytes["comb"] + 1  # room for the comb alone
        await cache.get("spiral", with_context=True)
        assert list(cache._entries) == ["comb", "spiral"]  # spiral not measured yet
        await cache.measured()
        assert cache._bytes["spiral"] > 0
        assert list(cache._entries) == ["spiral"]  # measured: the oldest went

    asyncio.run(scenario())
    store.close()
