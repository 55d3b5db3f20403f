"""Every field of the OpenAPI schema carries a description (issue 17)."""

from __future__ import annotations

from service.app import create_app
from service.settings import Settings

#: FastAPI's own validation-error models (not ours; we answer with ErrorResponse).
FOREIGN = {"HTTPValidationError", "ValidationError"}


def test_every_schema_field_is_described() -> None:
    schema = create_app(Settings(store_url="memory://")).openapi()
    missing = [
        f"{name}.{field}"
        for name, model in schema["components"]["schemas"].items()
        if name not in FOREIGN
        for field, prop in (model.get("properties") or {}).items()
        if not prop.get("description")
    ]
    assert missing == []
    assert len(schema["components"]["schemas"]) >= 15  # the walk saw the models
