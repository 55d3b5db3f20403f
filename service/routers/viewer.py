"""GET / (the browser viewer) and GET /static/{path} (its files, from ``service/static``).

The viewer is plain HTML, CSS and JavaScript shipped inside the package (no CDN, no build
step), so it works offline and from an installed wheel. It talks to the API only (POST
/plan, GET /plans/{id}/svg, POST /track); nothing here is part of the API contract, so
these routes stay out of the OpenAPI schema.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import FileResponse

from service.errors import ServiceError

__all__ = ["STATIC_DIR", "router"]

#: The viewer's files (package data of ``service``).
STATIC_DIR = Path(__file__).resolve().parent.parent / "static"

_MEDIA_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".json": "application/json",
    ".svg": "image/svg+xml",
    ".png": "image/png",
}
# The viewer changes with the package: let browsers revalidate instead of caching stale JS.
_HEADERS = {"Cache-Control": "no-cache", "X-Content-Type-Options": "nosniff"}

router = APIRouter(tags=["viewer"], include_in_schema=False)


class StaticNotFound(ServiceError):
    """No viewer file at this path."""

    default_code = "not_found"
    status_code = 404


def _static_file(relative: str) -> Path:
    """The file of ``service/static`` at ``relative``, refusing anything outside it."""
    root = STATIC_DIR.resolve()
    candidate = (root / relative).resolve()
    if (
        not candidate.is_relative_to(root)
        or not candidate.is_file()
        or candidate.suffix not in _MEDIA_TYPES
    ):
        raise StaticNotFound(f"no viewer file {relative!r}", path=relative)
    return candidate


@router.get("/", summary="The browser viewer")
async def index() -> FileResponse:
    """The viewer page (``service/static/index.html``)."""
    return FileResponse(
        _static_file("index.html"), media_type=_MEDIA_TYPES[".html"], headers=_HEADERS
    )


@router.get("/static/{relative:path}", summary="A file of the viewer")
async def static(relative: str) -> FileResponse:
    """One file of ``service/static`` (HTML, JS, CSS, JSON examples)."""
    path = _static_file(relative)
    return FileResponse(path, media_type=_MEDIA_TYPES[path.suffix], headers=_HEADERS)
