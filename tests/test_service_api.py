"""HTTP API without workers (FastAPI TestClient): validation, idempotency, cancellation, limits."""

from __future__ import annotations

import copy
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.settings import Settings

BASE: dict[str, Any] = {"train": {"speed_kmh": 300}, "traffic": {"trains_per_day": 100}}


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    app = create_app(Settings(data_dir=tmp_path, max_queue=5), start_runner=False)
    with TestClient(app) as c:
        yield c


def body(**changes: Any) -> dict[str, Any]:
    out = copy.deepcopy(BASE)
    for key, value in changes.items():
        out[key] = value
    return out


def test_health_and_openapi(client: TestClient) -> None:
    assert client.head("/health").status_code == 200  # probes that send HEAD (was 405)
    assert client.get("/health").json()["status"] == "ok"
    spec = client.get("/openapi.json").json()
    ops = {op["operationId"] for path in spec["paths"].values() for op in path.values()}
    assert {
        "createAssessment",
        "getAssessment",
        "cancelAssessment",
        "listDroppers",
        "getDropper",
        "getPlot",
        "assessFatigue",
        "listPresets",
        "health",
    } <= ops
    tags = {t["name"] for t in spec["tags"]}
    assert {"assessments", "fatigue", "presets", "health"} <= tags
    props = spec["components"]["schemas"]["WireSpec"]["properties"]
    assert "[N]" in props["tension_n"]["description"]
    post = spec["paths"]["/v1/assessments"]["post"]
    example = post["requestBody"]["content"]["application/json"]["examples"]["en50318-300"]["value"]
    assert example["train"]["speed_kmh"] == 300 and example["line"]["preset"] == "en50318-2002"
    assert client.get("/docs").status_code == 200


def test_submission_answers_202_with_a_location_and_the_same_request_gives_the_same_job(
    client: TestClient,
) -> None:
    r1 = client.post("/v1/assessments", json=body())
    assert r1.status_code == 202
    job = r1.json()
    assert r1.headers["location"] == f"/v1/assessments/{job['id']}"
    assert job["status"] == "queued"
    # same content, other key order, defaults spelled out: the same job
    same = {
        "traffic": {"days_per_year": 365, "trains_per_day": 100.0},
        "train": {"pantographs": [{"model": "en50318-2002", "position_m": 0}], "speed_kmh": 300.0},
        "line": {"preset": "en50318-2002"},
    }
    r2 = client.post("/v1/assessments", json=same)
    assert r2.status_code == 202 and r2.json()["id"] == job["id"]
    signed = body()
    signed["train"] = {"speed_kmh": 300, "speed_sigma_kmh": -0.0}  # -0.0 is 0.0: the same request
    assert (
        client.post("/v1/assessments", json=signed).json()["id"]
        == client.post("/v1/assessments", json={**signed, "train": {"speed_kmh": 300, "speed_sigma_kmh": 0.0}}).json()[
            "id"
        ]
    )
    other = client.post("/v1/assessments", json=body(traffic={"trains_per_day": 101}))
    assert other.json()["id"] != job["id"]
    status = client.get(job["links"]["self"]).json()
    assert status["id"] == job["id"] and status["status"] == "queued"


