"""Operating the service: Prometheus metrics (read back by the client's own parser), readiness."""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from prometheus_client.parser import text_string_to_metric_families

from service.app import create_app
from service.settings import Settings
from service.store import JobStore


def samples(text: str) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    return {
        (s.name, tuple(sorted(s.labels.items()))): s.value
        for family in text_string_to_metric_families(text)
        for s in family.samples
    }


def test_metrics_count_requests_by_route_and_jobs_by_state(tmp_path: Path) -> None:
    app = create_app(Settings(data_dir=tmp_path), start_runner=False)
    with TestClient(app) as c:
        for speed in (250, 260, 270):
            assert c.post("/v1/assessments", json={"train": {"speed_kmh": speed}, "traffic": {"trains_per_day": 1}})
        c.get("/v1/assessments/a1")  # 404, counted under the route template, not the id
        c.get("/v1/assessments/a2")
        store: JobStore = c.app.state.store  # type: ignore[attr-defined]
        job = store.queued(1)[0]
        attempt = store.claim(job)
        assert attempt is not None
        store.finish(job, attempt, "succeeded", timings={"catenary": 1.5, "droppers": 2.0, "fatigue": 0.25})
        r = c.get("/metrics")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/plain")
    got = samples(r.text)
    route = "/v1/assessments/{job_id}"
    assert got[("dropperlife_http_requests_total", (("method", "GET"), ("route", route), ("status", "404")))] == 2
    posts = (("method", "POST"), ("route", "/v1/assessments"), ("status", "202"))
    assert got[("dropperlife_http_requests_total", posts)] == 3
    latency = (("method", "POST"), ("route", "/v1/assessments"))
    assert got[("dropperlife_http_request_duration_seconds_count", latency)] == 3
    assert got[("dropperlife_http_request_duration_seconds_sum", latency)] > 0
    assert got[("dropperlife_jobs", (("kind", "assessment"), ("status", "queued")))] == 2
    assert got[("dropperlife_jobs", (("kind", "assessment"), ("status", "succeeded")))] == 1
    assert got[("dropperlife_jobs", (("kind", "study"), ("status", "running")))] == 0
    assert got[("dropperlife_queue_length", ())] == 2
    stage = (("kind", "assessment"), ("stage", "droppers"))
    assert got[("dropperlife_stage_duration_seconds_count", stage)] == 1
    assert got[("dropperlife_stage_duration_seconds_sum", stage)] == 2.0


def test_ready_reports_the_store_and_the_pool(tmp_path: Path) -> None:
    with TestClient(create_app(Settings(data_dir=tmp_path / "a"), start_runner=False)) as c:
        r = c.get("/ready")
        assert r.status_code == 503
        assert r.json()["store"] == {"ok": True} and r.json()["pool"]["ok"] is False
        assert c.get("/health").status_code == 200  # alive, not ready
    with TestClient(create_app(Settings(data_dir=tmp_path / "b", workers=1), start_runner=True)) as c:
        r = c.get("/ready")
        assert r.status_code == 200 and r.json()["status"] == "ready", r.json()
        assert r.json()["pool"] == {"ok": True, "workers": 1} and "dask" not in r.json()


def test_ready_is_not_when_dask_is_unreachable(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path, workers=1, dask_scheduler="tcp://127.0.0.1:9", dask_timeout_s=1.0)
    with TestClient(create_app(settings, start_runner=True)) as c:
        r = c.get("/ready")
    assert r.status_code == 503
    dask = r.json()["dask"]
    assert dask["ok"] is False and "unreachable" in dask["reason"] and dask["address"] == "tcp://127.0.0.1:9"


