"""Line layouts over HTTP: ``line.spans`` (spans that differ) and ``line.stitch_wire``; 422s name
the field, and non-uniform and stitched lines are accepted and run."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from models.line import Span, StitchWire
from service.app import create_app
from service.convert import assessment_from_request, line_from_spec
from service.schemas import AssessmentRequest, LineSpec
from service.settings import Settings
from tests.test_service_simulations import run_here

SPANS: list[dict[str, Any]] = [
    {"length_m": 45.0, "dropper_positions_m": [4.0, 11.0, 18.0, 27.0, 34.0, 41.0]},
    {"length_m": 60.0, "dropper_positions_m": [4.5 + 6.375 * i for i in range(9)], "contact_wire_presag_m": 0.03},
    {
        "length_m": 63.5,
        "dropper_positions_m": [5.0, 12.0, 19.0, 31.75, 44.5, 51.5, 58.5],
        "contact_wire_presag_m": 0.055,
    },
    {"length_m": 54.0, "dropper_positions_m": [4.5, 11.5, 18.5, 27.0, 35.5, 42.5, 49.5]},
]
REGULAR = [9.5, 16.25, 23.0, 30.0, 37.0, 43.75, 50.5]
STITCH: dict[str, Any] = {"length_m": 18.0, "tension_n": 3500.0, "dropper_positions_m": [-4.5, 4.5]}
COARSE = {"time_step_s": 0.002, "element_length_m": 1.0}


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    with TestClient(create_app(Settings(data_dir=tmp_path, max_queue=10), start_runner=False)) as c:
        yield c


def test_spans_and_a_stitch_wire_become_the_models_line() -> None:
    line = line_from_spec(LineSpec.model_validate({"spans": SPANS}))
    assert line.n_spans == 4 and line.spans is not None
    assert line.spans[2] == Span(63.5, (5.0, 12.0, 19.0, 31.75, 44.5, 51.5, 58.5), 0.055)
    assert line.droppers_per_span == (6, 9, 7, 7)
    stitched = line_from_spec(LineSpec.model_validate({"dropper_positions_m": REGULAR, "stitch_wire": STITCH}))
    assert stitched.stitch_wire == StitchWire(18.0, 3500.0, 0.31, (-4.5, 4.5))
    assert stitched.droppers_per_span == (9,) * 10 and stitched.spans is None
    # a full line (no preset) with spans needs no uniform fields
    full = {
        "preset": None,
        "spans": SPANS,
        "system_height_m": 1.2,
        "messenger": {"tension_n": 16000, "mass_per_length_kg_m": 1.07, "bending_stiffness_nm2": 131.7},
        "contact": {"tension_n": 20000, "mass_per_length_kg_m": 1.35, "bending_stiffness_nm2": 195.0},
    }
    assert line_from_spec(LineSpec.model_validate(full)).length_m == 222.5


BAD = [
    ({"spans": SPANS, "n_spans": 4}, ["line", "n_spans"], "not both"),
    ({"spans": SPANS, "span_length_m": 60}, ["line", "span_length_m"], "not both"),
    ({"spans": SPANS, "dropper_positions_m": [5.0]}, ["line", "dropper_positions_m"], "not both"),
    ({"spans": SPANS, "contact_wire_presag_m": 0.0}, ["line", "contact_wire_presag_m"], "not both"),
    ({"spans": []}, ["body", "line", "spans"], "at least 1 item"),
    (  # overlapping droppers
        {"spans": [{"length_m": 60.0, "dropper_positions_m": [5.0, 5.02]}]},
        ["line", "spans", 0, "dropper_positions_m", 1],
        "increase along the span",
    ),
    (  # a span shorter than its dropper layout
        {"spans": [SPANS[0], {"length_m": 40.0, "dropper_positions_m": [5.0, 45.0]}]},
        ["line", "spans", 1, "dropper_positions_m", 1],
        "outside its span",
    ),
    ({"spans": [{"length_m": 0.0}]}, ["body", "line", "spans", 0, "length_m"], "greater than 0"),
    ({"spans": [{"length_m": 60.0, "contact_wire_presag_m": 1.5}]}, ["line", "spans", 0, "contact_wire_presag_m"], ""),
    (  # a stitch longer than the span can hold with the stitch of its other support
        {"dropper_positions_m": [30.0], "stitch_wire": {**STITCH, "length_m": 70.0}},
        ["line", "stitch_wire", "length_m"],
        "does not fit",
    ),
    (  # longer than the shorter adjacent span
        {
            "spans": [
                {"length_m": 60.0, "dropper_positions_m": REGULAR},
                {"length_m": 15.0, "dropper_positions_m": [7.5]},
            ],
            "stitch_wire": STITCH,
        },
        ["line", "stitch_wire", "length_m"],
        "does not fit",
    ),
    (  # a stitch dropper outside the stitch
        {"dropper_positions_m": REGULAR, "stitch_wire": {**STITCH, "dropper_positions_m": [-9.5, 4.5]}},
        ["line", "stitch_wire", "dropper_positions_m", 0],
        "outside the stitch wire",
    ),
    (  # a messenger dropper under the stitch wire (the preset's 4.5 m)
        {"stitch_wire": STITCH},
        ["line", "dropper_positions_m", 8],
        "lies under the stitch wire",
    ),
    ({"stitch_wire": {**STITCH, "tension_n": 0}}, ["body", "line", "stitch_wire", "tension_n"], "greater than"),
    ({"stitch_wire": {**STITCH, "tension_n": -3000}}, ["body", "line", "stitch_wire", "tension_n"], "greater than"),
    ({"stitch_wire": {"length_m": 18.0}}, ["body", "line", "stitch_wire", "tension_n"], "required"),
    ({"preset": None, "spans": SPANS}, ["line", "system_height_m"], "required when no preset"),
    (  # a pre-sag the droppers of span 3 can only give by pushing: the statics point at its pre-sag
        {"spans": [*SPANS[:2], {**SPANS[2], "contact_wire_presag_m": 1.19}, SPANS[3]]},
        ["line", "spans", 2, "contact_wire_presag_m"],
        "would have to push the contact wire",
    ),
    (  # a span without droppers among spans with: its contact wire would hang free
        {"spans": [*SPANS[:2], {"length_m": SPANS[2]["length_m"]}, SPANS[3]]},
        ["line", "spans", 2, "dropper_positions_m"],
        "has no droppers while others have",
    ),
    (  # identical spans make a uniform line, whose fields the request never named
        {"spans": [{**SPANS[1], "contact_wire_presag_m": 1.19}] * 4},
        ["line", "spans"],
        "would have to push the contact wire",
    ),
]


@pytest.mark.parametrize(("line", "loc", "msg"), BAD)
@pytest.mark.parametrize("path", ["/v1/simulations", "/v1/assessments"])
def test_bad_layouts_are_422_naming_the_field(
    client: TestClient, path: str, line: dict[str, Any], loc: list[Any], msg: str
) -> None:
    body: dict[str, Any] = {"line": line, "train": {"speed_kmh": 250}}
    if path == "/v1/assessments":
        body["traffic"] = {"trains_per_day": 100}
    r = client.post(path, json=body)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    full = loc if loc[0] == "body" else ["body", *loc]
    assert detail[0]["loc"] == full, detail
    assert msg in detail[0]["msg"], detail


def test_a_non_uniform_line_simulation_is_accepted_and_runs(tmp_path: Path) -> None:
    app = create_app(Settings(data_dir=tmp_path), start_runner=False)
    with TestClient(app) as c:
        body = {
            "line": {"spans": SPANS},
            "train": {"speed_kmh": 200},
            "options": {**COARSE, "analysis_spans": [2, 3], "histories": True},
        }
        r = c.post("/v1/simulations", json=body)
        assert r.status_code == 202, r.text
        job = r.json()["id"]
        run_here(app, job)
        out = c.get(f"/v1/simulations/{job}").json()
        assert out["status"] == "succeeded", out
        row = out["summary"]["statistics"][0]
        assert abs(row["mean_n"] - 120.0) < 5.0
        assert row["section_m"] == [45.0, 168.5]
        csv = c.get(f"/v1/simulations/{job}/histories/dropper-force.csv").text
        header = csv.splitlines()[0].split(",")
        assert "force_n.1-6" in header and "force_n.1-7" not in header and "force_n.3-7" in header
        assert len(header) == 1 + 6 + 9 + 7 + 7


def test_a_stitched_line_assessment_is_accepted(client: TestClient) -> None:
    body = {
        "line": {"n_spans": 4, "dropper_positions_m": REGULAR, "stitch_wire": STITCH},
        "train": {"speed_kmh": 250},
        "traffic": {"trains_per_day": 100},
        "options": {**COARSE, "ensemble": {"members": 2, "seed": 1}, "droppers": {"ids": ["2-1", "2-9"]}},
    }
    r = client.post("/v1/assessments", json=body)
    assert r.status_code == 202, r.text
    a = assessment_from_request(AssessmentRequest.model_validate(body))
    assert a.line.stitch_wire is not None and a.dropper_ids == ("2-1", "2-9")


def test_a_non_uniform_line_assessment_is_accepted(client: TestClient) -> None:
    body = {
        "line": {"spans": SPANS, "stitch_wire": None},
        "train": {"speed_kmh": 250},
        "traffic": {"trains_per_day": 100},
        "options": {**COARSE, "ensemble": {"members": 2, "seed": 1}, "droppers": {"ids": ["3-7"]}},
    }
    r = client.post("/v1/assessments", json=body)
    assert r.status_code == 202, r.text
    bad = {**body, "options": {**body["options"], "droppers": {"ids": ["3-8"]}}}  # span 3 has 7
    r = client.post("/v1/assessments", json=bad)
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "options", "droppers", "ids", 0]
