"""proute.jit.njit: cached compilation when it can, uncached when no cache is writable."""

from __future__ import annotations

from typing import Any

import numba

from proute import jit


def test_njit_compiles_without_a_disk_cache_when_none_is_writable(monkeypatch) -> None:
    real = numba.njit
    calls: list[dict[str, Any]] = []

    def njit(**options: Any) -> Any:
        calls.append(options)
        if options.get("cache"):
            raise RuntimeError("cannot cache function 'f': no locator available for file")
        return real(**options)

    monkeypatch.setattr(jit, "_compile", njit)

    def f(x: float) -> float:
        return 2.0 * x

    compiled = jit.njit(f)
    assert compiled(1.5) == 3.0
    options = {"nogil": True, "error_model": "numpy"}
    assert calls == [{"cache": True, **options}, options]


def test_division_by_zero_is_ieee_as_in_numpy() -> None:
    def ratio(a: float, b: float) -> float:
        return a / b

    compiled = jit.njit(ratio)
    assert compiled(1.0, 0.0) == float("inf")
    assert compiled(0.0, 0.0) != compiled(0.0, 0.0)  # nan


def test_njit_caches_when_it_can() -> None:
    def g(x: float) -> float:
        return x + 1.0

    compiled = jit.njit(g)
    assert compiled(1.0) == 2.0
    assert compiled._cache.__class__.__name__ != "NullCache"
