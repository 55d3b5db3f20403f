"""The whole pipeline's one home (optim/pipeline.py) and the refiner's typed report."""

from __future__ import annotations

import json
import math
from typing import Any

import pytest

from optim.pipeline import ProgressReport, plan_document
from optim.refine import RefineReport, StopReason, refine
from proute.errors import OutsidePolygon
from proute.pipeline import plan
from service.planning import pipeline_options
from service.planning import plan_document as service_plan_document
from service.schemas import PlanRequest
from tests.plan_checks import untimed
from tests.scenes import SCENES


def test_the_service_adapter_runs_the_same_composition() -> None:
    body = {
        "polygon": SCENES["l_shape"],
        "seed": 3,
        "refine": {"enabled": False},
        "intruder_start": [0.5, 0.5],
    }
    options = pipeline_options(PlanRequest.model_validate(body))
    assert "time_limit_s" not in options["rrt"]  # the pipeline gives the RRT its share
    direct = plan_document(**options)
    served = service_plan_document(body)
    assert untimed(direct) == untimed(served)
    assert direct["guard_start"] is not None
    assert direct["summary"]["feasible"] is True
    assert all("route" not in s for s in direct["stages"])  # trees only on request


def test_plan_document_refuses_an_intruder_outside() -> None:
    with pytest.raises(OutsidePolygon):
        plan_document(SCENES["l_shape"], seed=1, refine=False, intruder_start=[3.0, 3.0])


def test_progress_without_refinement_ends_before_done() -> None:
    reports: list[dict[str, Any]] = []
    sink = ProgressReport(reports.append, refine=False, game=False)
    plan(SCENES["l_shape"], seed=1, progress=sink.on_stage)
    assert [r["stage"] for r in reports] == ["simplified", "simplified", "finish"]
    assert [r["progress"] for r in reports] == [0.6, 0.75, 0.9]


def test_refine_report_is_typed_and_its_dict_is_the_document_section() -> None:
    before = plan(SCENES["comb"], seed=1)
    after = refine(before, max_iterations=3)
    section = after.extras["refinement"]
    assert after.to_dict()["refinement"] is section
    json.dumps(section, allow_nan=False)
    assert StopReason(section["stop_reason"]) in StopReason
    assert section["converged"] == StopReason(section["stop_reason"]).converged
    assert section["seed"] == before.seed  # the refined plan's (refine draws nothing)
    assert list(section)[:4] == list(RefineReport.__dataclass_fields__)[:4]
    assert section["outer_iterations"] == len(section["inner_solves"]) <= 3
    assert {"tried", "accepted"} <= set(section["collapse"])
    assert set(section["seconds"]) == {"geometry", "solver", "total"}
    assert all(math.isfinite(r) for r in section["trust_radius_history"])
