"""Reliability of the HTTP edge (issue 11): no 500 for bad input, exact errors, strict types,
limits held on the stream, an atomic queue limit, and JSON for anything unexpected."""

from __future__ import annotations

import dataclasses
import json
import logging
import threading
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from pydantic import ValidationError

from fatigue import preset_curve
from models._process import MemberDied
from models.assessment import Assessment, FatigueSetup, TrainType, assess
from models.line import Wire
from models.pantograph import Pantograph, Train
from models.presets import EN50318_LINE, EN50318_PANTOGRAPH
from service.app import create_app
from service.runner import failure_message
from service.settings import Settings
from service.store import JobStore, QueueFull
from service.studies import DaskUnavailable

JSON = {"content-type": "application/json"}
ONE = '{"train":{"speed_kmh":300},"traffic":{"trains_per_day":1}}'


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    app = create_app(Settings(data_dir=tmp_path, max_queue=5), start_runner=False)
    with TestClient(app, raise_server_exceptions=False) as c:
        yield c


def with_line(line: str, train: str = '{"speed_kmh":300}', traffic: str = '{"trains_per_day":1}') -> str:
    return f'{{"line":{line},"train":{train},"traffic":{traffic}}}'


# --- 500s: unexpected errors answer JSON with a request id ------------------------------------


