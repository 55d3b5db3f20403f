"""The first POST /track of a stored plan, with and without its stored context (issue 15).

Issue 15 measured the first /track on a 400-vertex plan at 244 s, paid again by every
server process (221 s, 227 s): the tracking context was built from the stored document
on the first request. Now the planning worker builds it once and the store keeps its
bytes next to the document (:meth:`proute.tracking.TrackingContext.to_bytes`); a
server process loads them (:meth:`~proute.tracking.TrackingContext.from_stored`).

Per polygon (planned once with ``optim.pipeline.plan_document``, seed 1, refinement
off unless ``--refine``; documents cached in ``--cache``), in one process and one run:

- ``pairs``, ``pockets``, ``path entries`` (the sum of the pair paths' vertex counts,
  which the context's per-edge and per-vertex lists hold), r (reflex vertices);
- ``build s``: :meth:`TrackingContext.from_document` (what every first /track paid
  before), of which ``pre s`` is the costly part (:func:`proute.tracking.stored.precompute`);
- ``encode s`` and the bytes' size against the plan document's;
- ``load s``: :meth:`TrackingContext.from_stored` from those bytes;
- first /track through an in-process app (memory store, ``ContextCache``): the same
  document stored without the bytes (``before``) and with them (``after``), each the
  first request on its plan id, best of ``--repeat`` fresh apps; and the ratio.

Usage: ``.venv/bin/python bench/track_first.py [--refine] [--repeat 1] [--only NAME ...]``.
The combs are bench/http_load.py's (4 * teeth vertices); the shared polygons are skipped
when ../shared/polygons is absent.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time
from pathlib import Path
from typing import Any

SHARED = Path(__file__).resolve().parents[2] / "shared" / "polygons"
POLYGONS = (
    "comb(25)",
    "comb(50)",
    "comb(100)",
    "sbgdb_ortho/srpg_iso_aligned0000199.json",
    "sbgdb_ortho/srpg_iso_aligned0000299.json",
    "agplib_simplerand/randsimple-200-1.json",  # v' unbounded: tracking still answers
    "agplib_simplerand/randsimple-300-1.json",
)


def ring_of(name: str) -> list[list[float]] | None:
    """The polygon ``name``: ``comb(k)`` or a shared file (None when absent)."""
    if name.startswith("comb("):
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from http_load import comb

        return comb(int(name[5:-1]))
    path = SHARED / name
    return json.loads(path.read_text())["vertices"] if path.is_file() else None


def plan_of(name: str, ring: list[list[float]], refine: bool, cache: Path) -> tuple[bytes, float]:
    """The encoded plan document (cached) and the seconds planning took (0 when cached)."""
    from optim.pipeline import plan_document
    from proute.document import encode_document

    cache.mkdir(parents=True, exist_ok=True)
    slug = name.replace("/", "__").replace("(", "_").replace(")", "")
    cached = cache / f"{slug}{'-refined' if refine else ''}.json"
    if cached.is_file():
        return cached.read_bytes(), 0.0
    t0 = time.perf_counter()
    doc = plan_document(ring, seed=1, refine=refine, time_limit_s=300.0)
    seconds = time.perf_counter() - t0
    encoded = encode_document(doc)
    cached.write_bytes(encoded)
    return encoded, seconds


def timed(fn: Any, *args: Any) -> tuple[Any, float]:
    t0 = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t0


def first_track(raw: bytes, blob: bytes | None, start: list[float]) -> float:
    """Seconds of the first POST /track on a fresh in-process app holding the plan."""
    import httpx

    from service.app import create_app
    from service.planning import with_plan_id
    from service.settings import Settings

    async def scenario() -> float:
        app = create_app(Settings(store_url="memory://", workers=1))
        async with app.router.lifespan_context(app):
            app.state.store.put("p_bench", with_plan_id("p_bench", raw), blob)
            transport = httpx.ASGITransport(app=app)
            async with httpx.AsyncClient(transport=transport, base_url="http://test") as c:
                body = {"plan_id": "p_bench", "intruder": start, "state": None}
                t0 = time.perf_counter()
                response = await c.post("/track", json=body)
                seconds = time.perf_counter() - t0
                assert response.status_code == 200, response.text
                return seconds

    return asyncio.run(scenario())


def start_point(doc: dict[str, Any]) -> list[float]:
    """An intruder start inside P: the first route vertex (the route lies in P)."""
    return [float(v) for v in doc["route"]["vertices"][0]]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--refine", action="store_true", help="plan with refinement")
    parser.add_argument("--repeat", type=int, default=1, help="fresh apps per first /track")
    parser.add_argument("--only", nargs="*", help="polygons (names as in POLYGONS)")
    parser.add_argument("--cache", type=Path, default=Path("/tmp/proute-bench-track-first"))
    args = parser.parse_args()

    from proute import tracking
    from proute.tracking import TrackingContext, stored

    tracking.warm_up()
    header = (
        "| polygon | n | plan s | v' | pairs | pockets | path entries | r | build s | pre s "
        "| encode s | bytes | doc bytes | load s | first /track before s | after s | ratio |"
    )
    print(header)
    print("|" + "---|" * (header.count("|") - 1))
    for name in args.only or POLYGONS:
        ring = ring_of(name)
        if ring is None:
            print(f"| {name} | (absent) |")
            continue
        raw, plan_s = plan_of(name, ring, args.refine, args.cache)
        doc = json.loads(raw)
        original = stored.precompute
        spent: list[float] = []

        def measured(*a: Any, original: Any = original, spent: list[float] = spent) -> Any:
            out, seconds = timed(original, *a)
            spent.append(seconds)
            return out

        stored.precompute = measured
        try:
            ctx, build_s = timed(TrackingContext.from_document, doc)
        finally:
            stored.precompute = original
        blob, encode_s = timed(ctx.to_bytes)
        _, load_s = timed(TrackingContext.from_stored, doc, blob)
        start = start_point(doc)
        before = min(first_track(raw, None, start) for _ in range(args.repeat))
        after = min(first_track(raw, blob, start) for _ in range(args.repeat))
        v = doc["speeds"]["v_prime"]
        entries = sum(len(p.vertices) for p in ctx.pairs)
        planned = f"{plan_s:.1f}" if plan_s else "cached"
        speed = "inf" if v is None else f"{v:.3g}"
        print(
            f"| {name} | {len(ring)} | {planned} | {speed} "
            f"| {len(ctx.pairs)} | {len(ctx.pockets)} | {entries} | {len(ctx.env.geodesic.reflex)} "
            f"| {build_s:.2f} | {spent[0]:.2f} | {encode_s:.2f} | {len(blob)} | {len(raw)} "
            f"| {load_s:.2f} | {before:.2f} | {after:.2f} | {before / after:.0f}x |",
            flush=True,
        )


if __name__ == "__main__":
    main()