def test_the_same_request_again_is_its_job_without_being_validated_again(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A request whose job is queued or done is answered from the job store: the statics of a
    study's lines took 7.6 s again on every resubmission."""
    import service.routers.assessments as routes
    import service.routers.studies as study_routes

    job = client.post("/v1/assessments", json=body()).json()
    study = {"line": {"preset": "en50318-2002"}, "speeds_kmh": [250, 300], "traffic": {"trains_per_day": 10}}
    first = client.post("/v1/studies", json=study).json()

    def no_statics(*_: object) -> None:
        raise AssertionError("validated again")

    monkeypatch.setattr(routes, "check_statics", no_statics)
    monkeypatch.setattr(study_routes, "check_statics", no_statics)
    again = client.post("/v1/assessments", json=body())
    assert again.status_code == 202 and again.json()["id"] == job["id"]
    assert again.headers["location"] == f"/v1/assessments/{job['id']}"
    assert client.post("/v1/studies", json=study).json()["id"] == first["id"]
    client.delete(f"/v1/assessments/{job['id']}")  # a cancelled job's request is validated (and queued) again
    with pytest.raises(AssertionError, match="validated again"):
        client.post("/v1/assessments", json=body())


def test_a_study_beyond_the_passage_limit_is_refused_before_any_statics(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The count needs no model: it was found after every line's statics (13 s on a large study)."""
    import service.routers.studies as study_routes

    def no_statics(*_: object) -> None:
        raise AssertionError("statics solved")

    monkeypatch.setattr(study_routes, "check_statics", no_statics)
    study = {
        "line": {"preset": "en50318-2002"},
        "speeds_kmh": [200 + 10 * i for i in range(9)],
        "traffic": {"trains_per_day": 10},
        "options": {"ensemble": {"members": 64}},
    }
    r = client.post("/v1/studies", json=study)
    assert r.status_code == 422, r.text
    (detail,) = r.json()["detail"]
    assert detail["loc"] == ["body", "speeds_kmh"] and "DROPPERLIFE_MAX_MEMBER_RUNS" in detail["msg"], detail


def test_cancel_a_queued_job_and_resubmit_it(client: TestClient) -> None:
    job = client.post("/v1/assessments", json=body()).json()
    r = client.delete(f"/v1/assessments/{job['id']}")
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    assert client.delete(f"/v1/assessments/{job['id']}").status_code == 409
    again = client.post("/v1/assessments", json=body())
    assert again.json()["id"] == job["id"] and again.json()["status"] == "queued"


def test_unknown_job_is_404_and_unfinished_results_are_409(client: TestClient) -> None:
    assert client.get("/v1/assessments/nope").status_code == 404
    assert client.delete("/v1/assessments/nope").status_code == 404
    job = client.post("/v1/assessments", json=body()).json()
    assert client.get(f"/v1/assessments/{job['id']}/droppers").status_code == 409
    assert client.get(f"/v1/assessments/{job['id']}/plots/life.png").status_code == 409


def test_full_queue_answers_429_with_retry_after(client: TestClient) -> None:
    for i in range(5):
        assert client.post("/v1/assessments", json=body(traffic={"trains_per_day": 10 + i})).status_code == 202
    r = client.post("/v1/assessments", json=body(traffic={"trains_per_day": 99}))
    assert r.status_code == 429 and int(r.headers["retry-after"]) > 0
    # an identical request to a queued job is still answered with that job
    assert client.post("/v1/assessments", json=body(traffic={"trains_per_day": 10})).status_code == 202
    # a new one is refused before its statics are solved (a study's cost 1.4 s before its 429)
    import service.routers.assessments as routes

    def no_statics(*_: object) -> None:
        raise AssertionError("statics solved")

    routes_statics, routes.check_statics = routes.check_statics, no_statics  # type: ignore[assignment]
    try:
        assert client.post("/v1/assessments", json=body(traffic={"trains_per_day": 98})).status_code == 429
    finally:
        routes.check_statics = routes_statics  # type: ignore[assignment]


BAD_ASSESSMENTS = [
    (body(train={"speed_kmh": -3}), ["train", "speed_kmh"]),
    (body(train={"speed_kmh": 900}), ["train", "speed_kmh"]),
    ({"train": {"speed_kmh": 300}}, ["traffic"]),
    (body(traffic={"trains_per_day": 0}), ["traffic", "trains_per_day"]),
    (body(line={"system_height_m": 0.5}), ["line", "system_height_m"]),
    (body(line={"dropper_positions_m": [4.5, 70.0]}), ["line", "dropper_positions_m", 1]),
    (body(line={"dropper_positions_m": [10.0, 5.0]}), ["line", "dropper_positions_m", 1]),
    (body(line={"contact_wire_presag_m": 1.5}), ["line", "contact_wire_presag_m"]),
    (
        body(
            line={
                "messenger": {
                    "tension_n": -1,
                    "mass_per_length_kg_m": 1,
                    "bending_stiffness_nm2": 1,
                }
            }
        ),
        ["line", "messenger", "tension_n"],
    ),
    (body(line={"steady_arm": {"mass_kg": -1}}), ["line", "steady_arm", "mass_kg"]),
    (body(line={"preset": None, "n_spans": 3}), ["line", "span_length_m"]),
    (body(line={"preset": "no-such-line"}), ["line", "preset"]),
    (body(line={"tension": 5}), ["line", "tension"]),
    (
        body(train={"speed_kmh": 300, "pantographs": [{"position_m": 0}, {"position_m": 0}]}),
        ["train", "pantographs", 1, "position_m"],
    ),
    (  # two heads at one point (ran: 144 mm of uplift against 66)
        body(train={"speed_kmh": 300, "pantographs": [{"position_m": 0}, {"position_m": 1e-300}]}),
        ["train", "pantographs", 1, "position_m"],
    ),
    (
        body(train={"speed_kmh": 300, "pantographs": [{"model": "nope"}]}),
        ["train", "pantographs", 0, "model"],
    ),
    (
        body(
            train={
                "speed_kmh": 300,
                "pantographs": [{"model": {"masses_kg": [7], "stiffnesses_n_m": [1, 2], "dampings_n_s_m": [1]}}],
            }
        ),
        ["train", "pantographs", 0, "model", "stiffnesses_n_m"],
    ),
    (body(fatigue={"curve": "nope"}), ["fatigue", "curve"]),
    (body(fatigue={"mean_stress": {"method": "goodman"}}), ["fatigue", "mean_stress", "ultimate"]),
    (body(fatigue={"safety_factor_life": 0.5}), ["fatigue", "safety_factor_life"]),
    (body(options={"time_step_s": 0.5}), ["options", "time_step_s"]),
    (body(options={"droppers": {"ids": ["99-1"]}}), ["options", "droppers", "ids", 0]),
    (body(options={"droppers": {"ids": ["2-1", "2-1"]}}), ["options", "droppers", "ids", 1]),
    (body(options={"droppers": {"spans": [4, 2]}}), ["options", "droppers", "spans"]),
    (body(options={"analysis_spans": [0, 2]}), ["options", "analysis_spans"]),
    (body(line={"n_spans": 500}), ["line", "n_spans"]),
    (body(train={"speed_kmh": 5}, line={"n_spans": 40}), ["train", "speed_kmh"]),
    (
        body(options={"time_step_s": 0.0001}, line={"n_spans": 40}, train={"speed_kmh": 100}),
        ["options", "time_step_s"],
    ),
]


MIX = {"types": [{"name": "a", "train": {"speed_kmh": 300}, "trains_per_day": 10}]}


def mix(**changes: Any) -> dict[str, Any]:
    """A one-type mix request with the type's fields changed."""
    t = copy.deepcopy(MIX["types"][0])
    for key, value in changes.items():
        if key == "train":
            t["train"].update(value)
        else:
            t[key] = value
    return {"traffic": {"types": [t]}}


BAD_ASSESSMENTS += [
    (mix(train={"speed_sigma_kmh": -1}), ["traffic", "types", 0, "train", "speed_sigma_kmh"]),
    (mix(train={"speed_sigma_kmh": 80}), ["traffic", "types", 0, "train", "speed_sigma_kmh"]),
    (mix(train={"speed_sigma_kmh": 70, "speed_kmh": 100}), ["traffic", "types", 0, "train", "speed_sigma_kmh"]),
    (mix(train={"static_force_sigma_pct": -5}), ["traffic", "types", 0, "train", "static_force_sigma_pct"]),
    (mix(train={"static_force_sigma_pct": 50}), ["traffic", "types", 0, "train", "static_force_sigma_pct"]),
    (mix(train={"speed_kmh": 900}), ["traffic", "types", 0, "train", "speed_kmh"]),
    (mix(train={"speed_kmh": 0}), ["traffic", "types", 0, "train", "speed_kmh"]),
    (mix(trains_per_day=0), ["traffic", "types", 0, "trains_per_day"]),
    (mix(name=""), ["traffic", "types", 0, "name"]),
    ({"traffic": {"types": []}}, ["traffic", "types"]),
    ({"traffic": {"types": [MIX["types"][0], MIX["types"][0]]}}, ["traffic", "types", 1, "name"]),
    (  # names of the same CRC-32 would draw the same members
        {"traffic": {"types": [{**MIX["types"][0], "name": n} for n in ("plumless", "buckeroo")]}},
        ["traffic", "types", 1, "name"],
    ),
    ({"traffic": {**MIX, "trains_per_day": 5}}, ["traffic", "trains_per_day"]),
    ({"train": {"speed_kmh": 300}, "traffic": MIX}, ["train"]),
    ({"traffic": {"trains_per_day": 5}}, ["train"]),
    (body(options={"ensemble": {"members": 1}}), ["options", "ensemble", "members"]),
    (body(options={"ensemble": {"members": 100}}), ["options", "ensemble", "members"]),
    (body(options={"ensemble": {"seed": -1}}), ["options", "ensemble", "seed"]),
    (body(options={"ensemble": {"ambient_sideways_mm": -1}}), ["options", "ensemble", "ambient_sideways_mm"]),
    (body(options={"run_in_spans": 10}), ["options", "run_in_spans"]),
    (body(options={"run_in_spans": 5, "run_out_spans": 5}), ["options", "run_out_spans"]),
    (body(in_service={"years": -1}), ["in_service", "years"]),
    (body(in_service={"consumed_damage": {"99-1": 0.1}}), ["in_service", "consumed_damage", "99-1"]),
    (body(in_service={"consumed_damage": {"5-1": -0.1}}), ["in_service", "consumed_damage", "5-1"]),
    (  # on the line but not assessed: told now, not at the end of the run
        body(options={"droppers": {"spans": [5, 5]}}, in_service={"consumed_damage": {"3-1": 0.1}}),
        ["in_service", "consumed_damage", "3-1"],
    ),
]


@pytest.mark.parametrize(("payload", "loc"), BAD_ASSESSMENTS)
def test_bad_assessments_answer_422_naming_the_field(
    client: TestClient, payload: dict[str, Any], loc: list[Any]
) -> None:
    r = client.post("/v1/assessments", json=payload)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert any(d["loc"][1 : 1 + len(loc)] == loc and d["msg"] for d in detail), detail
    assert client.get("/health").json()["queued"] == 0  # nothing was queued


def test_malformed_json_and_oversized_bodies(tmp_path: Path) -> None:
    app = create_app(Settings(data_dir=tmp_path, max_request_bytes=2048), start_runner=False)
    with TestClient(app) as c:
        r = c.post("/v1/assessments", content=b"{not json", headers={"content-type": "application/json"})
        assert r.status_code == 422
        big = {"force_n": [80.0] * 2000}
        r = c.post("/v1/fatigue", json=big)
        assert r.status_code == 413 and "2048" in r.json()["detail"][0]["msg"]


def test_presets_list_lines_pantographs_and_curves_with_provenance(client: TestClient) -> None:
    presets = client.get("/v1/presets").json()
    line = presets["lines"][0]
    assert line["name"] == "en50318-2002"
    assert line["provenance"]["span_length_m"]["status"] == "sourced"
    assert line["provenance"]["system_height_m"]["status"] == "reconstructed"
    assert {p["name"] for p in presets["pantographs"]} == {"en50318-2002", "illustrative-3-mass"}
    assert all(c["illustrative"] for c in presets["sn_curves"])
    assert client.get("/v1/presets/sn_curves").json() == presets["sn_curves"]
    r = client.get("/v1/presets/bogus")  # the kind is an enum of the schema: 422 naming the kinds
    assert r.status_code == 422 and "sn_curves" in r.json()["detail"][0]["msg"]


def test_fatigue_of_a_measured_history_matches_the_library(client: TestClient) -> None:
    from fatigue import assess_history

    history = [80.0, 140.0, 60.0, 150.0, 70.0, 120.0, 80.0]
    r = client.post(
        "/v1/fatigue",
        json={
            "force_n": history,
            "fatigue": {"curve": "illustrative-dropper-load-k5"},
            "traffic": {"trains_per_day": 100},
        },
    )
    assert r.status_code == 200, r.text
    out = r.json()
    ref = assess_history(history, curve="illustrative-dropper-load-k5")
    assert out["damage_per_passage"] == pytest.approx(ref.damage_per_passage, rel=1e-12)
    assert out["illustrative"] is True and out["curve"]["name"] == "illustrative-dropper-load-k5"
    assert out["years_to_failure"] == pytest.approx(ref.passages_to_failure / (100 * 365), rel=1e-12)
    assert sum(out["cycles"]["counts"]) > 0


def test_fatigue_of_counted_cycles_and_stress_curves(client: TestClient) -> None:
    r = client.post(
        "/v1/fatigue",
        json={
            "cycles": {"ranges": [200.0], "means": [0.0], "counts": [1.0]},
            "fatigue": {
                "curve": {
                    "amplitude_unit": "N",
                    "knee_amplitude": 100.0,
                    "knee_cycles": 1e6,
                    "k1": 5.0,
                },
                "miner": "elementary",
            },
        },
    )
    assert r.status_code == 200, r.text
    assert r.json()["damage_per_passage"] == pytest.approx(1e-6, rel=1e-9)  # amplitude 100 N at the knee
    r = client.post(
        "/v1/fatigue",
        json={
            "force_n": [80, 120, 60, 140, 80],
            "moment_nm": [0, 0.01, -0.01, 0.02, 0],
            "fatigue": {"curve": "illustrative-dropper-wire-stress-k5"},
        },
    )
    assert r.status_code == 200, r.text
    # with a moment history both outer fibres are assessed and the more damaged one reported
    from fatigue import Section, assess_history, preset_curve
    from service.schemas import SectionSpec

    spec = SectionSpec()  # the request's default section
    lib = assess_history(
        [80, 120, 60, 140, 80],
        [0, 0.01, -0.01, 0.02, 0],
        curve=preset_curve("illustrative-dropper-wire-stress-k5"),
        section=Section.stranded_wire(area_m2=spec.area_mm2 * 1e-6, stress_concentration=spec.stress_concentration),
        residue="repeat",
    )
    assert r.json()["critical_fibre"] == lib.critical_fibre == max(lib.damage_by_fibre, key=lib.damage_by_fibre.get)
    assert r.json()["damage_per_passage"] == pytest.approx(lib.damage_per_passage, rel=1e-12)
    # another wire's strand: its EI_eff and strand-wire diameter reach the section (the area alone
    # kept the 10 mm^2 wire's bending whatever it was)
    strand = {"area_mm2": 25.0, "ei_eff_nm2": 0.1, "strand_wire_diameter_mm": 0.8}
    r = client.post(
        "/v1/fatigue",
        json={
            "force_n": [80, 120, 60, 140, 80],
            "moment_nm": [0, 0.01, -0.01, 0.02, 0],
            "fatigue": {"curve": "illustrative-dropper-wire-stress-k5", "section": strand},
        },
    )
    assert r.status_code == 200, r.text
    own = assess_history(
        [80, 120, 60, 140, 80],
        [0, 0.01, -0.01, 0.02, 0],
        curve=preset_curve("illustrative-dropper-wire-stress-k5"),
        section=Section.stranded_wire(area_m2=25e-6, ei_eff_nm2=0.1, wire_diameter_m=0.8e-3),
        residue="repeat",
    )
    assert r.json()["damage_per_passage"] == pytest.approx(own.damage_per_passage, rel=1e-12)
    assert own.damage_per_passage != pytest.approx(lib.damage_per_passage, rel=0.1)


def test_non_finite_samples_answer_422(client: TestClient) -> None:
    for raw in (b'{"force_n": [80.0, NaN, 90.0]}', b'{"force_n": [80.0, Infinity, 90.0]}'):
        r = client.post("/v1/fatigue", content=raw, headers={"content-type": "application/json"})
        assert r.status_code == 422, r.text
        assert r.json()["detail"][0]["loc"][:2] == ["body", "force_n"]


@pytest.mark.parametrize(
    ("payload", "loc"),
    [
        ({}, ["force_n"]),
        ({"force_n": [1.0, 2.0], "cycles": {"ranges": [1.0], "counts": [1.0]}}, ["force_n"]),
        ({"force_n": [1.0, 2.0, 1.0], "moment_nm": [0.0]}, ["moment_nm"]),
        ({"cycles": {"ranges": [1.0, 2.0], "counts": [1.0]}}, ["cycles", "counts"]),
        ({"cycles": {"ranges": [-1.0], "counts": [1.0]}}, ["cycles", "ranges"]),
        ({"force_n": [80, 90], "fatigue": {"curve": "nope"}}, ["fatigue", "curve"]),
        ({"force_n": [80, 90], "residue": "sometimes"}, ["residue"]),
        ({"force_n": [80, 90], "traffic": {"trains_per_day": -1}}, ["traffic", "trains_per_day"]),
        (  # a mean-stress correction without the cycles' means would change nothing
            {
                "cycles": {"ranges": [40.0], "counts": [1.0]},
                "fatigue": {"curve": "illustrative-dropper-load-k5", "mean_stress": {"method": "swt"}},
            },
            ["cycles", "means"],
        ),
    ],
)
def test_bad_fatigue_requests_answer_422_naming_the_field(
    client: TestClient, payload: dict[str, Any], loc: list[Any]
) -> None:
    r = client.post("/v1/fatigue", json=payload)
    assert r.status_code == 422, r.text
    assert any(d["loc"][1 : 1 + len(loc)] == loc for d in r.json()["detail"]), r.json()


def test_bending_from_coarse_chains_is_flagged() -> None:
    """Stress curves use the end moments, whose cycles need about 120 segments (docs/dropper.md)."""
    from service.convert import assessment_from_request
    from service.pipeline import _warnings
    from service.schemas import EXAMPLE_ASSESSMENT, AssessmentRequest

    def warnings_for(fatigue: dict[str, Any], segments: int) -> list[str]:
        body = {**EXAMPLE_ASSESSMENT, "fatigue": fatigue, "options": {"dropper_segments": segments}}
        a = assessment_from_request(AssessmentRequest.model_validate(body))
        return _warnings(a, rows=[], contact=[])

    stress = {"curve": "illustrative-dropper-wire-stress-k5"}
    assert any("bending damage is underestimated" in w for w in warnings_for(stress, 30))
    assert not any("bending damage" in w for w in warnings_for(stress, 120))
    assert not any("bending damage" in w for w in warnings_for({"curve": "illustrative-dropper-load-k5"}, 30))


def test_the_scatter_inputs_reach_the_train_types_in_si_units() -> None:
    """speed_sigma_kmh and static_force_sigma_pct as the domain takes them (m/s, a fraction),
    for the one-train form and a mix's type; the default speed scatter where none is given."""
    from models.assessment import default_speed_sigma_m_s
    from service.convert import assessment_from_request
    from service.schemas import AssessmentRequest

    train = {"speed_kmh": 300, "speed_sigma_kmh": 2.0, "static_force_sigma_pct": 5.0}
    one = assessment_from_request(AssessmentRequest.model_validate({"train": train, "traffic": {"trains_per_day": 7}}))
    (tt,) = one.traffic
    assert tt.speed_sigma_m_s == pytest.approx(2.0 / 3.6, rel=1e-12) and tt.static_force_sigma == pytest.approx(0.05)
    mix = {
        "types": [
            {"name": "a", "trains_per_day": 3, "train": train},
            {"name": "b", "trains_per_day": 4, "train": {"speed_kmh": 250}},
        ]
    }
    a, b = assessment_from_request(AssessmentRequest.model_validate({"traffic": mix})).traffic
    assert a.speed_sigma_m_s == pytest.approx(2.0 / 3.6, rel=1e-12) and a.static_force_sigma == pytest.approx(0.05)
    assert b.speed_sigma_m_s == default_speed_sigma_m_s(250 / 3.6) and b.static_force_sigma == 0.0


def test_the_one_train_request_is_a_one_type_mix() -> None:
    """The old request shape (train + traffic.trains_per_day) is the mix of one type named "train":
    the same domain assessment, so the same members and the same numbers."""
    from service.convert import assessment_from_request
    from service.schemas import AssessmentRequest

    old = {"train": {"speed_kmh": 280, "pantographs": [{}, {"position_m": 150}]}, "traffic": {"trains_per_day": 70}}
    new = {"traffic": {"types": [{"name": "train", "train": old["train"], "trains_per_day": 70}]}}
    a = assessment_from_request(AssessmentRequest.model_validate(old))
    b = assessment_from_request(AssessmentRequest.model_validate(new))
    assert a == b
    assert a.traffic[0].speed_scatter_m_s == pytest.approx(2.0 / 3.6) and a.ensemble.members == 32


# --- reliability issue: degenerate traffic, rainflow ties, overflow, field paths, ignored inputs --


def _loc_of(r: Any) -> list[Any]:
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert len(detail) >= 1 and all(d["msg"] for d in detail), detail
    return list(detail[0]["loc"])


@pytest.mark.parametrize(
    ("traffic", "passages_per_train", "loc"),
    [
        ({"trains_per_day": 1e-200, "days_per_year": 1e-200}, 1, ["body", "traffic", "trains_per_day"]),
        ({"trains_per_day": 1e306, "days_per_year": 366}, 16, ["body", "traffic", "trains_per_day"]),
    ],
)
def test_fatigue_traffic_whose_passages_a_year_underflow_answers_422(
    client: TestClient, traffic: dict[str, float], passages_per_train: int, loc: list[Any]
) -> None:
    payload = {"force_n": [0, 100, 0], "traffic": traffic, "passages_per_train": passages_per_train}
    r = client.post("/v1/fatigue", json=payload)
    assert _loc_of(r) == loc
    msg = r.json()["detail"][0]["msg"]  # the schema's least traffic (1e-6 a day, 1 day) or the product's check
    assert any(  # the schema's least traffic (1e-6 a day, 1 day), its most (one a second) or the product's check
        words in msg.replace("0.000001", "1e-06")
        for words in ("passages a year", "greater than or equal to 1e-06", "less than or equal to 86400")
    ), msg


@pytest.mark.parametrize(
    "payload",
    [
        {"train": {"speed_kmh": 300}, "traffic": {"trains_per_day": 1e-200, "days_per_year": 1e-200}},
        {"traffic": {"types": [{**MIX["types"][0], "trains_per_day": 1e-200}], "days_per_year": 1e-200}},
    ],
)
def test_assessment_traffic_whose_passages_a_year_underflow_answers_422_at_submission(
    client: TestClient, payload: dict[str, Any]
) -> None:
    r = client.post("/v1/assessments", json=payload)
    loc = _loc_of(r)
    assert loc[:2] == ["body", "traffic"] and loc[-1] == "trains_per_day", loc
    assert client.get("/health").json()["queued"] == 0  # nothing was queued


def test_fatigue_drop_residue_keeps_cycles_that_tie_with_the_start(client: TestClient) -> None:
    r = client.post("/v1/fatigue", json={"force_n": [0, 1, 0, 1], "residue": "drop"})
    assert r.status_code == 200, r.text
    assert r.json()["cycles"] == {"ranges": [1.0], "means": [0.5], "counts": [1.0]}
    peaks = [100.0 + (200.0 if i % 2 == 0 else -200.0) for i in range(400)]  # a sine at its peaks
    out = {}
    for residue in ("drop", "half"):
        r = client.post("/v1/fatigue", json={"force_n": peaks, "residue": residue})
        assert r.status_code == 200, r.text
        out[residue] = r.json()["damage_per_passage"]
    assert out["drop"] == pytest.approx(199 * 32 / 2e6, rel=1e-12)  # 199 closed cycles of 200 N (was 0)
    assert out["half"] == pytest.approx(199.5 * 32 / 2e6, rel=1e-12)


CUSTOM_N = {"amplitude_unit": "N", "knee_amplitude": 100.0, "knee_cycles": 2e6, "k1": 5.0}


@pytest.mark.parametrize(
    ("payload", "loc", "words"),
    [
        # the schema's plausibility bounds answer first; the library's overflow checks are tested in
        # tests/test_fatigue_reliability.py
        ({"force_n": [0, 1e300, 0]}, ["body", "force_n", 1], "less than or equal to 1000000"),
        (
            {"cycles": {"ranges": [1e300], "counts": [1]}},
            ["body", "cycles", "ranges", 0],
            "less than or equal to 2000000",
        ),
        (
            {
                "force_n": [0, 100, 0],
                "fatigue": {"curve": {**CUSTOM_N, "scatter_tn": 1e300, "failure_probability": 1e-10}},
            },
            ["body", "fatigue", "curve", "scatter_tn"],
            "less than or equal to 1000",
        ),
    ],
)
def test_fatigue_overflow_answers_422_naming_the_field(
    client: TestClient, payload: dict[str, Any], loc: list[Any], words: str
) -> None:
    r = client.post("/v1/fatigue", json=payload)
    assert _loc_of(r) == loc
    assert words in r.json()["detail"][0]["msg"]


def test_fatigue_extreme_but_representable_inputs_answer_numbers(client: TestClient) -> None:
    r = client.post("/v1/fatigue", json={"cycles": {"ranges": [2e6, 200.0], "counts": [0, 1]}})
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["damage_per_passage"] == pytest.approx(1 / 2e6, rel=1e-15)  # the zero count does nothing
    r = client.post("/v1/fatigue", json={"cycles": {"ranges": [2e6], "counts": [0]}})
    assert r.status_code == 200, r.text
    assert (r.json()["damage_per_passage"], r.json()["infinite_life"]) == (0.0, True)
    curve = {**CUSTOM_N, "knee_cycles": 1e12, "scatter_tn": 1e3, "failure_probability": 1e-4}
    r = client.post("/v1/fatigue", json={"force_n": [0, 100, 0], "fatigue": {"curve": curve}})
    assert r.status_code == 200, r.text
    from statistics import NormalDist

    log_nd = 12.0 + 3.0 * NormalDist().inv_cdf(1e-4) / (2.0 * NormalDist().inv_cdf(0.9))  # N_D,P = 1e7.6
    out = r.json()
    assert out["damage_per_passage"] == pytest.approx(10.0 ** (9 * math.log10(0.5) - log_nd), rel=1e-9)
    assert out["passages_to_failure"] == pytest.approx(10.0 ** (log_nd - 9 * math.log10(0.5)), rel=1e-9)


GOODMAN_10 = {"mean_stress": {"method": "goodman", "ultimate": 10}}


@pytest.mark.parametrize(
    ("raw", "loc", "words"),
    [
        (  # mean 50 N >= ultimate 10 N: the ultimate is wrong, not the history
            {"force_n": [0, 100, 0], "fatigue": GOODMAN_10},
            ["body", "fatigue", "mean_stress", "ultimate"],
            ">= ultimate",
        ),
        (
            {"cycles": {"ranges": [10], "means": [50], "counts": [1]}, "fatigue": GOODMAN_10},
            ["body", "fatigue", "mean_stress", "ultimate"],
            ">= ultimate",
        ),
        (
            {"force_n": [0, 100, 0], "fatigue": {"safety_factor_load": 1e300}},
            ["body", "fatigue", "safety_factor_load"],
            "less than or equal to 100",
        ),
        (
            b'{"force_n": [0, 100, 0], "fatigue": {"safety_factor_load": 1e400}}',
            ["body", "fatigue", "safety_factor_load"],
            "finite number",
        ),
        (
            b'{"force_n": [0, 100, 0], "fatigue": {"curve": "illustrative-dropper-wire-stress-k5",'
            b' "section": {"area_mm2": 1e400}}}',
            ["body", "fatigue", "section", "area_mm2"],
            "finite number",
        ),
        (  # reported at the field sent, not at the library's area_m2 (a denormal once gave 0 m^2 there)
            {
                "force_n": [0, 100, 0],
                "fatigue": {"curve": "illustrative-dropper-wire-stress-k5", "section": {"area_mm2": 1e-320}},
            },
            ["body", "fatigue", "section", "area_mm2"],
            "greater than or equal to 0.01",
        ),
        (b'{"cycles": {"ranges": [1e400], "counts": [1]}}', ["body", "cycles", "ranges", 0], "finite number"),
    ],
)
def test_fatigue_errors_point_to_the_request_field_sent(
    client: TestClient, raw: dict[str, Any] | bytes, loc: list[Any], words: str
) -> None:
    if isinstance(raw, bytes):
        r = client.post("/v1/fatigue", content=raw, headers={"content-type": "application/json"})
    else:
        r = client.post("/v1/fatigue", json=raw)
    assert _loc_of(r) == loc
    assert words in r.json()["detail"][0]["msg"], r.json()


@pytest.mark.parametrize(
    ("raw", "loc"),
    [
        (b'{"train": {"speed_kmh": NaN}, "traffic": {"trains_per_day": 100}}', ["body", "train", "speed_kmh"]),
        (b'{"train": {"speed_kmh": -Infinity}, "traffic": {"trains_per_day": 100}}', ["body", "train", "speed_kmh"]),
        (
            b'{"traffic": {"types": [{"name": "a", "train": {"speed_kmh": NaN}, "trains_per_day": 10}]}}',
            ["body", "traffic", "types", 0, "train", "speed_kmh"],
        ),
        (b'{"train": {"speed_kmh": 300}, "traffic": {"trains_per_day": 1e400}}', ["body", "traffic", "trains_per_day"]),
        (
            b'{"train": {"speed_kmh": 300}, "traffic": {"trains_per_day": 100},'
            b' "in_service": {"consumed_damage": {"5-1": NaN}}}',
            ["body", "in_service", "consumed_damage", "5-1"],
        ),
    ],
)
def test_non_finite_numbers_are_told_they_must_be_finite(client: TestClient, raw: bytes, loc: list[Any]) -> None:
    r = client.post("/v1/assessments", content=raw, headers={"content-type": "application/json"})
    assert _loc_of(r) == loc
    msg = r.json()["detail"][0]["msg"]
    assert "finite number" in msg and "500" not in msg, msg
    assert client.get("/health").json()["queued"] == 0


STRESS_NONE = {"curve": "illustrative-dropper-wire-stress-k5", "section": {"bending": "none"}}
OWN_K2 = {**CUSTOM_N, "k2": 3.0}


@pytest.mark.parametrize(
    ("payload", "loc", "words"),
    [
        ({"force_n": [0, 100, 0], "moment_nm": [0, 1, 0]}, ["body", "moment_nm"], "load-based"),
        ({"force_n": [0, 100, 0], "moment_nm": [0, 1, 0], "fatigue": STRESS_NONE}, ["body", "moment_nm"], "ignored"),
        ({"cycles": {"ranges": [100], "counts": [1]}, "moment_nm": [0, 1, 0]}, ["body", "moment_nm"], "no moment"),
        ({"force_n": [0, 100, 0], "fatigue": {"section": {"area_mm2": 5}}}, ["body", "fatigue", "section"], "ignored"),
        (
            {"force_n": [0, 100, 0], "fatigue": {**STRESS_NONE, "section": {"bending": "none", "ei_eff_nm2": 0.1}}},
            ["body", "fatigue", "section", "ei_eff_nm2"],
            "ignored",
        ),
        (
            {
                "cycles": {"ranges": [100], "counts": [1]},
                "fatigue": {**STRESS_NONE, "curve": "illustrative-dropper-wire-stress-k5"},
            },
            ["body", "fatigue", "section"],
            "cycles",
        ),
        ({"cycles": {"ranges": [100], "counts": [1]}, "residue": "half"}, ["body", "residue"], "already counted"),
        ({"force_n": [0, 100, 0], "passages_per_train": 2}, ["body", "passages_per_train"], "traffic"),
        (
            {"force_n": [0, 100, 0], "fatigue": {"curve": OWN_K2, "miner": "haibach"}},
            ["body", "fatigue", "miner"],
            "k2 = 3",
        ),
    ],
)
def test_fatigue_inputs_that_would_be_ignored_answer_422_saying_why(
    client: TestClient, payload: dict[str, Any], loc: list[Any], words: str
) -> None:
    r = client.post("/v1/fatigue", json=payload)
    assert _loc_of(r) == loc
    assert words in r.json()["detail"][0]["msg"], r.json()


def test_a_custom_curve_keeps_its_k2(client: TestClient) -> None:
    r = client.post("/v1/fatigue", json={"force_n": [0, 100, 0], "fatigue": {"curve": OWN_K2}})
    assert r.status_code == 200, r.text
    out = r.json()
    assert (out["curve"]["k2"], out["miner"]) == (3.0, "custom")
    assert out["damage_per_passage"] == pytest.approx(0.5**3 / 2e6, rel=1e-14)  # one 50 N cycle, k2 = 3
    r = client.post("/v1/fatigue", json={"force_n": [0, 100, 0], "fatigue": {"curve": CUSTOM_N, "miner": "elementary"}})
    assert r.status_code == 200 and r.json()["curve"]["k2"] == 5.0  # no k2 given: the override applies


def test_assessment_section_with_a_load_curve_answers_422_at_submission(client: TestClient) -> None:
    r = client.post("/v1/assessments", json=body(fatigue={"section": {"area_mm2": 5}}))
    assert _loc_of(r) == ["body", "fatigue", "section"]
    r = client.post("/v1/assessments", json=body(fatigue={"curve": OWN_K2, "miner": "original"}))
    assert _loc_of(r) == ["body", "fatigue", "miner"]
    assert client.get("/health").json()["queued"] == 0


def test_a_stored_request_round_trips_without_gaining_a_section() -> None:
    """Jobs and studies store the request as model_dump and validate it again: the default section
    (none given) must stay "not given", or a load-based curve would refuse it in the worker."""
    from service.convert import assessment_from_request
    from service.schemas import EXAMPLE_ASSESSMENT, AssessmentRequest

    req = AssessmentRequest.model_validate(EXAMPLE_ASSESSMENT)
    again = AssessmentRequest.model_validate(req.model_dump(mode="json"))
    assert again.fatigue.section is None
    assert assessment_from_request(again) == assessment_from_request(req)
    stress = AssessmentRequest.model_validate(
        {**EXAMPLE_ASSESSMENT, "fatigue": {"curve": "illustrative-dropper-wire-stress-k5"}}
    )
    a = assessment_from_request(stress)
    assert a.fatigue.use_moments and a.fatigue.section is not None  # the default: the dropper wire, with bending
    assert a.fatigue.section.area_m2 == pytest.approx(9.6e-6, rel=1e-15)


def test_a_train_beyond_70_percent_of_the_wave_speed_is_flagged() -> None:
    """EN 50119: the line speed at most 70 % of the contact wire's wave speed (438 km/h on the
    EN 50318 line, so 307 km/h)."""
    from models.presets import EN50318_LINE
    from service.convert import assessment_from_request
    from service.pipeline import _warnings, wave_speed_warning
    from service.schemas import AssessmentRequest

    c_kmh = 3.6 * EN50318_LINE.contact.wave_speed_m_s
    assert c_kmh == pytest.approx(3.6 * (20_000 / 1.35) ** 0.5)
    assert wave_speed_warning(EN50318_LINE.contact, 300 / 3.6, "x") is None  # 68 %
    assert "73 % of the contact wire's wave speed" in str(wave_speed_warning(EN50318_LINE.contact, 320 / 3.6, "x"))

    def warnings_for(speed_kmh: float) -> list[str]:
        body = {"train": {"speed_kmh": speed_kmh}, "traffic": {"trains_per_day": 10}}
        return _warnings(assessment_from_request(AssessmentRequest.model_validate(body)), rows=[], contact=[])

    assert not any("wave speed" in w for w in warnings_for(300))
    assert any(w.startswith("train type 'train': 320 km/h is 73 %") for w in warnings_for(320))


def test_a_eurocode_3_curve_with_its_cut_off_over_http(client: TestClient) -> None:
    """Detail category 36 given as amplitudes (half EN 1993-1-9's ranges) with the cut-off at 1e8:
    the damage of the code (tests/test_fatigue_sn.py by hand), and the curve reported with it."""
    ds_d = 36.0 * (2.0 / 5.0) ** (1.0 / 3.0)
    curve = {"amplitude_unit": "MPa", "knee_amplitude": ds_d / 2, "knee_cycles": 5e6, "k1": 3.0, "k2": 5.0}
    cycles = {"ranges": [40.0, 22.0, 10.0], "counts": [1e6, 1e7, 1e8]}
    r = client.post("/v1/fatigue", json={"cycles": cycles, "fatigue": {"curve": {**curve, "cutoff_cycles": 1e8}}})
    assert r.status_code == 200, r.text
    by_hand = 1e6 / (2e6 * (36.0 / 40.0) ** 3) + 1e7 / (5e6 * (ds_d / 22.0) ** 5)
    assert r.json()["damage_per_passage"] == pytest.approx(by_hand, rel=1e-12)
    reported = r.json()["curve"]
    assert reported["cutoff_cycles"] == 1e8 and reported["cutoff_amplitude"] == pytest.approx(14.57 / 2, abs=0.01)
    assert (reported["scatter_tn"], reported["failure_probability"], reported["knee_cycles_at_probability"]) == (
        1.0,
        0.5,
        5e6,
    )
    bad = {"cycles": cycles, "fatigue": {"curve": {**curve, "k2": None, "cutoff_cycles": 1e8}, "miner": "original"}}
    r = client.post("/v1/fatigue", json=bad)
    assert r.status_code == 422 and "the knee is the limit" in r.json()["detail"][0]["msg"], r.text


@pytest.mark.parametrize(
    ("url", "name"),
    [
        ("/v1/simulations/s123/histories?name=contact_force_n&max_point=10", "max_point"),  # misspelled
        ("/v1/simulations/s123/plots/dropper-force.png?dropper=2-1", "dropper"),  # not of one dropper here
        ("/v1/assessments?limit=5&stauts=queued", "stauts"),
        ("/v1/presets?kind=lines", "kind"),  # the kind is a path: /v1/presets/lines
    ],
)
def test_a_query_parameter_the_endpoint_does_not_take_is_422(client: TestClient, url: str, name: str) -> None:
    """It was ignored: a misspelled max_point gave every history at the default resolution."""
    r = client.get(url)
    assert r.status_code == 422, r.text
    (detail,) = r.json()["detail"]
    assert detail["loc"] == ["query", name] and "would be ignored" in detail["msg"], detail
    assert client.get("/v1/assessments?limit=5&status=queued").status_code == 200  # the ones it takes


def test_probes_and_the_docs_pages_take_any_query(client: TestClient) -> None:
    """Infrastructure adds cache-busters; Swagger's OAuth callback carries code and state."""
    for url in ("/health?_=123", "/ready?_=1", "/metrics?_=1", "/docs?x=1", "/docs/oauth2-redirect?code=a&state=b"):
        assert client.get(url).status_code in (200, 503), url
