"""Issue 13's reproducer through HTTP: POST /track on the adversary's stored plan.

The plan document of ``tests/data/tracking_chatter.json`` is put into the store as POST
/plan stored it (the planner may have changed since), then the 401 recorded intruder
points are sent in order with each answer's state, at v' (the recording's guard speed).
"""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import httpx

from proute.document import encode_document
from service.app import create_app
from service.settings import Settings

REPRO = Path(__file__).parents[1] / "data" / "tracking_chatter.json"


def test_reproducer_keeps_line_of_sight_over_http() -> None:
    data = json.loads(REPRO.read_text())
    doc = data["plan"]

    async def scenario() -> list[dict]:
        app = create_app(Settings(store_url="memory://", workers=1))
        async with app.router.lifespan_context(app):
            app.state.store.put(doc["plan_id"], encode_document(doc))
            transport = httpx.ASGITransport(app=app)
            answers: list[dict] = []
            async with httpx.AsyncClient(transport=transport, base_url="http://test") as c:
                state = None
                for x in data["intruder"]:
                    body = {
                        "plan_id": doc["plan_id"],
                        "intruder": x,
                        "dt": data["dt"],
                        "state": state,
                        "guard_speed": data["guard_speed"],
                    }
                    r = await c.post("/track", json=body)
                    assert r.status_code == 200, r.text
                    answers.append(r.json())
                    state = answers[-1]["state"]
            return answers

    answers = asyncio.run(scenario())
    assert len(answers) == 401
    assert all(a["visible"] for a in answers)
    assert answers[0]["start_rule"] in ("strict", "margin")
    assert not any(a["recovering"] for a in answers)