def test_an_unexpected_error_answers_json_500_with_a_request_id_and_logs_it(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    app = create_app(Settings(data_dir=tmp_path), start_runner=False)

    @app.get("/boom")
    def boom() -> None:
        raise KeyError(0)

    with TestClient(app, raise_server_exceptions=False) as c, caplog.at_level(logging.INFO, "dropperlife.http"):
        r = c.get("/boom", headers={"X-Request-ID": "trace-42"})
    assert r.status_code == 500 and r.headers["content-type"] == "application/json"
    assert r.headers["x-request-id"] == "trace-42"
    (detail,) = r.json()["detail"]
    assert detail["type"] == "internal_error" and "trace-42" in detail["msg"] and "KeyError" not in detail["msg"]
    lines = [json.loads(rec.getMessage()) for rec in caplog.records if rec.getMessage().startswith("{")]
    error = next(line for line in lines if line["event"] == "internal_error")
    assert error["request_id"] == "trace-42" and error["error"] == "KeyError: 0" and error["traceback"]
    request = next(line for line in lines if line["event"] == "request")
    assert request["status"] == 500 and request["request_id"] == "trace-42"


def test_every_response_carries_a_request_id(client: TestClient) -> None:
    made = client.get("/health").headers["x-request-id"]
    assert len(made) == 32 and made != client.get("/health").headers["x-request-id"]
    assert client.get("/health", headers={"X-Request-ID": "abc.1-2"}).headers["x-request-id"] == "abc.1-2"
    # a header that is not a plain token is replaced, not echoed into logs and responses
    assert client.get("/health", headers={"X-Request-ID": 'a b"<>'}).headers["x-request-id"] != 'a b"<>'
    assert client.post("/v1/fatigue", content=b"{", headers=JSON).headers["x-request-id"]


# --- items 1-4: what can be known at submission is a 422 naming the field ----------------------


@pytest.mark.parametrize(
    ("body", "loc"),
    [
        (with_line('{"dropper_stiffness_n_m":1e20}'), ["line", "dropper_stiffness_n_m"]),  # item 2
        (with_line('{"dropper_positions_m":[5e-324]}'), ["line", "dropper_positions_m", 0]),  # item 3
        (with_line('{"dropper_positions_m":[1e-300]}'), ["line", "dropper_positions_m", 0]),
        (with_line('{"dropper_positions_m":[10, 10.01]}'), ["line", "dropper_positions_m", 1]),
        (with_line('{"rayleigh_beta_s":1e308}'), ["line", "rayleigh_beta_s"]),  # item 4
        (with_line('{"rayleigh_alpha_1_s":1e308}'), ["line", "rayleigh_alpha_1_s"]),
        (
            with_line('{"messenger":{"tension_n":1e308,"mass_per_length_kg_m":1.07,"bending_stiffness_nm2":1}}'),
            ["line", "messenger", "tension_n"],
        ),
        (
            with_line('{"contact":{"tension_n":2e4,"mass_per_length_kg_m":1e308,"bending_stiffness_nm2":1}}'),
            ["line", "contact", "mass_per_length_kg_m"],
        ),
        (with_line('{"dropper_positions_m":[]}'), ["line", "dropper_positions_m"]),
        (with_line('{"span_length_m":1e9}'), ["line", "span_length_m"]),
        (
            with_line("{}", '{"speed_kmh":300,"pantographs":[{"aero_a_n":1e9}]}'),
            ["train", "pantographs", 0, "aero_a_n"],
        ),
        (  # within every single bound, but the mean uplift at the speed is not a pantograph's
            with_line("{}", '{"speed_kmh":300,"pantographs":[{"aero_a_n":900}]}'),
            ["train", "pantographs", 0],
        ),
        (
            with_line("{}", '{"speed_kmh":300,"pantographs":[{"aero_a_n":-200}]}'),
            ["train", "pantographs", 0],
        ),
        (  # item 4: tiny traffic (the product underflows to 0 passages a year)
            with_line("{}", traffic='{"trains_per_day":1e-200,"days_per_year":1e-200}'),
            ["traffic", "trains_per_day"],
        ),
        (
            '{"traffic":{"types":[{"name":"a","train":{"speed_kmh":300},"trains_per_day":1e-300}],'
            '"days_per_year":1e-300}}',
            ["traffic", "types", 0, "trains_per_day"],
        ),
        (  # item 12: a NaN speed is not told "<= 500"
            with_line("{}", '{"speed_kmh":NaN}'),
            ["train", "speed_kmh"],
        ),
    ],
)
def test_impossible_lines_and_trains_are_422_at_submission(client: TestClient, body: str, loc: list[Any]) -> None:
    r = client.post("/v1/assessments", content=body, headers=JSON)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert any(d["loc"][1:] == loc and d["msg"] for d in detail), detail
    assert client.get("/health").json()["queued"] == 0  # nothing was accepted


def test_a_nan_speed_is_told_it_must_be_finite(client: TestClient) -> None:
    r = client.post("/v1/assessments", content=with_line("{}", '{"speed_kmh":NaN}'), headers=JSON)
    assert "finite" in r.json()["detail"][0]["msg"]


def test_a_study_variant_with_an_impossible_line_is_422_naming_the_variant(client: TestClient) -> None:
    body = {
        "speeds_kmh": [250],
        "variants": [{"name": "stiff", "line": {"dropper_stiffness_n_m": 1e20}}],
        "traffic": {"trains_per_day": 1},
    }
    r = client.post("/v1/studies", json=body)
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"] == ["body", "variants", 0, "line", "dropper_stiffness_n_m"]


def test_a_study_variants_wire_patch_is_checked_field_by_field(client: TestClient) -> None:
    body = {
        "speeds_kmh": [250],
        "variants": [{"name": "slack", "line": {"contact": {"tension_n": -1.0}}}],
        "traffic": {"trains_per_day": 1},
    }
    r = client.post("/v1/studies", json=body)
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"] == ["body", "variants", 0, "line", "contact", "tension_n"]


def test_a_line_without_a_static_state_is_422_not_500(client: TestClient, monkeypatch: pytest.MonkeyPatch) -> None:
    """Whatever makes the static solution fail at submission is the line's fault, said as such."""
    import service.convert

    def unsettled(*_: object) -> None:
        raise RuntimeError("static solution: the slack-dropper set did not settle in 50 iterations")

    monkeypatch.setattr(service.convert, "build_model", unsettled)
    r = client.post("/v1/assessments", content=ONE, headers=JSON)
    assert r.status_code == 422
    (detail,) = r.json()["detail"]
    assert detail["loc"] == ["body", "line"] and "did not settle" in detail["msg"]


def test_the_python_api_names_the_same_fields() -> None:
    with pytest.raises(ValueError, match=r"^dropper_stiffness_n_m: must be <= 1e\+08"):
        dataclasses.replace(EN50318_LINE, dropper_stiffness_n_m=1e20)
    with pytest.raises(ValueError, match=r"^dropper_positions_m\[0\]: .* closer than 0.05 m to a support"):
        dataclasses.replace(EN50318_LINE, dropper_positions_m=(5e-324,))
    with pytest.raises(ValueError, match=r"^rayleigh_beta_s: .*overdamped"):
        dataclasses.replace(EN50318_LINE, rayleigh_beta_s=1e308)
    with pytest.raises(ValueError, match=r"^pantographs\[0\]: the mean uplift"):
        Train.single(300 / 3.6, dataclasses.replace(EN50318_PANTOGRAPH, aero_a_n=900.0))
    curve = FatigueSetup(preset_curve("illustrative-dropper-load-k5"))
    train = TrainType("t", Train.single(300 / 3.6, EN50318_PANTOGRAPH), 1e-200)
    with pytest.raises(ValueError, match=r"^traffic\[0\]\.trains_per_day: .* 0 passages a year"):
        Assessment(line=EN50318_LINE, traffic=(train,), fatigue=curve, days_per_year=1e-200)
    no_droppers = dataclasses.replace(EN50318_LINE, dropper_positions_m=())  # a valid line (bare wires) ...
    train = TrainType("t", Train.single(300 / 3.6, EN50318_PANTOGRAPH), 10.0)
    with pytest.raises(ValueError, match=r"^line\.dropper_positions_m"):  # ... but nothing to assess
        Assessment(line=no_droppers, traffic=(train,), fatigue=curve)


def test_a_job_that_fails_says_why_without_python_text() -> None:
    """What only the simulation can find fails the job with a sentence, never a traceback line."""
    internal = failure_message(KeyError(0), "droppers")
    assert internal.startswith("internal error in the droppers stage") and "KeyError" not in internal
    numeric = failure_message(RuntimeError("contact/slack active set did not settle within one step"), "catenary")
    assert numeric.startswith("the simulation failed in the catenary stage: contact/slack") and "time_step_s" in numeric
    died = failure_message(MemberDied("a member process died (exit code -9: killed, or out of memory)"), "catenary")
    assert died == "a member process died (exit code -9: killed, or out of memory) in the catenary stage"
    physical = failure_message(ValueError("catenary: no dropper is stretched in the static state"), "droppers")
    assert physical == (
        "the input cannot be simulated in the droppers stage: catenary: no dropper is stretched in the static state"
    )
    # a missing cluster is neither the input's fault nor a numerical failure: no time-step hint
    gone = failure_message(DaskUnavailable("no Dask workers connected to tcp://h:8786 within 3 s"), "catenary")
    assert gone.startswith("the job could not run in the catenary stage: no Dask workers connected to tcp://h:8786")
    assert "time_step_s" not in gone and "nothing is wrong with the input" in gone


@pytest.mark.slow
def test_a_one_span_line_is_assessed() -> None:
    """One span: the contact statistics' section is the whole run (it failed inside the job)."""
    line = dataclasses.replace(EN50318_LINE, n_spans=1)
    curve = FatigueSetup(preset_curve("illustrative-dropper-load-k5"))
    train = TrainType("t", Train.single(250 / 3.6, EN50318_PANTOGRAPH), 10.0)
    from models.assessment import Ensemble

    result = assess(Assessment(line=line, traffic=(train,), fatigue=curve, ensemble=Ensemble(members=2, seed=1)))
    assert len(result.ids) == len(line.dropper_positions_m)
    (stats,) = result.contact_statistics()
    assert stats["section_m"] == [0.0, line.span_length_m] and 50.0 < stats["mean_n"] < 250.0


# --- item 14: strict types, duplicate keys, content type ---------------------------------------


@pytest.mark.parametrize(
    ("path", "body", "loc"),
    [
        ("/v1/assessments", '{"train":{"speed_kmh":"300"},"traffic":{"trains_per_day":1}}', ["train", "speed_kmh"]),
        (
            "/v1/assessments",
            '{"train":{"speed_kmh":300},"traffic":{"trains_per_day":"1"}}',
            ["traffic", "trains_per_day"],
        ),
        ("/v1/assessments", '{"train":{"speed_kmh":true},"traffic":{"trains_per_day":1}}', ["train", "speed_kmh"]),
        ("/v1/assessments", with_line('{"system_height_m":true}'), ["line", "system_height_m"]),
        ("/v1/assessments", with_line('{"n_spans":"4"}'), ["line", "n_spans"]),
        ("/v1/assessments", with_line('{"n_spans":4.5}'), ["line", "n_spans"]),
        (
            "/v1/assessments",
            '{"train":{"speed_kmh":300},"traffic":{"trains_per_day":1},"options":{"analysis_spans":["1",2]}}',
            ["options", "analysis_spans", 0],
        ),
        ("/v1/fatigue", '{"force_n":[0,"100",0]}', ["force_n", 1]),
        ("/v1/fatigue", '{"force_n":[0,true,0]}', ["force_n", 1]),
        ("/v1/fatigue", '{"force_n":[0,100,0],"passages_per_train":"2"}', ["passages_per_train"]),
    ],
)
def test_numbers_given_as_strings_or_booleans_are_422(client: TestClient, path: str, body: str, loc: list[Any]) -> None:
    r = client.post(path, content=body, headers=JSON)
    assert r.status_code == 422, r.text
    assert any(d["loc"][1:] == loc for d in r.json()["detail"]), r.json()


def test_pairs_are_still_json_arrays(client: TestClient) -> None:
    body = '{"train":{"speed_kmh":300},"traffic":{"trains_per_day":1},"options":{"analysis_spans":[4,5]}}'
    assert client.post("/v1/assessments", content=body, headers=JSON).status_code == 202


def test_the_python_api_rejects_booleans_as_numbers() -> None:
    with pytest.raises(ValueError, match=r"^tension_n: must be a finite number"):
        Wire(True, 1.0, 100.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^system_height_m"):
        dataclasses.replace(EN50318_LINE, system_height_m=True)
    with pytest.raises(ValueError, match=r"^static_force_n"):
        Pantograph((7.0,), (1e4,), (10.0,), static_force_n=True)  # type: ignore[arg-type]


def test_a_key_given_twice_is_422(client: TestClient) -> None:
    body = '{"train":{"speed_kmh":300},"train":{"speed_kmh":200},"traffic":{"trains_per_day":1}}'
    r = client.post("/v1/assessments", content=body, headers=JSON)
    assert r.status_code == 422
    (detail,) = r.json()["detail"]
    assert detail["loc"] == ["body", "train"] and detail["type"] == "duplicate_key"
    r = client.post("/v1/fatigue", content='{"force_n":[0,100,0],"residue":"half","residue":"drop"}', headers=JSON)
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "residue"]
    # inside a nested object (and a list): the loc is the field's whole path, as for every 422
    nested = {
        "/v1/simulations": (
            '{"line":{"preset":"en50318-2002"},"train":{"speed_kmh":300,"speed_kmh":250}}',
            ["train", "speed_kmh"],
        ),
        "/v1/fatigue": (
            '{"force_n":[0,100,0],"curve":"illustrative-dropper-load-k5",'
            '"mean_stress":{"method":"goodman","method":"gerber"}}',
            ["mean_stress", "method"],
        ),
        "/v1/assessments": (
            '{"traffic":{"types":[{"name":"a"},{"name":"b","name":"c"}]}}',
            ["traffic", "types", 1, "name"],
        ),
    }
    for path, (text, loc) in nested.items():
        r = client.post(path, content=text, headers=JSON)
        assert r.status_code == 422, (path, r.text)
        (detail,) = r.json()["detail"]
        assert detail["loc"] == ["body", *loc] and detail["type"] == "duplicate_key", (path, detail)
    # a body broken past the repeated key (cut off, an integer too long, nested too deep) is still
    # the repeated key's 422, at the key (the whole path needs the rest of the body)
    head = '{"train":{"speed_kmh":300,"speed_kmh":250},"line":'
    for tail in ("", "1" * 5000 + "}", "[" * 100_000):
        r = client.post("/v1/simulations", content=head + tail, headers=JSON)
        assert r.status_code == 422, r.text[:300]
        assert (
            r.json()["detail"][0]["loc"] == ["body", "speed_kmh"] and r.json()["detail"][0]["type"] == "duplicate_key"
        )


@pytest.mark.parametrize(
    ("body", "reason"),
    [
        (b'{"force_n":' + b"[" * 1000 + b"]" * 1000 + b"}", "nested too deeply"),  # was 500
        (b'{"force_n":[0,100,0],"x":"\xff"}', "not UTF-8"),  # was 400, no field
        (b'{"force_n":[0,100,0],"seed":' + b"1" * 5000 + b"}", "4300 digits"),
    ],
)
def test_a_body_json_cannot_read_is_422_at_the_body(client: TestClient, body: bytes, reason: str) -> None:
    for path in ("/v1/fatigue", "/v1/assessments"):
        r = client.post(path, content=body, headers=JSON)
        assert r.status_code == 422, (path, r.status_code)
        (detail,) = r.json()["detail"]
        assert detail["loc"] == ["body"] and reason in detail["msg"]


def test_a_dropper_selection_of_no_dropper_is_422(client: TestClient) -> None:
    base = {"line": {"n_spans": 3}, "train": {"speed_kmh": 250}, "traffic": {"trains_per_day": 10}}
    for droppers, loc in (
        ({"ids": []}, ["body", "options", "droppers", "ids"]),  # was a job that failed with an IndexError
        ({"ids": ["1-1"], "spans": [2, 3]}, ["body", "options", "droppers"]),
    ):
        r = client.post("/v1/assessments", json={**base, "options": {"droppers": droppers}})
        assert r.status_code == 422, droppers
        assert r.json()["detail"][0]["loc"] == loc


def test_a_study_within_the_passage_limit_and_keeping_its_droppers(client: TestClient) -> None:
    study = {
        "line": {"n_spans": 3},
        "speeds_kmh": [200, 210, 220, 230, 240, 250, 260, 270, 280],
        "traffic": {"trains_per_day": 50},
        "options": {"droppers": {"spans": [2, 2]}, "ensemble": {"members": 64}},
    }
    r = client.post("/v1/studies", json=study)  # 9 x 64 = 576 passages > 512 (was accepted)
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "speeds_kmh"]
    assert "576 simulated passages" in r.json()["detail"][0]["msg"]
    variant = {"name": "v", "line": {"dropper_positions_m": [5, 17.5, 30, 42.5, 55]}}
    r = client.post(
        "/v1/studies",
        json={**study, "speeds_kmh": [230], "options": {"droppers": {"spans": [2, 2]}, "ensemble": {"members": 2}},
              "variants": [variant]},
    )  # fmt: skip
    assert r.status_code == 422  # was accepted, then failed with numpy's text
    assert r.json()["detail"][0]["loc"] == ["body", "variants", 0, "line"]