@pytest.mark.slow
def test_ready_counts_the_dask_workers(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    cluster_args = {"n_workers": 2, "threads_per_worker": 1, "processes": False, "dashboard_address": None}
    with distributed.LocalCluster(**cluster_args) as cluster:
        settings = Settings(data_dir=tmp_path, workers=1, dask_scheduler=cluster.scheduler_address)
        with TestClient(create_app(settings, start_runner=True)) as c:
            r = c.get("/ready")
    assert r.status_code == 200, r.json()
    assert r.json()["dask"] == {"ok": True, "address": cluster.scheduler_address, "workers": 2}


def test_the_server_logs_one_json_line_per_event(tmp_path: Path) -> None:
    """Run as deployed (``python -m service``): every line on stderr is one JSON object with time
    and level; each request is logged once (uvicorn's access log is off), probes only at debug."""
    import json
    import os
    import signal
    import socket
    import subprocess
    import sys
    import time

    import httpx

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {
        **os.environ,
        "DROPPERLIFE_DATA_DIR": str(tmp_path / "data"),
        "DROPPERLIFE_PORT": str(port),
        "DROPPERLIFE_WORKERS": "1",
        "DROPPERLIFE_LOG_LEVEL": "info",
    }
    log_path = tmp_path / "server.log"
    with log_path.open("wb") as log:
        proc = subprocess.Popen([sys.executable, "-m", "service"], env=env, stderr=log, stdout=log)
        try:
            url = f"http://127.0.0.1:{port}"
            for _ in range(300):
                try:
                    if httpx.get(f"{url}/health", timeout=1).status_code == 200:
                        break
                except httpx.HTTPError:
                    time.sleep(0.1)
            httpx.get(f"{url}/health")
            assert httpx.get(f"{url}/v1/assessments/nope", headers={"X-Request-ID": "find-me"}).status_code == 404
            assert httpx.post(f"{url}/v1/fatigue", json={"force_n": [0, 100, 0]}).status_code == 200
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=20)
    lines = [line for line in log_path.read_text().splitlines() if line.strip()]
    events = [json.loads(line) for line in lines]  # every line is JSON
    assert all({"ts", "level", "logger"} <= e.keys() for e in events)
    requests = [e for e in events if e.get("event") == "request"]
    assert [(e["method"], e["route"], e["status"]) for e in requests] == [
        ("GET", "/v1/assessments/{job_id}", 404),
        ("POST", "/v1/fatigue", 200),
    ]  # health probes are at debug; nothing from uvicorn's access log
    assert requests[0]["request_id"] == "find-me"
    assert any(e.get("event") == "startup" for e in events) and any(e.get("event") == "shutdown" for e in events)
    assert not any("leaked" in e.get("message", "") for e in events)


def test_the_docs_are_served_with_local_assets(tmp_path: Path) -> None:
    """/docs and /redoc load their scripts from the app, so they render offline (no CDN)."""
    with TestClient(create_app(Settings(data_dir=tmp_path), start_runner=False)) as c:
        for page, assets in (
            ("/docs", ["/docs-assets/swagger-ui-bundle.js", "/docs-assets/swagger-ui.css"]),
            ("/redoc", ["/docs-assets/redoc.standalone.js"]),
        ):
            html = c.get(page).text
            assert "http://" not in html.replace("http://www.w3.org", "") and "https://" not in html, page
            for asset in assets:
                assert asset in html
                r = c.get(asset)
                assert r.status_code == 200 and len(r.content) > 100_000, asset
        assert "/openapi.json" in c.get("/docs").text


def _referenced(obj: object, components: dict[str, dict[str, object]], out: set[str]) -> set[str]:
    if isinstance(obj, dict):
        ref = obj.get("$ref")
        if isinstance(ref, str) and (name := ref.rsplit("/", 1)[-1]) not in out:
            out.add(name)
            _referenced(components[name], components, out)
        for value in obj.values():
            _referenced(value, components, out)
    elif isinstance(obj, list):
        for value in obj:
            _referenced(value, components, out)
    return out


