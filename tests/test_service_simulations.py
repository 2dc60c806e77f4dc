"""/v1/simulations in process: submit, run the worker entry here (what a job worker does),
finish, and read the statistics, histories (JSON, CSV, NPZ) and plot back."""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from models.simulation import run_simulation
from service.app import create_app
from service.convert import simulation_from_request
from service.runner import JobCancelled, _handlers
from service.schemas import EXAMPLE_SIMULATION, SimulationRequest
from service.settings import Settings
from service.simulations import run_simulation_job
from service.store import JobStore

TWO = {
    "line": {"n_spans": 4},
    "train": {
        "speed_kmh": 250,
        "pantographs": [{"model": "en50318-2002"}, {"model": "en50318-2002", "position_m": 60}],
    },
    "options": {"sections_m": [[60, 180], [130, 170]], "histories": True},
}
"""Two pantographs on a 4-span line; the second section holds no support (its uplift is null)."""


class Quiet:
    def __init__(self) -> None:
        self.stages: list[tuple[str, float]] = []

    def report(self, stage: str, fraction: float) -> None:
        self.stages.append((stage, fraction))


def run_here(app: Any, job: str) -> Quiet:
    """Claim the job, run the worker entry in this process, finish it."""
    store: JobStore = app.state.store
    attempt = store.claim(job)
    record = store.get(job)
    assert attempt is not None and record is not None
    progress = Quiet()
    summary = run_simulation_job(store, record, progress)
    assert store.finish(job, attempt, "succeeded", summary=summary)
    return progress


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[TestClient, str, Quiet]]:
    app = create_app(Settings(data_dir=tmp_path_factory.mktemp("simulations")), start_runner=False)
    with TestClient(app) as c:
        r = c.post("/v1/simulations", json=TWO)
        assert r.status_code == 202, r.text
        job = r.json()["id"]
        assert r.headers["location"] == f"/v1/simulations/{job}"
        progress = run_here(app, job)
        yield c, job, progress


def test_a_listed_simulation_has_the_links_of_the_job_itself(finished: tuple[TestClient, str, Quiet]) -> None:
    c, job, _ = finished
    own = c.get(f"/v1/simulations/{job}").json()["links"]
    assert {"support_uplift_csv", "dropper_force_plot"} <= set(own)
    (item,) = [i for i in c.get("/v1/simulations").json()["items"] if i["id"] == job]
    assert item["links"] == own and item["summary"] is None  # was the contact-force plot only


def read_csv(text: str) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(text)))


def number(text: str) -> float | None:
    return None if text == "" else float(text)


def test_the_statistics_are_the_python_functions(finished: tuple[TestClient, str, Quiet]) -> None:
    c, job, progress = finished
    body = c.get(f"/v1/simulations/{job}").json()
    assert body["status"] == "succeeded"
    summary = body["summary"]
    sim = simulation_from_request(SimulationRequest.model_validate(TWO))
    direct = run_simulation(sim.line, sim.train, sim.settings, [(60.0, 180.0), (130.0, 170.0)])
    expected = direct.table()
    for row in expected:
        if row["section_m"] == [130.0, 170.0]:
            assert np.isnan(row["uplift_max_mm"]) and np.isnan(row["uplift_passage_max_mm"])  # type: ignore[arg-type]
            row["uplift_max_mm"] = row["uplift_passage_max_mm"] = None  # no support in the section: JSON null
    assert summary["statistics"] == expected  # exact: the same run, floats round-trip through JSON
    assert [(s["pantograph"], s["section_m"]) for s in summary["statistics"]] == [
        (0, [60.0, 180.0]),
        (0, [130.0, 170.0]),
        (1, [60.0, 180.0]),
        (1, [130.0, 170.0]),
    ]
    assert summary["n_supports"] == 5 and summary["n_droppers"] == 36 and summary["executor"] == "local"
    assert summary["histories"] == ["contact-force", "support-uplift", "dropper-force", "clamp-motion"]
    assert summary["n_steps"] == direct.catenary.time_s.size
    assert any("no support lies in the section" in w for w in summary["warnings"])
    assert not any("the filter's edge" in w for w in summary["warnings"])  # 60 m from the records' ends
    assert set(body["links"]) >= {"histories", "arrays", "contact_force_plot", "dropper_force_csv"}
    fractions = [f for stage, f in progress.stages if stage == "catenary"]
    assert fractions[0] == 0.0 and max(fractions) > 0.5  # progress reported during the time stepping
    assert progress.stages[-1] == ("storing", 1.0)


