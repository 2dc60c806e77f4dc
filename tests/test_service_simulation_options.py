"""The conventions in POST /v1/simulations: the contact-force filter, the per-pantograph uplift,
the pantograph start with run-in and run-out (docs/catenary.md). Each option gives what
models.simulation.run_simulation gives with the same options; bad values are 422s naming the field."""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from models.dynamics import SimulationSettings, section_settings, window_lengths_m
from models.en50318 import IDEAL_20_HZ, ContactForceFilter, evaluate
from models.simulation import run_simulation
from service.app import create_app
from service.convert import check_statics, simulation_from_request
from service.schemas import EXAMPLE_SIMULATION_CONVENTIONS, SimulationRequest
from service.settings import Settings
from tests.test_service_simulations import run_here

BASE: dict[str, Any] = {
    "line": {"n_spans": 4},
    "train": {
        "speed_kmh": 250,
        "pantographs": [{"model": "en50318-2002"}, {"model": "en50318-2002", "position_m": 60}],
    },
    "options": {"time_step_s": 0.002, "element_length_m": 1.0, "sections_m": [[60, 180]]},
}
"""Two pantographs on a 4-span line at coarse settings (about a second a run)."""


def request(**options: Any) -> dict[str, Any]:
    body = copy.deepcopy(BASE)
    body["options"] |= options
    return body


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    app = create_app(Settings(data_dir=tmp_path_factory.mktemp("options")), start_runner=False)
    with TestClient(app) as c:
        yield c


def served(client: TestClient, body: dict[str, Any]) -> dict[str, Any]:
    r = client.post("/v1/simulations", json=body)
    assert r.status_code == 202, r.text
    job = r.json()["id"]
    if client.get(f"/v1/simulations/{job}").json()["status"] != "succeeded":
        run_here(client.app, job)
    summary: dict[str, Any] = client.get(f"/v1/simulations/{job}").json()["summary"]
    return summary


def test_the_defaults_are_the_models_defaults() -> None:
    sim = simulation_from_request(SimulationRequest.model_validate(BASE))
    assert sim.force_filter == IDEAL_20_HZ
    defaults = SimulationSettings(time_step_s=0.002, element_length_m=1.0)
    assert sim.settings == defaults  # entering at the first support, leaving at the last


DEFAULT_FILTER = {"kind": "ideal", "cutoff_hz": 20.0, "order": None, "phase": None}  # order, phase: Butterworth's
CASES = [
    (
        {"contact_force_filter": {"kind": "butterworth", "order": 2, "cutoff_hz": 15.0, "phase": "causal"}},
        ContactForceFilter("butterworth", cutoff_hz=15.0, order=2, phase="causal"),
        None,
    ),
    ({"contact_force_filter": {"kind": "butterworth"}}, ContactForceFilter("butterworth"), None),
    ({"contact_force_filter": {"kind": "none"}}, ContactForceFilter("none"), None),
    ({"contact_force_filter": {"cutoff_hz": 10.0}}, ContactForceFilter(cutoff_hz=10.0), None),
    (
        {"pantograph_start": "all_on_wire", "run_in_m": 60.0, "run_out_m": 30.0},
        None,
        section_settings((60.0, 180.0), 60.0, 30.0, SimulationSettings(time_step_s=0.002, element_length_m=1.0)),
    ),
    (
        {"run_in_m": 30.0},
        None,
        SimulationSettings(time_step_s=0.002, element_length_m=1.0, run_from_m=30.0),
    ),
]
COARSE = SimulationSettings(time_step_s=0.002, element_length_m=1.0)


