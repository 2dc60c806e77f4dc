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