def test_a_section_at_the_end_of_the_contact_record_is_warned_of() -> None:
    """The ideal filter takes the record as periodic: a section ending where the record does
    reads the record's start wrapped into its end (3.4 N on the maximum, measured)."""
    from models.simulation import run_simulation
    from service.convert import simulation_from_request
    from service.simulations import summary_of

    body = {"line": {"n_spans": 4}, "train": {"speed_kmh": 250}, "options": {"sections_m": [[60, 180], [200, 240]]}}
    sim = simulation_from_request(SimulationRequest.model_validate(body))
    result = run_simulation(sim.line, sim.train, sim.settings, sim.sections_m, force_filter=sim.force_filter)
    warnings = summary_of(sim, result, histories=False, executor="local")["warnings"]
    edges = [w.split(":")[0] for w in warnings if "the filter's edge reaches into it" in w]
    assert edges == ["pantograph 0, section 200-240 m"], warnings


@pytest.mark.parametrize("name", ["contact-force", "support-uplift", "dropper-force", "clamp-motion"])
def test_each_history_as_csv_equals_the_json_arrays(finished: tuple[TestClient, str, Quiet], name: str) -> None:
    c, job, _ = finished
    got = c.get(f"/v1/simulations/{job}/histories", params={"name": name, "max_points": 200_000}).json()
    assert got["step"] == 1 and list(got["histories"]) == [name]
    columns = got["histories"][name]
    r = c.get(f"/v1/simulations/{job}/histories/{name}.csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    assert f'filename="{job}-{name}.csv"' in r.headers["content-disposition"]
    rows = read_csv(r.text)
    assert list(rows[0]) == ["time_s", *columns]
    assert len(rows) == len(got["time_s"])
    assert [float(row["time_s"]) for row in rows] == got["time_s"]
    for key, values in columns.items():
        assert [number(row[key]) for row in rows] == values, key  # exact: full precision both ways
    first = next(iter(columns))
    expected_first = {
        "contact-force": "position_m.pantograph_0",
        "support-uplift": "uplift_m.support_0",
        "dropper-force": "force_n.1-1",
        "clamp-motion": "mw_height_m.1-1",
    }
    assert first == expected_first[name]
    if name == "contact-force":
        trailing = columns["contact_force_n.pantograph_1"]
        assert trailing[0] is None and rows[0]["contact_force_n.pantograph_1"] == ""  # not yet on the wire
        assert len(columns) == 4
    if name == "dropper-force":
        assert len(columns) == 36 and len(got["droppers"]) == 36
        assert got["droppers"][0] == {"id": "1-1", "span": 1, "x_m": got["droppers"][0]["x_m"]}


def test_the_json_histories_are_decimated_to_max_points(finished: tuple[TestClient, str, Quiet]) -> None:
    c, job, _ = finished
    full = c.get(f"/v1/simulations/{job}/histories", params={"max_points": 200_000}).json()
    n = len(full["time_s"])
    r = c.get(f"/v1/simulations/{job}/histories", params={"max_points": 100})
    small = r.json()
    assert small["step"] == -(-n // 100) and len(small["time_s"]) <= 100
    assert small["time_s"] == full["time_s"][:: small["step"]]
    assert set(small["histories"]) == {"contact-force", "support-uplift", "dropper-force", "clamp-motion"}
    assert (
        small["histories"]["support-uplift"]["uplift_m.support_2"]
        == (full["histories"]["support-uplift"]["uplift_m.support_2"][:: small["step"]])
    )
    assert [s["x_m"] for s in small["supports"]] == [0.0, 60.0, 120.0, 180.0, 240.0]
    default = c.get(f"/v1/simulations/{job}/histories").json()  # options.max_points, 2000
    assert len(default["time_s"]) <= 2000 and default["step"] == -(-n // 2000)
    again = c.get(
        f"/v1/simulations/{job}/histories", params={"max_points": 100}, headers={"If-None-Match": r.headers["etag"]}
    )
    assert again.status_code == 304
    # another resolution is another answer: the tag of 100 points does not validate it (it did)
    other = c.get(f"/v1/simulations/{job}/histories", headers={"If-None-Match": r.headers["etag"]})
    assert other.status_code == 200 and other.headers["etag"] != r.headers["etag"]
    assert c.get(f"/v1/simulations/{job}/histories", params={"max_points": 5}).status_code == 422
    assert c.get(f"/v1/simulations/{job}/histories", params={"name": "nonsense"}).status_code == 422
    # the points are samples and lose the peaks between them; the envelope keeps every bucket's extremes
    assert small["envelopes"] is None
    enveloped = c.get(f"/v1/simulations/{job}/histories", params={"max_points": 100, "envelope": "true"}).json()
    assert enveloped["histories"] == small["histories"] and enveloped["time_s"] == small["time_s"]
    step = small["step"]
    for name, columns in full["histories"].items():
        for column, values in columns.items():
            env = enveloped["envelopes"][name][column]
            for i in range(len(small["time_s"])):
                bucket = [v for v in values[i * step : (i + 1) * step] if v is not None]
                assert (env["min"][i], env["max"][i]) == ((min(bucket), max(bucket)) if bucket else (None, None))
    force = full["histories"]["dropper-force"]
    lost = max(max(v) - max(small["histories"]["dropper-force"][k]) for k, v in force.items())
    assert lost > 1.0  # newtons of a dropper's peak the samples alone miss at 100 points


def test_the_arrays_as_npz_and_the_plot(finished: tuple[TestClient, str, Quiet]) -> None:
    c, job, _ = finished
    r = c.get(f"/v1/simulations/{job}/arrays.npz")
    assert r.status_code == 200
    with np.load(io.BytesIO(r.content)) as arrays:
        n = arrays["time_s"].size
        assert arrays["contact_force_n"].shape == (2, n) and arrays["pantograph_position_m"].shape == (2, n)
        assert arrays["support_uplift_m"].shape == (5, n)
        assert arrays["dropper_force_n"].shape == arrays["mw_velocity_m_s"].shape == (36, n)
        assert list(arrays["dropper_id"][:2]) == ["1-1", "1-2"]
    assert c.get(f"/v1/simulations/{job}/arrays.npz", headers={"If-None-Match": r.headers["etag"]}).status_code == 304
    links = c.get(f"/v1/simulations/{job}").json()["links"]
    for name in ("contact-force", "support-uplift", "dropper-force"):
        assert links[f"{name.replace('-', '_')}_plot"] == f"/v1/simulations/{job}/plots/{name}.png"
        png = c.get(links[f"{name.replace('-', '_')}_plot"])
        assert png.status_code == 200 and png.headers["content-type"] == "image/png", name
        assert png.content.startswith(b"\x89PNG") and len(png.content) > 10_000, name
        again = c.get(links[f"{name.replace('-', '_')}_plot"], headers={"If-None-Match": png.headers["etag"]})
        assert again.status_code == 304
    assert c.get(f"/v1/simulations/{job}/plots/nonsense.png").status_code == 422


def test_without_histories_only_the_contact_force_is_kept(tmp_path: Path) -> None:
    app = create_app(Settings(data_dir=tmp_path), start_runner=False)
    with TestClient(app) as c:
        job = c.post("/v1/simulations", json={"line": {"n_spans": 2}, "train": {"speed_kmh": 200}}).json()["id"]
        run_here(app, job)
        summary = c.get(f"/v1/simulations/{job}").json()["summary"]
        assert summary["histories"] == ["contact-force"]
        assert summary["sections_m"] == [[0.0, 120.0]]  # the middle two spans of two
        got = c.get(f"/v1/simulations/{job}/histories").json()
        assert list(got["histories"]) == ["contact-force"] and got["droppers"] == []
        for path in ("histories/dropper-force.csv", "histories?name=support-uplift", "plots/dropper-force.png"):
            r = c.get(f"/v1/simulations/{job}/{path}")
            assert r.status_code == 404 and "options.histories" in r.json()["detail"][0]["msg"], r.text
        assert c.get(f"/v1/simulations/{job}/histories/contact-force.csv").status_code == 200
        with np.load(io.BytesIO(c.get(f"/v1/simulations/{job}/arrays.npz").content)) as arrays:
            assert set(arrays.files) == {"time_s", "pantograph_position_m", "contact_force_n", "support_x_m"}


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    with TestClient(create_app(Settings(data_dir=tmp_path, max_queue=3), start_runner=False)) as c:
        yield c


BAD = [
    ({"options": {"sections_m": [[0, 700]]}}, ["options", "sections_m", 0], "must lie on the line, 0 to 600 m"),
    ({"options": {"sections_m": [[0, 60], [-5, 60]]}}, ["options", "sections_m", 1, 0], "greater than or equal to 0"),
    ({"options": {"sections_m": [[200, 100]]}}, ["options", "sections_m", 0], "start must be before end"),
    ({"options": {"sections_m": [[100, 100]]}}, ["options", "sections_m", 0], "start must be before end"),
    ({"options": {"sections_m": [[100, 100.5]]}}, ["options", "sections_m", 0], "at least 1 m long"),
    ({"options": {"sections_m": [[0, "60"]]}}, ["body", "options", "sections_m", 0, 1], "valid number"),
    ({"options": {"sections_m": [[0, 60, 120]]}}, ["body", "options", "sections_m", 0], "at most 2 items"),
    ({"options": {"sections_m": []}}, ["body", "options", "sections_m"], "at least 1 item"),
    ({"options": {"analysis_spans": [4, 11]}}, ["options", "analysis_spans"], "1 <= first <= last <= 10"),
    (
        {"options": {"analysis_spans": [4, 5], "sections_m": [[0, 60]]}},
        ["options", "analysis_spans"],
        "not both",
    ),
    ({"train": {"speed_kmh": 0}}, ["body", "train", "speed_kmh"], "greater than or equal to 1"),
    ({"train": {"speed_kmh": 600}}, ["body", "train", "speed_kmh"], "less than or equal to 500"),
    ({"train": {"speed_kmh": "300"}}, ["body", "train", "speed_kmh"], "valid number"),
    ({"train": {"speed_kmh": 1}}, ["train", "speed_kmh"], "DROPPERLIFE_MAX_SIMULATED_S"),
    ({"train": {"speed_kmh": 300, "speed_sigma_kmh": 2}}, ["body", "train", "speed_sigma_kmh"], "Extra inputs"),
    (
        {"train": {"speed_kmh": 300, "pantographs": [{"position_m": 0}, {"position_m": 0}]}},
        ["train", "pantographs", 1, "position_m"],
        "",
    ),
    ({"options": {"time_step_s": 0.0001}, "line": {"n_spans": 60}}, ["options", "time_step_s"], "MAX_TIME_STEPS"),
    (
        {"options": {"element_length_m": 0.05}, "line": {"n_spans": 60, "span_length_m": 100}},
        ["options", "element_length_m"],
        "DROPPERLIFE_MAX_ELEMENTS",
    ),
    ({"line": {"n_spans": 61}}, ["line", "n_spans"], "DROPPERLIFE_MAX_SPANS"),
    (  # sent as spans (identical ones make a uniform line): told at spans, which the request has
        {"line": {"spans": [{"length_m": 60, "dropper_positions_m": [4.5, 30.0]}] * 61}},
        ["line", "spans"],
        "DROPPERLIFE_MAX_SPANS",
    ),
    ({"options": {"max_points": 5}}, ["body", "options", "max_points"], "greater than or equal to 10"),
    ({"line": {"n_spans": 0}}, ["body", "line", "n_spans"], "greater than or equal to 1"),
]


@pytest.mark.parametrize(("change", "loc", "msg"), BAD)
def test_bad_input_is_422_naming_the_field(
    client: TestClient, change: dict[str, Any], loc: list[Any], msg: str
) -> None:
    body: dict[str, Any] = {"train": {"speed_kmh": 300}} | change
    r = client.post("/v1/simulations", json=body)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    full = loc if loc[0] == "body" else ["body", *loc]
    assert detail[0]["loc"] == full, detail
    assert msg in detail[0]["msg"], detail


def test_the_same_request_is_the_same_job_and_the_queue_has_a_limit(client: TestClient) -> None:
    ids = [client.post("/v1/simulations", json={"train": {"speed_kmh": 200 + i}}).json()["id"] for i in range(3)]
    again = client.post("/v1/simulations", json={"train": {"speed_kmh": 200}, "options": {"histories": False}})
    assert again.status_code == 202 and again.json()["id"] == ids[0]  # the defaults filled in: the same request
    full = client.post("/v1/simulations", json={"train": {"speed_kmh": 250}})
    assert full.status_code == 429 and full.headers["retry-after"]
    listed = client.get("/v1/simulations", params={"limit": 2}).json()
    assert [j["id"] for j in listed["items"]] == ids[::-1][:2] and listed["links"]["next"]
    rest = client.get(listed["links"]["next"]).json()
    assert [j["id"] for j in rest["items"]] == [ids[0]] and rest["next_cursor"] is None
    assert client.get("/v1/assessments").json()["items"] == []  # the kinds are kept apart
    assert client.get(f"/v1/assessments/{ids[0]}").status_code == 404


def test_cancel_and_purge(client: TestClient) -> None:
    store: JobStore = client.app.state.store  # type: ignore[attr-defined]
    job = client.post("/v1/simulations", json={"train": {"speed_kmh": 250}}).json()["id"]
    assert client.get(f"/v1/simulations/{job}/histories").status_code == 409  # not finished
    assert client.get(f"/v1/simulations/{job}/plots/contact-force.png").status_code == 409
    assert client.delete(f"/v1/simulations/{job}?purge=true").status_code == 409  # queued: cancel first
    r = client.delete(f"/v1/simulations/{job}")
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    assert client.delete(f"/v1/simulations/{job}").status_code == 409  # cancelled already
    assert client.delete(f"/v1/simulations/{job}?purge=true").status_code == 204
    assert store.get(job) is None and client.get(f"/v1/simulations/{job}").status_code == 404
    assert client.delete(f"/v1/simulations/{job}").status_code == 404


def test_a_cancel_while_it_runs_stops_the_simulation(tmp_path: Path) -> None:
    """The worker entry reports progress during the time stepping; once the job is cancelled
    the report raises and nothing is stored."""
    app = create_app(Settings(data_dir=tmp_path), start_runner=False)
    with TestClient(app) as c:
        job = c.post("/v1/simulations", json={"line": {"n_spans": 4}, "train": {"speed_kmh": 250}}).json()["id"]
        store: JobStore = app.state.store
        attempt = store.claim(job)
        record = store.get(job)
        assert attempt is not None and record is not None

        class CancelHalfway:
            def report(self, stage: str, fraction: float) -> None:
                if fraction > 0.3:
                    assert c.delete(f"/v1/simulations/{job}").json()["status"] == "cancelled"
                if not store.progress(job, attempt, stage, fraction, {}):
                    raise JobCancelled(job)

        with pytest.raises(JobCancelled):
            run_simulation_job(store, record, CancelHalfway())
        assert not (store.result_dir(job) / "arrays.npz").exists()
        assert c.get(f"/v1/simulations/{job}").json()["status"] == "cancelled"


def test_the_runner_knows_the_kind_and_the_example_is_the_reference_case() -> None:
    assert _handlers()["simulation"] is run_simulation_job
    sim = simulation_from_request(SimulationRequest.model_validate(EXAMPLE_SIMULATION))
    assert sim.sections_m == ((240.0, 360.0),)  # spans 5-6 of the EN 50318 line


def test_submitting_and_cancelling_take_the_api_key_and_reads_can_be_closed(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path, api_keys=["alice=a-secret", "bob=b-secret"], protect_reads=True)
    alice, bob = {"X-API-Key": "a-secret"}, {"X-API-Key": "b-secret"}
    with TestClient(create_app(settings, start_runner=False)) as c:
        body = {"train": {"speed_kmh": 300}}
        assert c.post("/v1/simulations", json=body).status_code == 401
        assert c.post("/v1/simulations", json=body, headers={"X-API-Key": "nope"}).status_code == 403
        job = c.post("/v1/simulations", json=body, headers=alice).json()["id"]
        assert c.app.state.store.get(job).owner == "alice"  # type: ignore[attr-defined]
        assert c.get(f"/v1/simulations/{job}").status_code == 401  # DROPPERLIFE_PROTECT_READS
        assert c.get("/v1/simulations", headers=bob).status_code == 200
        assert c.delete(f"/v1/simulations/{job}", headers=bob).status_code == 403  # not its key
        assert c.delete(f"/v1/simulations/{job}", headers=alice).json()["status"] == "cancelled"
