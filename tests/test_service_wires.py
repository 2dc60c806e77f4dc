"""Wire types in requests (line.contact / line.messenger as {"type", "tension_n"}) and in GET /v1/presets."""

from __future__ import annotations

import typing
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from models.presets import EN50318_LINE
from models.simulation import run_simulation
from models.wires import WIRE_TYPES
from service.app import create_app
from service.convert import line_from_spec, simulation_from_request
from service.schemas import LineSpec, SimulationRequest, WireTypeName
from service.settings import Settings
from tests.test_service_simulations import run_here

LINE = {
    "n_spans": 4,
    "contact": {"type": "AC-120", "tension_n": 20_000},
    "messenger": {"type": "BzII-70", "tension_n": 15_000, "bending_stiffness_nm2": 30.0},
}
QUICK = {"time_step_s": 0.002, "element_length_m": 1.0, "analysis_spans": [2, 3]}


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    with TestClient(create_app(Settings(data_dir=tmp_path), start_runner=False)) as c:
        yield c


def test_the_schemas_wire_names_are_the_catalogue() -> None:
    assert list(typing.get_args(WireTypeName)) == list(WIRE_TYPES)


def test_a_type_with_its_tension_is_the_catalogue_wire_and_a_full_spec_is_unchanged() -> None:
    line = line_from_spec(LineSpec.model_validate(LINE))
    assert line.contact == WIRE_TYPES["AC-120"].wire(20_000.0)
    assert line.messenger == WIRE_TYPES["BzII-70"].wire(15_000.0, bending_stiffness_nm2=30.0)
    assert line.messenger.mass_per_length_kg_m == WIRE_TYPES["BzII-70"].mass_per_length_kg_m
    full = {"contact": {"tension_n": 20_000, "mass_per_length_kg_m": 1.35, "bending_stiffness_nm2": 195}}
    assert line_from_spec(LineSpec.model_validate(full)).contact == EN50318_LINE.contact


BAD = [
    ({"contact": {"type": "AC-999", "tension_n": 20_000}}, ["body", "line", "contact", "type"], "AC-120"),
    ({"contact": {"type": "AC-120"}}, ["body", "line", "contact", "tension_n"], "Field required"),
    ({"contact": {"type": "AC-120", "tension_n": -1}}, ["body", "line", "contact", "tension_n"], "greater than 0"),
    ({"contact": {"type": "AC-80", "tension_n": 60_000}}, ["body", "line", "contact", "tension_n"], "would break"),
    (
        {"messenger": {"tension_n": 16_000, "bending_stiffness_nm2": 131.7}},
        ["body", "line", "messenger", "mass_per_length_kg_m"],
        "required when no wire type is given",
    ),
    (
        {"contact": {"type": "AC-120", "tension_n": 20_000, "area_mm2": 120}},
        ["body", "line", "contact", "area_mm2"],
        "Extra inputs",
    ),
    (
        {"contact": {"type": "AC-120", "tension_n": 20_000, "mass_per_length_kg_m": 0}},
        ["body", "line", "contact", "mass_per_length_kg_m"],
        "greater than 0",
    ),
]


@pytest.mark.parametrize(("line", "loc", "msg"), BAD)
def test_a_bad_wire_is_422_naming_the_field(client: TestClient, line: dict[str, Any], loc: list[Any], msg: str) -> None:
    r = client.post("/v1/simulations", json={"line": line, "train": {"speed_kmh": 300}})
    assert r.status_code == 422, r.text
    detail = r.json()["detail"][0]
    assert detail["loc"] == loc, detail
    assert msg in detail["msg"], detail


def test_a_simulation_with_catalogue_wires_is_the_python_run(client: TestClient) -> None:
    body = {"line": LINE, "train": {"speed_kmh": 250}, "options": QUICK}
    r = client.post("/v1/simulations", json=body)
    assert r.status_code == 202, r.text
    run_here(client.app, r.json()["id"])
    summary = client.get(f"/v1/simulations/{r.json()['id']}").json()["summary"]
    sim = simulation_from_request(SimulationRequest.model_validate(body))
    direct = run_simulation(sim.line, sim.train, sim.settings, sim.sections_m)
    assert summary["statistics"] == direct.table()


def test_the_presets_list_the_wire_catalogue_with_provenance(client: TestClient) -> None:
    wires = client.get("/v1/presets/wires").json()
    assert client.get("/v1/presets").json()["wires"] == wires
    assert [w["name"] for w in wires] == list(WIRE_TYPES)
    for w in wires:
        cat = WIRE_TYPES[w["name"]]
        assert w["values"]["mass_per_length_kg_m"] == cat.mass_per_length_kg_m
        assert w["values"]["bending_stiffness_nm2"] == cat.bending_stiffness_nm2
        assert w["provenance"]["bending_stiffness_nm2"]["status"] == "illustrative"
        assert w["provenance"]["mass_per_length_kg_m"]["note"]
    ac120 = next(w for w in wires if w["name"] == "AC-120")
    assert ac120["provenance"]["mass_per_length_kg_m"]["status"] == "sourced"
    assert ac120["values"]["mass_band_kg_m"] == [1.035, 1.099]