def test_the_openapi_document_is_complete(tmp_path: Path) -> None:
    """Every operation documents its errors in the one error shape; every response field has a
    description; every request body has examples the service accepts; names are enums."""
    with TestClient(create_app(Settings(data_dir=tmp_path, max_queue=100), start_runner=False)) as c:
        spec = c.get("/openapi.json").json()
        components = spec["components"]["schemas"]
        error = {"$ref": "#/components/schemas/ErrorResponse"}
        for path, item in spec["paths"].items():
            for method, op in item.items():
                responses = op["responses"]
                errors = {code for code in responses if code >= "400"}
                assert ("500" in errors and "422" in errors) or (not op.get("parameters") and "requestBody" not in op)
                for code in errors - ({"503"} if path == "/ready" else set()):  # /ready's 503: its checks
                    assert responses[code]["content"]["application/json"]["schema"] == error, (path, code)
                    assert responses[code]["description"], (path, code)
                if "{job_id}" in path:
                    assert "404" in errors, path
                if "requestBody" in op:
                    assert {"413", "415", "422", "401", "403"} <= errors, path
                    examples = op["requestBody"]["content"]["application/json"].get("examples", {})
                    assert examples, f"{method} {path} has no example"
                    for name, example in examples.items():
                        r = c.request(method.upper(), path, json=example["value"])
                        assert r.status_code < 300, (path, name, r.text)
        assert {"429"} <= set(spec["paths"]["/v1/assessments"]["post"]["responses"])
        returned = set()
        for item in spec["paths"].values():
            for op in item.values():
                for response in op["responses"].values():
                    _referenced(response, components, returned)
        bare = [
            (name, prop)
            for name in sorted(returned)
            for prop, schema in components[name].get("properties", {}).items()
            if not schema.get("description")
        ]
        assert not bare, bare
        # the requests' fields too, the path parameters, and no type that nothing uses
        bare = [
            (n, prop)
            for n, c in components.items()
            for prop, v in c.get("properties", {}).items()
            if "description" not in v
        ]
        assert not bare, bare
        for path, item in spec["paths"].items():
            for op in item.values():
                for parameter in op.get("parameters", []):
                    assert parameter.get("description"), (path, parameter["name"])
        assert "HTTPValidationError" not in components and "ValidationError" not in components
        # what a client needs of caching, retries and the store's state
        status = spec["paths"]["/v1/assessments/{job_id}"]["get"]["responses"]
        assert "304" in status and {"ETag", "Cache-Control"} <= set(status["200"]["headers"])
        csv = spec["paths"]["/v1/assessments/{job_id}/droppers.csv"]["get"]["responses"]["200"]["headers"]
        assert "Content-Disposition" in csv
        submit = spec["paths"]["/v1/assessments"]["post"]["responses"]
        assert "Location" in submit["202"]["headers"] and "Retry-After" in submit["429"]["headers"]
        assert "Retry-After" in submit["503"]["headers"]
        assert "404" not in spec["paths"]["/v1/presets/{kind}"]["get"]["responses"]  # an unknown kind is 422
        assert "503" not in spec["paths"]["/v1/fatigue"]["post"]["responses"]  # it uses no store
        ready = spec["paths"]["/ready"]["get"]["responses"]["503"]["content"]["application/json"]["schema"]
        assert ready == {"$ref": "#/components/schemas/ReadyOut"}
        kinds = spec["paths"]["/v1/presets/{kind}"]["get"]["parameters"][0]
        names = {
            p["name"]: p["schema"]
            for p in spec["paths"]["/v1/assessments/{job_id}/plots/{name}.png"]["get"]["parameters"]
        }
        assert names["name"]["enum"] == ["contact-force", "dropper-force", "dropper-sideways", "life"]
        assert kinds["schema"]["enum"] == ["lines", "pantographs", "wires", "sn_curves"]


@pytest.mark.parametrize(
    ("files", "cpus"),
    [
        ({"cpu.max": "200000 100000\n"}, 2.0),  # cgroup v2, --cpus 2
        ({"cpu.max": "max 100000\n"}, None),
        ({"cpu/cpu.cfs_quota_us": "150000\n", "cpu/cpu.cfs_period_us": "100000\n"}, 1.5),  # cgroup v1
        ({"cpu,cpuacct/cpu.cfs_quota_us": "-1\n", "cpu,cpuacct/cpu.cfs_period_us": "100000\n"}, None),
        ({}, None),
    ],
)
def test_the_cpu_quota_is_read_from_cgroup_v2_and_v1(tmp_path: Path, files: dict[str, str], cpus: float | None) -> None:
    from service.settings import cgroup_cpu_limit

    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    assert cgroup_cpu_limit(tmp_path) == cpus