@pytest.mark.parametrize(("options", "force_filter", "settings"), CASES)
def test_each_option_gives_what_the_python_api_gives(
    client: TestClient,
    options: dict[str, Any],
    force_filter: ContactForceFilter | None,
    settings: SimulationSettings | None,
) -> None:
    body = request(**options)
    sim = simulation_from_request(SimulationRequest.model_validate(body))
    chosen = settings or SimulationSettings(time_step_s=0.002, element_length_m=1.0)
    assert sim.settings == chosen and sim.force_filter == (force_filter or IDEAL_20_HZ)
    summary = served(client, body)
    direct = run_simulation(sim.line, sim.train, chosen, [(60.0, 180.0)], force_filter=force_filter)
    assert summary["statistics"] == direct.table()  # exact: the same run
    default = served(client, BASE)["statistics"]
    changed = [k for k in ("mean_n", "std_n", "max_n", "min_n") if summary["statistics"][1][k] != default[1][k]]
    assert changed, "the option must change the trailing pantograph's statistics"
    f = direct.force_filter
    butter = f.kind == "butterworth"
    assert summary["conventions"]["contact_force_filter"] == {
        "kind": f.kind,
        "cutoff_hz": None if f.kind == "none" else f.cutoff_hz,
        "order": f.order if butter else None,  # the ideal filter has none: it was echoed as 4
        "phase": f.phase if butter else None,
    }
    assert summary["conventions"]["pantograph_start"] == chosen.pantograph_start
    assert summary["conventions"]["run_from_m"] == chosen.run_window_m(sim.line)[0]


def test_at_the_defaults_the_filter_and_start_are_the_en50318_2002_ones(client: TestClient) -> None:
    summary = served(client, BASE)
    sim = simulation_from_request(SimulationRequest.model_validate(BASE))
    direct = run_simulation(sim.line, sim.train, sim.settings, sim.sections_m)
    assert summary["statistics"] == direct.table()
    for p in range(2):  # the evaluation as it was before the filter was an option
        assert direct.statistics[p][0] == evaluate(direct.catenary, (60.0, 180.0), pantograph=p)
    assert summary["conventions"] == {
        "contact_force_filter": DEFAULT_FILTER,
        "pantograph_start": "enter_at_run_from",
        "run_from_m": 0.0,
        "run_to_m": 240.0,
        "stepping_window_m": None,
    }


def test_each_pantograph_has_the_uplift_of_its_own_passage(client: TestClient) -> None:
    summary = served(client, BASE)
    sim = simulation_from_request(SimulationRequest.model_validate(BASE))
    direct = run_simulation(sim.line, sim.train, sim.settings, sim.sections_m)
    rows = summary["statistics"]
    for p, row in enumerate(rows):
        assert row["uplift_passage_max_mm"] == direct.statistics[p][0].uplift_passage_max_mm
        assert row["uplift_passage_max_mm"] <= row["uplift_max_mm"]  # the whole run's is the larger
    assert rows[0]["uplift_max_mm"] == rows[1]["uplift_max_mm"]  # the same for both: whoever caused it
    assert rows[0]["uplift_passage_max_mm"] != rows[1]["uplift_passage_max_mm"]
    assert np.isfinite(rows[1]["uplift_passage_max_mm"])


BAD = [
    ({"contact_force_filter": {"kind": "ideal", "order": 2}}, ["contact_force_filter", "order"], "only with kind"),
    ({"contact_force_filter": {"phase": "causal"}}, ["contact_force_filter", "phase"], "only with kind 'butterworth'"),
    ({"contact_force_filter": {"kind": "none", "cutoff_hz": 20}}, ["contact_force_filter", "cutoff_hz"], "not with"),
    (
        {"time_step_s": 0.005, "contact_force_filter": {"kind": "butterworth", "cutoff_hz": 150}},
        ["contact_force_filter", "cutoff_hz"],
        "Nyquist frequency 100 Hz",
    ),
    ({"contact_force_filter": {"kind": "bessel"}}, ["body", "options", "contact_force_filter", "kind"], "'ideal'"),
    (
        {"contact_force_filter": {"kind": "butterworth", "order": 11}},
        ["body", "options", "contact_force_filter", "order"],
        "less than or equal to 10",
    ),
    (
        {"contact_force_filter": {"kind": "butterworth", "order": 2.5}},
        ["body", "options", "contact_force_filter", "order"],
        "valid integer",
    ),
    ({"contact_force_filter": {"cutoff_hz": 0}}, ["body", "options", "contact_force_filter", "cutoff_hz"], "greater"),
    ({"pantograph_start": "somewhere"}, ["body", "options", "pantograph_start"], "'all_on_wire'"),
    ({"run_in_m": -1}, ["body", "options", "run_in_m"], "greater than or equal to 0"),
    (
        {"run_in_m": 500},
        ["run_in_m"],
        "must be at most 120 m: the modelled wire (anchor spans included) ends 120 m before",
    ),
    (  # the leader 10 m before the line, the trailer 70 m: past the 60 m anchor span
        {"sections_m": [[0, 120]], "pantograph_start": "all_on_wire", "run_in_m": 10},
        ["run_in_m"],
        "the last pantograph starts 60 m behind run_from_m",
    ),
    ({"run_out_m": 500}, ["run_out_m"], "ends 120 m after the analysis sections (60-180 m), got 500 m"),
]