@pytest.mark.parametrize("content_type", ["text/plain", "application/x-www-form-urlencoded", None])
def test_a_body_that_is_not_declared_json_is_415(client: TestClient, content_type: str | None) -> None:
    headers = {} if content_type is None else {"content-type": content_type}
    r = client.post("/v1/fatigue", content=b'{"force_n":[0,100,0]}', headers=headers)
    assert r.status_code == 415
    assert r.json()["detail"][0]["loc"] == ["header", "content-type"]
    assert client.post("/v1/fatigue", content=b'{"force_n":[0,100,0]}', headers=JSON).status_code == 200
    assert (
        client.post(
            "/v1/fatigue", content=b'{"force_n":[0,100,0]}', headers={"content-type": "application/json; charset=utf-8"}
        ).status_code
        == 200
    )


# --- item 15: the body limit holds on the stream ----------------------------------------------


def test_a_chunked_body_past_the_limit_is_413(tmp_path: Path) -> None:
    app = create_app(Settings(data_dir=tmp_path, max_request_bytes=4096), start_runner=False)

    def chunks() -> Iterator[bytes]:  # no Content-Length: httpx sends it chunked
        yield b'{"force_n":['
        for _ in range(100):
            yield b"80.0," * 200
        yield b"80.0]}"

    with TestClient(app) as c:
        r = c.post("/v1/fatigue", content=chunks(), headers=JSON)
        assert "content-length" not in {k.lower() for k in r.request.headers}
        assert r.status_code == 413
        (detail,) = r.json()["detail"]
        assert detail["type"] == "limit_exceeded" and "4096" in detail["msg"]
        small = c.post("/v1/fatigue", content=iter([b'{"force_n":', b"[0,100,0]}"]), headers=JSON)
        assert small.status_code == 200


