"""Property tests from /openapi.json (schemathesis): no 5xx, responses match the schema.

Schemathesis generates bodies from the OpenAPI schema of the live server, valid and
invalid; every answer must be a non-5xx whose body conforms to the documented response
schema, status code and content type.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from svc_helpers import LiveServer

schemathesis = pytest.importorskip("schemathesis")
from schemathesis.checks import (  # noqa: E402 - after the importorskip guard
    content_type_conformance,
    not_a_server_error,
    response_schema_conformance,
    status_code_conformance,
)

CHECKS = [
    not_a_server_error,
    response_schema_conformance,
    status_code_conformance,
    content_type_conformance,
]


@pytest.mark.parametrize("path", ["/plan", "/track"])
def test_openapi_properties(live_server: LiveServer, path: str) -> None:
    schema = schemathesis.openapi.from_url(f"{live_server.base_url}/openapi.json")
    operation = schema[path]["POST"]
    statuses: list[int] = []

    # schemathesis' own pytest plugin does not support this pytest yet ('_nodeid'), so
    # the strategy is driven by hypothesis directly.
    @given(case=operation.as_strategy())
    @settings(
        max_examples=40,
        deadline=None,
        suppress_health_check=list(HealthCheck),
        derandomize=True,
        database=None,
    )
    def check(case: schemathesis.Case) -> None:
        response = case.call_and_validate(checks=CHECKS, timeout=60)
        statuses.append(response.status_code)

    check()
    assert len(statuses) >= 20
    assert all(status < 500 for status in statuses)
    print(path, sorted(set(statuses)))