@pytest.mark.parametrize(("options", "loc", "msg"), BAD)
def test_a_bad_option_is_422_naming_the_field(
    client: TestClient, options: dict[str, Any], loc: list[Any], msg: str
) -> None:
    r = client.post("/v1/simulations", json=request(**options))
    assert r.status_code == 422, r.text
    detail = r.json()["detail"][0]
    assert detail["loc"] == (loc if loc[0] == "body" else ["body", "options", *loc]), detail
    assert msg in detail["msg"], detail


def test_all_on_wire_without_room_for_the_train_is_refused_at_the_start_option(client: TestClient) -> None:
    body = request(pantograph_start="all_on_wire")
    body["train"]["pantographs"][1]["position_m"] = 90  # the anchor span is 60 m
    r = client.post("/v1/simulations", json=body)
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"] == ["body", "options", "pantograph_start"]


def test_the_conventions_example_is_what_it_says() -> None:
    sim = simulation_from_request(SimulationRequest.model_validate(EXAMPLE_SIMULATION_CONVENTIONS))
    check_statics(sim.line, sim.settings.element_length_m)
    assert sim.force_filter == ContactForceFilter("butterworth", cutoff_hz=20.0, order=4, phase="zero")
    assert sim.settings == section_settings((240.0, 360.0), 240.0, 60.0)
    assert sim.line.contact.mass_per_length_kg_m == pytest.approx(1.0668, abs=1e-4)


def test_the_stepping_window_is_the_python_apis_and_on_a_short_line_the_full_line(client: TestClient) -> None:
    """options.stepping_window gives models.dynamics' documented window; on a line shorter than
    the window it is the full line exactly (docs/catenary.md, 'Stepping window')."""
    body = request(stepping_window=True)
    sim = simulation_from_request(SimulationRequest.model_validate(body))
    behind, ahead = window_lengths_m(sim.line, 250 / 3.6)
    assert behind == ahead == pytest.approx(1004.4, abs=0.1)  # 2 (c - v) 11 spans / v at 250 km/h
    window = dataclasses.replace(COARSE, window_behind_m=behind, window_ahead_m=ahead)
    assert sim.settings == window
    summary = served(client, body)
    direct = run_simulation(sim.line, sim.train, window, [(60.0, 180.0)])
    assert summary["statistics"] == direct.table() == served(client, BASE)["statistics"]
    assert summary["conventions"]["stepping_window_m"] == [behind, ahead]
    assert served(client, BASE)["conventions"]["stepping_window_m"] is None


def test_the_stepping_window_on_a_stitched_line_is_422(client: TestClient) -> None:
    line = {
        "n_spans": 4,
        "dropper_positions_m": [9.5, 16.25, 23.0, 30.0, 37.0, 43.75, 50.5],
        "stitch_wire": {"length_m": 18.0, "tension_n": 3500.0, "dropper_positions_m": [-4.5, 4.5]},
    }
    r = client.post("/v1/simulations", json={**request(stepping_window=True), "line": line})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "options", "stepping_window"], r.text