def test_the_server_stops_reading_a_body_at_the_limit(tmp_path: Path) -> None:
    """At the ASGI level (a test client buffers the whole body): the app asks for no more body
    messages once the limit is passed, and answers 413."""
    import asyncio

    app = create_app(Settings(data_dir=tmp_path, max_request_bytes=4096), start_runner=False)
    scope = {
        "type": "http",
        "asgi": {"version": "3.0"},
        "http_version": "1.1",
        "method": "POST",
        "scheme": "http",
        "path": "/v1/fatigue",
        "raw_path": b"/v1/fatigue",
        "query_string": b"",
        "root_path": "",
        "headers": [(b"content-type", b"application/json"), (b"transfer-encoding", b"chunked")],
        "client": ("test", 1),
        "server": ("test", 80),
    }
    pulled = 0
    sent: list[dict[str, Any]] = []

    async def receive() -> dict[str, Any]:
        nonlocal pulled
        pulled += 1
        return {"type": "http.request", "body": b"80.0," * 200, "more_body": pulled < 10_000}

    async def send(message: dict[str, Any]) -> None:
        sent.append(message)

    asyncio.run(app(scope, receive, send))  # type: ignore[arg-type]
    assert sent[0]["status"] == 413
    assert pulled == 5  # 4 x 1000 bytes are within 4096, the fifth passes it


# --- item 9: the queue limit is one transaction -----------------------------------------------


