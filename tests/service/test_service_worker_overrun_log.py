"""A planning worker killed for overrunning its limit is logged (issue 17)."""

from __future__ import annotations

import asyncio
import logging
import time

import pytest

from service.errors import WorkerFailed
from service.workers import PlanningPool


def test_hung_worker_is_killed_and_logged(caplog: pytest.LogCaptureFixture) -> None:
    async def scenario() -> None:
        pool = PlanningPool(1, 0, hang_grace_s=0.5, nice=0)
        try:
            with pytest.raises(WorkerFailed) as caught:
                # time.sleep ignores the plan's own SIGALRM limit: the parent must act
                await pool.run(time.sleep, 30, hard_limit_s=0.5)
            assert caught.value.details["reason"] == "hung"
        finally:
            pool.close()

    with caplog.at_level(logging.ERROR, logger="proute.workers"):
        asyncio.run(scenario())
    (record,) = [r for r in caplog.records if "overran its hard limit" in r.getMessage()]
    assert record.limit_s == 0.5 and record.reason == "hung"