@pytest.mark.slow
def test_stopping_after_a_job_leaks_no_semaphores(tmp_path: Path) -> None:
    """The pool's queues are closed at stop (their semaphores were reported leaked at exit)."""
    import os
    import signal
    import socket
    import subprocess
    import sys
    import time

    import httpx

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {**os.environ, "DROPPERLIFE_DATA_DIR": str(tmp_path), "DROPPERLIFE_PORT": str(port)}
    env["DROPPERLIFE_WORKERS"] = env["DROPPERLIFE_MEMBER_PROCESSES"] = "2"
    proc = subprocess.Popen([sys.executable, "-m", "service"], env=env, stderr=subprocess.PIPE)
    url = f"http://127.0.0.1:{port}"
    try:
        for _ in range(300):
            try:
                if httpx.get(f"{url}/health", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                time.sleep(0.1)
        body = {
            "line": {"n_spans": 1},
            "train": {"speed_kmh": 250},
            "traffic": {"trains_per_day": 1},
            "options": {"ensemble": {"members": 2}},
        }
        job = httpx.post(f"{url}/v1/assessments", json=body).json()["id"]
        deadline = time.monotonic() + 120
        while httpx.get(f"{url}/v1/assessments/{job}").json()["status"] != "succeeded":
            assert time.monotonic() < deadline
            time.sleep(0.5)
    finally:
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    assert time.monotonic() - t0 < 10.0
    assert b"leaked" not in err, err[-2000:]


def test_head_and_unknown_methods_are_counted_under_bounded_labels(tmp_path: Path) -> None:
    with TestClient(create_app(Settings(data_dir=tmp_path), start_runner=False)) as c:
        c.head("/health")
        c.head("/v1/presets")
        c.request("FROBNICATE", "/health")
        got = samples(c.get("/metrics").text)
    head = (("method", "HEAD"), ("route", "/health"), ("status", "200"))
    assert got[("dropperlife_http_requests_total", head)] == 1  # the route HEAD answered (was "unmatched")
    assert got[("dropperlife_http_requests_total", (("method", "HEAD"), ("route", "/v1/presets"), ("status", "200")))]
    methods = {dict(labels)["method"] for (name, labels) in got if name == "dropperlife_http_requests_total"}
    assert methods == {"HEAD", "other"}  # (the scrape itself is counted after it answers)


def test_ready_says_when_the_store_cannot_be_written(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import sqlite3

    with TestClient(create_app(Settings(data_dir=tmp_path), start_runner=False)) as c:
        store: JobStore = c.app.state.store  # type: ignore[attr-defined]

        def read_only() -> None:
            raise sqlite3.OperationalError("attempt to write a readonly database")

        monkeypatch.setattr(store, "check_writable", read_only)
        r = c.get("/ready")
        assert r.status_code == 503 and "cannot be written" in r.json()["store"]["reason"]
        monkeypatch.setattr(store, "submit", lambda *a, **k: read_only())
        r = c.post("/v1/assessments", json={"train": {"speed_kmh": 250}, "traffic": {"trains_per_day": 1}})
        assert r.status_code == 503 and r.headers["retry-after"] == "30"
        assert "job store cannot be used now" in r.json()["detail"][0]["msg"]
    store = JobStore(tmp_path / "fresh")
    store.check_writable()  # a store that can be written passes
    assert not [p for p in store.results_dir.iterdir()]  # and leaves nothing behind


def test_a_worker_whose_job_was_cancelled_and_that_hangs_is_killed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The cancel takes effect at the worker's next progress report; a hung worker makes none,
    so the runner kills it past CANCEL_GRACE_S (before, it held its slot for ever)."""
    from concurrent.futures import Future

    import service.runner

    store = JobStore(tmp_path)
    job, _ = store.submit("a1", "assessment", "{}", "h1")
    attempt = store.claim(job.id)
    assert attempt is not None
    store.set_worker(job.id, attempt, 4242)
    runner = service.runner.JobRunner(store, workers=1, timeout_s=3600.0)
    fut: Future[str] = Future()
    runner._running[fut] = (job.id, attempt, 0.0)
    killed: list[int] = []
    monkeypatch.setattr(service.runner, "kill_tree", killed.append)
    monkeypatch.setattr(service.runner, "CANCEL_GRACE_S", 0.0)
    monkeypatch.setattr(service.runner.time, "monotonic", lambda: 1.0)
    runner._watch_timeouts()  # its own job, running: the worker's pid is noted
    assert killed == []
    store.cancel(job.id)
    runner._watch_timeouts()  # no longer its job: noticed
    monkeypatch.setattr(service.runner.time, "monotonic", lambda: 2.0)
    runner._watch_timeouts()  # and past the grace: killed
    assert killed == [4242]


def test_a_job_whose_pool_breaks_again_and_again_fails_instead_of_cycling(tmp_path: Path) -> None:
    """A worker that dies before it reports its pid (an out-of-memory kill at its start) is not
    told apart from an innocent job's: after MAX_UNEXPLAINED_REQUEUES the job fails."""
    from concurrent.futures import Future
    from concurrent.futures.process import BrokenProcessPool

    import service.runner

    store = JobStore(tmp_path)
    job, _ = store.submit("a1", "assessment", "{}", "h1")
    runner = service.runner.JobRunner(store, workers=1, timeout_s=3600.0)
    for k in range(service.runner.MAX_UNEXPLAINED_REQUEUES):
        attempt = store.claim(job.id)
        assert attempt == k + 1
        fut: Future[str] = Future()
        runner._running[fut] = (job.id, attempt, 0.0)
        fut.set_exception(BrokenProcessPool("a worker died"))
        runner._done(fut)
    record = store.get(job.id)
    assert record is not None and record.status == "failed"
    assert record.error is not None and "broke 3 times in a row" in record.error
    if runner._pool is not None:
        runner._pool.shutdown()


def test_the_stage_durations_only_grow_a_purge_does_not_take_them_back(tmp_path: Path) -> None:
    """Prometheus reads a summary's count and sum as counters: a drop would be a reset."""
    with TestClient(create_app(Settings(data_dir=tmp_path), start_runner=False)) as c:
        store: JobStore = c.app.state.store  # type: ignore[attr-defined]
        job = c.post("/v1/assessments", json={"train": {"speed_kmh": 250}, "traffic": {"trains_per_day": 1}}).json()
        attempt = store.claim(job["id"])
        assert attempt is not None
        assert store.finish(job["id"], attempt, "succeeded", timings={"members": 2.5})
        stage = (("kind", "assessment"), ("stage", "members"))
        before = samples(c.get("/metrics").text)
        assert before[("dropperlife_stage_duration_seconds_count", stage)] == 1
        assert c.delete(f"/v1/assessments/{job['id']}?purge=true").status_code == 204
        after = samples(c.get("/metrics").text)
        assert after[("dropperlife_stage_duration_seconds_count", stage)] == 1
        assert after[("dropperlife_stage_duration_seconds_sum", stage)] == 2.5
        assert not store.finish(job["id"], attempt, "succeeded", timings={"members": 9.0})  # gone: no double count
        assert samples(c.get("/metrics").text)[("dropperlife_stage_duration_seconds_count", stage)] == 1


@pytest.mark.parametrize(
    ("env", "said"),
    [
        ({"DROPPERLIFE_PORT": "abc"}, "DROPPERLIFE_PORT: "),
        ({"DROPPERLIFE_WORKERS": "0"}, "DROPPERLIFE_WORKERS: "),
        ({"DROPPERLIFE_API_KEYS": ",,"}, "DROPPERLIFE_API_KEYS: is set but holds no key"),
    ],
)
def test_a_setting_that_cannot_be_read_ends_the_server_with_one_line_naming_it(
    tmp_path: Path, env: dict[str, str], said: str
) -> None:
    """It was a 20-line pydantic traceback naming the field (port), not the variable."""
    import os
    import subprocess
    import sys

    run = subprocess.run(
        [sys.executable, "-m", "service"],
        env={**os.environ, "DROPPERLIFE_DATA_DIR": str(tmp_path), **env},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 2 and run.stderr.startswith(said) and "Traceback" not in run.stderr, run.stderr