def test_concurrent_submissions_never_pass_the_queue_limit(tmp_path: Path) -> None:
    store = JobStore(tmp_path)
    start = threading.Barrier(10)

    def submit(i: int) -> str:
        start.wait()
        try:
            store.submit(f"a{i}", "assessment", "{}", f"hash{i}", max_queued=3)
        except QueueFull:
            return "full"
        return "queued"

    with ThreadPoolExecutor(10) as pool:
        outcomes = list(pool.map(submit, range(10)))
    assert outcomes.count("queued") == 3 and store.count("queued") == 3
    # the same request again is its existing job, not a new one, even with the queue full
    i = outcomes.index("queued")
    job, created = store.submit("other", "assessment", "{}", f"hash{i}", max_queued=3)
    assert not created and job.id == f"a{i}"
    with pytest.raises(QueueFull):
        store.submit("new", "assessment", "{}", "another", max_queued=3)


def test_ten_simultaneous_http_submits_against_a_limit_of_3(tmp_path: Path) -> None:
    app = create_app(Settings(data_dir=tmp_path, max_queue=3), start_runner=False)
    with TestClient(app) as c:
        bodies = [{"train": {"speed_kmh": 200 + i}, "traffic": {"trains_per_day": 1}} for i in range(10)]
        with ThreadPoolExecutor(10) as pool:
            codes = list(pool.map(lambda b: c.post("/v1/assessments", json=b).status_code, bodies))
        assert sorted(codes) == [202] * 3 + [429] * 7
        assert c.get("/health").json()["queued"] == 3


# --- item 16: the rules the service applies are in the published schema -----------------------

HISTORY = [0.0, 100.0, 0.0]
FAT = "FatigueRequest"
TRAIN = {"speed_kmh": 300}
MIX = {"types": [{"name": "a", "train": TRAIN, "trains_per_day": 1}]}
SIM = "SimulationRequest"
WIRE = {"tension_n": 16000.0, "mass_per_length_kg_m": 1.07, "bending_stiffness_nm2": 131.7}
FULL_LINE = {
    "n_spans": 4,
    "span_length_m": 60.0,
    "dropper_positions_m": [4.5 + 6.375 * i for i in range(9)],
    "system_height_m": 1.2,
    "messenger": WIRE,
    "contact": {**WIRE, "tension_n": 20000.0, "mass_per_length_kg_m": 1.35},
}
SPLIT = {"aero_location": "split", "aero_split": [0.5, 0.5], "aero_a_n": 10.0}
STRESS = {"curve": "illustrative-dropper-wire-stress-k5"}
CUSTOM = {"amplitude_unit": "N", "knee_amplitude": 20.0, "knee_cycles": 2e6, "k1": 5.0}


