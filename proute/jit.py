"""numba compilation for the few hot loops of proute (issue 6), cached on disk when it can be.

``numba.njit(cache=True)`` keeps compiled code next to the source (``__pycache__``) or in
numba's user-wide cache directory (``NUMBA_CACHE_DIR`` when set), and *raises* at
decoration, that is at import, when neither is writable (a read-only install under a
user without a home: the Docker image's runtime user, for one). :func:`njit` then
compiles without a disk cache instead: the same machine code, ~1.3 s more at the first
call of each process (the service pays it at start-up, :func:`proute.tracking.warm_up`).

``error_model="numpy"``: a float division by zero gives inf or nan as in numpy (numba's
default raises ``ZeroDivisionError``), so a kernel and the numpy form it replaces agree on
degenerate input too.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import numba

__all__ = ["njit"]

F = TypeVar("F", bound=Callable[..., Any])

#: The compiler (a module attribute, so a test can stand in for it) and its options.
_compile = numba.njit
_OPTIONS: dict[str, Any] = {"nogil": True, "error_model": "numpy"}


def njit(function: F) -> F:
    """``numba.njit(nogil=True, error_model="numpy")``, cached where a directory is writable."""
    try:
        return _compile(cache=True, **_OPTIONS)(function)  # type: ignore[no-any-return]
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return _compile(**_OPTIONS)(function)  # type: ignore[no-any-return]