@pytest.mark.parametrize(
    ("path", "name", "body", "accepted"),
    [
        ("/v1/fatigue", FAT, {"force_n": HISTORY}, True),
        ("/v1/fatigue", FAT, {"cycles": {"ranges": [1.0], "counts": [1.0]}}, True),
        ("/v1/fatigue", FAT, {"force_n": HISTORY, "cycles": {"ranges": [1.0], "counts": [1.0]}}, False),
        ("/v1/fatigue", FAT, {}, False),
        ("/v1/fatigue", FAT, {"force_n": HISTORY, "fatigue": {"mean_stress": {"ultimate": 300}}}, False),
        (
            "/v1/fatigue",
            "FatigueRequest",
            {"force_n": HISTORY, "fatigue": {"mean_stress": {"method": "gerber"}}},
            False,
        ),
        (
            "/v1/fatigue",
            "FatigueRequest",
            {"force_n": HISTORY, "fatigue": {"mean_stress": {"method": "gerber", "ultimate": 300}}},
            True,
        ),
        (
            "/v1/fatigue",
            "FatigueRequest",
            {"force_n": HISTORY, "fatigue": {"mean_stress": {"method": "walker"}}},
            False,
        ),
        (
            "/v1/fatigue",
            "FatigueRequest",
            {"force_n": HISTORY, "fatigue": {"mean_stress": {"method": "swt", "walker_gamma": 0.5}}},
            False,
        ),
        ("/v1/fatigue", FAT, {"force_n": HISTORY, "traffic": {"trains_per_day": 5e-324}}, False),
        ("/v1/assessments", "AssessmentRequest", {"train": TRAIN, "traffic": {"trains_per_day": 1}}, True),
        ("/v1/assessments", "AssessmentRequest", {"traffic": MIX}, True),
        ("/v1/assessments", "AssessmentRequest", {"train": TRAIN, "traffic": MIX}, False),
        ("/v1/assessments", "AssessmentRequest", {"traffic": {"trains_per_day": 1}}, False),
        ("/v1/assessments", "AssessmentRequest", {"train": TRAIN, "traffic": {"days_per_year": 300}}, False),
        ("/v1/assessments", "AssessmentRequest", {"train": TRAIN, "traffic": {"trains_per_day": 1e-300}}, False),
        # rules stated since the positive-mode fuzzing of the last step
        ("/v1/fatigue", FAT, {"force_n": HISTORY, "traffic": {"trains_per_day": 1e5}}, False),
        ("/v1/fatigue", FAT, {"force_n": HISTORY, "passages_per_train": 2}, False),
        ("/v1/fatigue", FAT, {"force_n": HISTORY, "passages_per_train": 2, "traffic": {"trains_per_day": 1}}, True),
        ("/v1/fatigue", FAT, {"force_n": HISTORY, "passages_per_train": 2.0, "traffic": {"trains_per_day": 1}}, True),
        ("/v1/fatigue", FAT, {"force_n": HISTORY, "passages_per_train": 2.5, "traffic": {"trains_per_day": 1}}, False),
        ("/v1/fatigue", FAT, {"force_n": [0.0, 1e7, 0.0]}, False),
        ("/v1/fatigue", FAT, {"cycles": {"ranges": [-1.0], "counts": [1.0]}}, False),
        ("/v1/fatigue", FAT, {"cycles": {"ranges": [1.0], "counts": [1.0]}, "residue": "half"}, False),
        ("/v1/fatigue", FAT, {"cycles": {"ranges": [1.0], "counts": [1.0]}, "moment_nm": [0.0]}, False),
        ("/v1/fatigue", FAT, {"force_n": HISTORY, "moment_nm": [0.0, 1.0, 0.0]}, False),
        ("/v1/fatigue", FAT, {"force_n": HISTORY, "moment_nm": [0.0, 1.0, 0.0], "fatigue": STRESS}, True),
        (
            "/v1/fatigue",
            FAT,
            {"force_n": HISTORY, "moment_nm": [0.0, 1.0, 0.0], "fatigue": {**STRESS, "section": {"bending": "none"}}},
            False,
        ),
        ("/v1/fatigue", FAT, {"force_n": HISTORY, "fatigue": {"section": {"area_mm2": 10.0}}}, False),
        ("/v1/fatigue", FAT, {"force_n": HISTORY, "fatigue": {**STRESS, "section": {"area_mm2": 10.0}}}, True),
        ("/v1/fatigue", FAT, {"force_n": HISTORY, "fatigue": {"curve": {**CUSTOM, "knee_cycles": 1e-32}}}, False),
        ("/v1/fatigue", FAT, {"force_n": HISTORY, "fatigue": {"curve": CUSTOM}}, True),
        ("/v1/simulations", SIM, {"train": {**TRAIN, "pantographs": [{"aero_split": [0.5, 0.5]}]}}, False),
        ("/v1/simulations", SIM, {"train": {**TRAIN, "pantographs": [{"aero_location": "split"}]}}, False),
        ("/v1/simulations", SIM, {"train": {**TRAIN, "pantographs": [SPLIT]}}, True),
        ("/v1/simulations", SIM, {"train": {**TRAIN, "pantographs": [{**SPLIT, "aero_split": [1.0]}]}}, False),
        (
            "/v1/simulations",
            SIM,
            {"train": {**TRAIN, "pantographs": [{**SPLIT, "model": "illustrative-3-mass", "aero_split": [0, 0, 1]}]}},
            True,
        ),
        ("/v1/simulations", SIM, {"train": TRAIN, "line": {"anchor_spans": 2.0}}, True),
        ("/v1/simulations", SIM, {"train": TRAIN, "line": {"anchor_spans": 6.0}}, False),
        ("/v1/simulations", SIM, {"train": TRAIN, "line": {"anchor_spans": 1.5}}, False),
        ("/v1/simulations", SIM, {"train": TRAIN, "line": {"anchor_spans": "1"}}, False),
        ("/v1/simulations", SIM, {"train": TRAIN, "line": {"anchor_spans": True}}, False),
        ("/v1/simulations", SIM, {"train": TRAIN, "options": {"analysis_spans": [5.0, 6.0]}}, True),
        ("/v1/simulations", SIM, {"train": TRAIN, "line": {"preset": None, "n_spans": 4}}, False),
        ("/v1/simulations", SIM, {"train": TRAIN, "line": {**FULL_LINE, "preset": None}}, True),
        ("/v1/simulations", SIM, {"train": TRAIN, "line": {**FULL_LINE, "preset": None, "n_spans": None}}, False),
    ],
)
def test_the_schema_states_the_rules_the_service_applies(
    client: TestClient, path: str, name: str, body: dict[str, Any], accepted: bool
) -> None:
    """Cross-field rules (force_n xor cycles, one train xor a mix, ultimate only with Goodman and
    Gerber, least traffic) are in the OpenAPI document, so a client validating against it
    learns what the server will answer."""
    import jsonschema_rs

    components = client.get("/openapi.json").json()["components"]
    validator = jsonschema_rs.validator_for({"$ref": f"#/components/schemas/{name}", "components": components})
    assert validator.is_valid(body) is accepted
    status = client.post(path, json=body).status_code
    assert (status < 300) is accepted, status


def test_the_schema_has_only_json_schema_keywords(client: TestClient) -> None:
    """A pydantic constraint it cannot translate (a bound on an integer after a validator, inside
    a union) lands in the document as 'ge' or 'le', which no client reads: the bound is then
    unstated. Every bound must be a JSON Schema keyword (minimum, maximum, ...)."""
    foreign = {"ge", "le", "gt", "lt", "strict", "multiple_of", "allow_inf_nan"}
    found: list[str] = []

    def walk(node: Any, path: str) -> None:
        if isinstance(node, dict):
            for key, value in node.items():
                if key in foreign and not path.endswith("/properties"):
                    found.append(f"{path}/{key}")
                walk(value, f"{path}/{key}")
        elif isinstance(node, list):
            for i, value in enumerate(node):
                walk(value, f"{path}/{i}")

    walk(client.get("/openapi.json").json(), "")
    assert not found


def test_every_error_has_the_one_shape(tmp_path: Path) -> None:
    """404, 405, 409, 401, 403, 413, 415, 422 and 429 all answer {"detail": [{loc, msg, type}]}."""
    app = create_app(
        Settings(data_dir=tmp_path, max_queue=1, api_keys=["k"], max_request_bytes=4096), start_runner=False
    )
    key = {"X-API-Key": "k"}
    with TestClient(app) as c:
        job = c.post("/v1/assessments", content=ONE, headers={**JSON, **key}).json()["id"]
        answers = {
            404: c.get("/v1/assessments/nope"),
            405: c.put("/v1/assessments", headers=key),
            409: c.get(f"/v1/assessments/{job}/droppers"),
            401: c.post("/v1/assessments", content=ONE, headers=JSON),
            403: c.post("/v1/assessments", content=ONE, headers={**JSON, "X-API-Key": "bad"}),
            413: c.post("/v1/fatigue", content=b"[" + b"0," * 4096 + b"0]", headers={**JSON, **key}),
            415: c.post("/v1/fatigue", content=b"{}", headers=key),
            422: c.post("/v1/fatigue", content=b"{}", headers={**JSON, **key}),
            429: c.post("/v1/assessments", content=with_line("{}", '{"speed_kmh":250}'), headers={**JSON, **key}),
        }
    for status, r in answers.items():
        assert r.status_code == status, (status, r.text)
        detail = r.json()["detail"]
        assert isinstance(detail, list) and detail, (status, detail)
        assert all(isinstance(d["loc"], list) and d["msg"] and d["type"] for d in detail), (status, detail)
    assert answers[429].headers["retry-after"] == "30" and answers[401].headers["www-authenticate"] == "ApiKey"


def test_the_schemas_curve_names_are_the_presets() -> None:
    from typing import get_args

    from fatigue import PRESET_CURVES
    from service.schemas import CurvePreset

    assert set(get_args(CurvePreset)) == set(PRESET_CURVES)


def test_the_schemas_pantograph_mass_counts_are_the_presets() -> None:
    from service.convert import PANTOGRAPH_PRESETS as MODELS
    from service.schemas import PANTOGRAPH_PRESET_MASSES, PANTOGRAPH_PRESETS

    assert {n: len(MODELS[n].masses_kg) for n in PANTOGRAPH_PRESETS} == dict(
        zip(PANTOGRAPH_PRESETS, PANTOGRAPH_PRESET_MASSES, strict=True)
    )


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        (
            {"force_n": HISTORY, "fatigue": {"curve": {**CUSTOM, "scatter_tn": 1e300}}},
            [(["body", "fatigue", "curve", "scatter_tn"], "less_than_equal")],
        ),
        ({"force_n": HISTORY, "fatigue": {"curve": "bogus"}}, [(["body", "fatigue", "curve"], "literal_error")]),
        (
            {"force_n": HISTORY, "fatigue": {"curve": 5}},
            [(["body", "fatigue", "curve"], "literal_error"), (["body", "fatigue", "curve"], "model_attributes_type")],
        ),
    ],
)
def test_union_errors_name_the_field_not_the_branch(
    client: TestClient, body: dict[str, Any], expected: list[tuple[list[Any], str]]
) -> None:
    """pydantic reports a union's every branch, labelled ("literal['...']", "CustomCurveSpec"):
    the answer gives field paths, and only the branches that fit what was sent."""
    r = client.post("/v1/fatigue", json=body)
    assert r.status_code == 422
    assert sorted((d["loc"], d["type"]) for d in r.json()["detail"]) == sorted(expected)


def test_a_validators_reason_reads_without_pydantics_prefix(client: TestClient) -> None:
    body = {"train": TRAIN, "traffic": {"types": [{"name": "a\u200bb", "train": TRAIN, "trains_per_day": 1}]}}
    r = client.post("/v1/assessments", json=body)
    assert r.status_code == 422
    (detail,) = r.json()["detail"]
    assert detail["loc"] == ["body", "traffic", "types", 0, "name"]
    assert detail["msg"].startswith("must hold a visible character"), detail


def test_an_array_of_bad_values_lists_the_first_hundred_and_counts_the_rest(client: TestClient) -> None:
    """One error per element had no bound: a 6 MB array of strings answered 140 MB in 38 s."""
    r = client.post("/v1/fatigue", json={"force_n": ["a"] * 150, "moment_nm": [-1e300] * 9_000})
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert [d["loc"] for d in detail[:100]] == [["body", "force_n", i] for i in range(100)]
    assert detail[100]["loc"] == ["body"] and detail[100]["type"] == "too_many_errors" and len(detail) == 101
    assert "9150 in all" in detail[100]["msg"], detail[100]


@pytest.mark.parametrize("junk", ["a", None, True])
def test_a_long_array_of_what_is_no_number_is_one_error_with_its_count(client: TestClient, junk: object) -> None:
    """Refused before pydantic makes an error object per item in the event loop (1M strings held
    every other request 8 s); the array's numbers and its length are what the message counts."""
    history = [80.0] * 20_000
    history[5] = history[7] = junk  # type: ignore[call-overload]
    r = client.post("/v1/fatigue", json={"force_n": history})
    assert r.status_code == 422
    (detail,) = r.json()["detail"]
    assert detail["loc"] == ["body", "force_n", 5] and "2 of its items are not" in detail["msg"], detail
    # an object of that many entries likewise (in_service.consumed_damage was one error per entry)
    damage: dict[str, object] = {f"{k}-1": 0.1 for k in range(20_000)}
    damage["7-1"] = "x"
    body = {"train": TRAIN, "traffic": {"trains_per_day": 1}, "in_service": {"consumed_damage": damage}}
    r = client.post("/v1/assessments", json=body)
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "in_service", "consumed_damage", "7-1"]
    raw = b'{"force_n": [' + b"80.0, " * 20_000 + b"NaN]}"  # Python's JSON reads NaN: not finite
    r = client.post("/v1/fatigue", content=raw, headers={"content-type": "application/json"})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "force_n", 20_000], r.text


def test_union_errors_on_the_line_and_pantograph() -> None:
    from service.middleware import validation_details
    from service.schemas import SimulationRequest

    def details(body: dict[str, Any]) -> list[tuple[list[Any], str]]:
        try:
            SimulationRequest.model_validate_json(json.dumps(body))
        except ValidationError as e:
            return [(d["loc"], d["type"]) for d in validation_details(e.errors())]
        raise AssertionError("accepted")

    assert details({"train": TRAIN, "line": {"mw_support_stiffness_n_m": 1e20}}) == [
        (["line", "mw_support_stiffness_n_m"], "less_than_equal")
    ]
    custom = {"masses_kg": [1.0], "stiffnesses_n_m": [-1.0], "dampings_n_s_m": [1.0]}
    assert details({"train": {**TRAIN, "pantographs": [{"model": custom}]}}) == [
        (["train", "pantographs", 0, "model", "stiffnesses_n_m", 0], "greater_than_equal")
    ]


@pytest.mark.parametrize("n_spans", [1e18, 10**18, 1001])
def test_a_huge_span_count_is_422_not_a_line_that_fills_the_memory(client: TestClient, n_spans: float) -> None:
    """Found by the long fuzz run: 1e18 spans (an integer to JSON Schema) built the line's layout
    span by span and the server answered 500 (MemoryError)."""
    body = {"line": {"n_spans": n_spans}, "train": TRAIN, "traffic": {"trains_per_day": 1}}
    r = client.post("/v1/assessments", json=body)
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "line", "n_spans"], r.text
    with pytest.raises(ValueError, match=r"^n_spans: must be <= 1000"):
        dataclasses.replace(EN50318_LINE, n_spans=int(n_spans))


@pytest.mark.parametrize(
    ("names", "loc"),
    [
        (["é", "e\u0301"], ["body", "traffic", "types", 1, "name"]),  # the same name, NFC and NFD
        (["a", "a "], ["body", "traffic", "types", 1, "name"]),  # the same name, a trailing space
        (["   "], ["body", "traffic", "types", 0, "name"]),
        (["a\nb"], ["body", "traffic", "types", 0, "name"]),
        (["a\x00"], ["body", "traffic", "types", 0, "name"]),
    ],
)
def test_train_type_names_that_look_alike_or_hold_control_characters_are_422(
    client: TestClient, names: list[str], loc: list[object]
) -> None:
    types = [{"name": n, "trains_per_day": 10, "train": {"speed_kmh": 250}} for n in names]
    r = client.post("/v1/assessments", json={"line": {"n_spans": 3}, "traffic": {"types": types}})
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"] == loc


def test_a_speed_at_the_contact_wires_wave_speed_is_422_at_the_speed(client: TestClient) -> None:
    """438.2 km/h on the EN 50318 line (sqrt(20 kN / 1.35 kg/m)): a simulation, an assessment
    (its one train, a mix's type whose drawn members reach it) and a study speed (on the base
    line, and on a softer variant whose wave speed is lower, 379.5 km/h) answer 422 at the field
    the user sent in km/h; they were accepted and ran to unbounded uplift before."""
    pantographs = [{"model": "en50318-2002", "position_m": 0}]
    line = {"preset": "en50318-2002"}
    curve = {"curve": "illustrative-dropper-load-k5"}
    soft = [{"name": "soft", "line": {"contact": {"tension_n": 15000}}}]

    def study(speeds_kmh: list[float], variants: list[dict[str, Any]] | None = None) -> dict[str, Any]:
        body = {"line": line, "train": {"pantographs": [{"model": "en50318-2002"}]}, "speeds_kmh": speeds_kmh}
        return {**body, "traffic": {"trains_per_day": 9}, **({"variants": variants} if variants else {})}

    cases = [
        (
            "/v1/simulations",
            {"line": line, "train": {"speed_kmh": 450, "pantographs": pantographs}},
            ["train", "speed_kmh"],
        ),
        (
            "/v1/assessments",
            {
                "line": line,
                "train": {"speed_kmh": 450, "pantographs": pantographs},
                "traffic": {"trains_per_day": 9},
                "fatigue": curve,
            },
            ["train", "speed_kmh"],
        ),
        (
            "/v1/assessments",
            {
                "line": line,
                "traffic": {
                    "types": [
                        {"name": "a", "trains_per_day": 1, "train": {"speed_kmh": 300, "pantographs": pantographs}},
                        {
                            "name": "b",
                            "trains_per_day": 1,
                            "train": {"speed_kmh": 437, "speed_sigma_kmh": 5, "pantographs": pantographs},
                        },
                    ]
                },
                "fatigue": curve,
            },
            ["traffic", "types", 1, "train", "speed_sigma_kmh"],
        ),
        ("/v1/studies", study([300, 450]), ["speeds_kmh", 1]),
        ("/v1/studies", study([300, 400], soft), ["speeds_kmh", 1]),
        # a study speed just below it whose members' drawn speeds (the default scatter) reach it
        ("/v1/studies", study([300, 378], soft), ["speeds_kmh", 1]),
    ]
    for path, body, loc in cases:
        r = client.post(path, json=body)
        assert r.status_code == 422, (path, r.text)
        (detail,) = r.json()["detail"]
        assert detail["loc"] == ["body", *loc], (path, detail)
        assert "% of the contact wire's wave speed sqrt(T / rho)" in detail["msg"], detail
    assert "on variant 'soft'" in detail["msg"] and "379.5 km/h" in detail["msg"]
