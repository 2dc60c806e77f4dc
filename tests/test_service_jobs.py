"""Jobs as a collection: listing with a status filter and cursor pagination, purge, ETags."""

from __future__ import annotations

import base64
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.settings import Settings
from service.store import JobStore


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    app = create_app(Settings(data_dir=tmp_path, max_queue=100), start_runner=False)
    with TestClient(app) as c:
        yield c


def submit(client: TestClient, speed_kmh: float) -> str:
    r = client.post("/v1/assessments", json={"train": {"speed_kmh": speed_kmh}, "traffic": {"trains_per_day": 1}})
    assert r.status_code == 202, r.text
    return str(r.json()["id"])


def finish(store: JobStore, job_id: str, status: str = "succeeded", files: bool = True) -> None:
    """What a worker does, without simulating: claim, write a result file, finish."""
    attempt = store.claim(job_id)
    assert attempt is not None
    if files:
        folder = store.result_dir(job_id)
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "droppers.json").write_text("[]")
    assert store.finish(job_id, attempt, status, summary=None, error=None if status == "succeeded" else "x")


def pages(client: TestClient, url: str) -> list[list[dict[str, Any]]]:
    out = []
    while url:
        body = client.get(url).json()
        out.append(body["items"])
        url = body["links"]["next"]
        assert (url is None) == (body["next_cursor"] is None)
    return out


def test_listing_pages_through_more_jobs_than_a_page_newest_first(client: TestClient) -> None:
    ids = [submit(client, 200 + i) for i in range(7)]
    got = pages(client, "/v1/assessments?limit=3")
    assert [len(p) for p in got] == [3, 3, 1]
    listed = [job["id"] for page in got for job in page]
    assert listed == ids[::-1]  # every job once, newest first
    assert all(job["summary"] is None and job["links"]["self"].endswith(job["id"]) for page in got for job in page)


def test_a_page_is_stable_while_jobs_are_added(client: TestClient) -> None:
    ids = [submit(client, 200 + i) for i in range(4)]
    first = client.get("/v1/assessments?limit=2").json()
    submit(client, 299)  # a new job lands on the first page, not in the middle of the listing
    rest = pages(client, first["links"]["next"])
    assert [j["id"] for j in first["items"]] + [j["id"] for p in rest for j in p] == ids[::-1]


def test_the_status_filter_and_the_kinds_are_kept_apart(client: TestClient) -> None:
    store: JobStore = client.app.state.store  # type: ignore[attr-defined]
    ids = [submit(client, 200 + i) for i in range(5)]
    finish(store, ids[1])
    finish(store, ids[3], status="failed")
    done = client.get("/v1/assessments?status=succeeded").json()["items"]
    assert [j["id"] for j in done] == [ids[1]]
    queued = pages(client, "/v1/assessments?status=queued&limit=2")
    assert [j["id"] for p in queued for j in p] == [ids[4], ids[2], ids[0]]
    assert client.get("/v1/studies").json() == {"items": [], "next_cursor": None, "links": {"next": None}}
    assert client.get("/v1/assessments?status=nonsense").status_code == 422


@pytest.mark.parametrize(
    "cursor",
    ["garbage", "WyJhIiwxXQ", "bnVsbA", "W3RydWUsICJ4Il0", base64.b64encode(b'[1e400, "y"]').decode()],
)
def test_a_cursor_the_service_did_not_give_is_400(client: TestClient, cursor: str) -> None:
    r = client.get("/v1/assessments", params={"cursor": cursor})
    assert r.status_code == 400 and r.json()["detail"][0]["msg"].startswith("cursor:")
    assert r.json()["detail"][0]["loc"] == ["query", "cursor"]


def test_purge_removes_a_finished_job_and_its_files(client: TestClient) -> None:
    store: JobStore = client.app.state.store  # type: ignore[attr-defined]
    job = submit(client, 250)
    assert client.delete(f"/v1/assessments/{job}?purge=true").status_code == 409  # queued: cancel first
    finish(store, job)
    folder = store.result_dir(job)
    assert (folder / "droppers.json").exists()
    r = client.delete(f"/v1/assessments/{job}?purge=true")
    assert r.status_code == 204 and not r.content
    assert not folder.exists() and store.get(job) is None
    assert client.get(f"/v1/assessments/{job}").status_code == 404
    assert client.delete(f"/v1/assessments/{job}?purge=true").status_code == 404
    assert submit(client, 250) == job  # the same request can be made again: the same id, a new job


def test_finished_results_carry_an_etag_and_answer_304(client: TestClient) -> None:
    store: JobStore = client.app.state.store  # type: ignore[attr-defined]
    job = submit(client, 250)
    assert "etag" not in client.get(f"/v1/assessments/{job}").headers  # a queued job changes
    finish(store, job)
    for path in (f"/v1/assessments/{job}", f"/v1/assessments/{job}/droppers"):
        r = client.get(path)
        tag = r.headers["etag"]
        assert r.status_code == 200 and "max-age" in r.headers["cache-control"]
        again = client.get(path, headers={"If-None-Match": tag})
        assert again.status_code == 304 and not again.content and again.headers["etag"] == tag
        assert client.get(path, headers={"If-None-Match": '"other"'}).status_code == 200
        # RFC 9110 13.1.2: If-None-Match compares weakly, and * matches any current representation
        for given in (f"W/{tag}", "*", f'"other", {tag}'):
            assert client.get(path, headers={"If-None-Match": given}).status_code == 304, given
    # purged and run again, the job's results are new: so is its tag
    old = client.get(f"/v1/assessments/{job}").headers["etag"]
    client.delete(f"/v1/assessments/{job}?purge=true")
    submit(client, 250)
    finish(store, job)
    assert client.get(f"/v1/assessments/{job}").headers["etag"] != old


def test_a_database_from_before_owners_is_upgraded(tmp_path: Path) -> None:
    import sqlite3

    from service import store as store_module

    old = store_module.SCHEMA.replace(",\n    owner TEXT", "")
    assert "owner" not in old
    con = sqlite3.connect(tmp_path / "jobs.sqlite3")
    con.executescript(old)
    con.execute(
        "INSERT INTO jobs (id, kind, request_hash, request_json, status, created_at) "
        "VALUES ('a1', 'assessment', 'h', '{}', 'queued', 1.0)"
    )
    con.commit()
    con.close()
    store = JobStore(tmp_path)
    job = store.get("a1")
    assert job is not None and job.owner is None and job.status == "queued"
    new, _ = store.submit("a2", "assessment", "{}", "h2", owner="alice")
    assert new.owner == "alice"


def test_a_dropper_plot_without_a_critical_dropper_says_to_name_one(client: TestClient) -> None:
    store: JobStore = client.app.state.store  # type: ignore[attr-defined]
    job = submit(client, 250)
    finish(store, job)  # no critical dropper (an empty table)
    r = client.get(f"/v1/assessments/{job}/plots/dropper-force.png")
    assert r.status_code == 404
    msg = r.json()["detail"][0]["msg"]
    assert "no critical dropper to plot by default" in msg and "?dropper=" in msg and "None" not in msg


# --- what a stale worker, a cache or a probe can get wrong -----------------------------------------


def test_a_worker_of_a_purged_run_cannot_write_the_same_request_submitted_again(client: TestClient) -> None:
    """Cancel a running job, purge it, submit the same request: the new run's attempt counts on
    from the purged one's, so the cancelled worker's progress and finish are refused."""
    store: JobStore = client.app.state.store  # type: ignore[attr-defined]
    job = submit(client, 250)
    stale = store.claim(job)
    assert stale == 1
    assert client.delete(f"/v1/assessments/{job}").json()["status"] == "cancelled"
    assert client.delete(f"/v1/assessments/{job}?purge=true").status_code == 204
    assert submit(client, 250) == job
    fresh = store.claim(job)
    assert fresh == 2
    assert not store.progress(job, stale, "members", 0.5, {})
    assert not store.finish(job, stale, "succeeded", summary={"stale": True})
    assert store.finish(job, fresh, "succeeded", summary=None)


def test_a_cancelled_jobs_status_is_revalidated_not_kept_a_day(client: TestClient) -> None:
    store: JobStore = client.app.state.store  # type: ignore[attr-defined]
    job = submit(client, 250)
    client.delete(f"/v1/assessments/{job}")
    r = client.get(f"/v1/assessments/{job}")
    assert r.json()["status"] == "cancelled" and r.headers["cache-control"] == "no-cache"
    tag = r.headers["etag"]
    submit(client, 250)  # queued again under the same id: the client's copy is stale
    again = client.get(f"/v1/assessments/{job}", headers={"If-None-Match": tag})
    assert again.status_code == 200 and again.json()["status"] == "queued"
    finish(store, job)
    assert "max-age" in client.get(f"/v1/assessments/{job}").headers["cache-control"]


def test_a_dropper_that_is_not_there_is_404_even_with_the_jobs_etag(client: TestClient) -> None:
    store: JobStore = client.app.state.store  # type: ignore[attr-defined]
    job = submit(client, 250)
    finish(store, job)
    tag = client.get(f"/v1/assessments/{job}").headers["etag"]
    for given in (tag, "*"):
        r = client.get(f"/v1/assessments/{job}/droppers/zz", headers={"If-None-Match": given})
        assert r.status_code == 404 and r.json()["detail"][0]["loc"] == ["path", "dropper_id"]
    r = client.get("/v1/assessments/nope")
    assert r.status_code == 404 and r.json()["detail"][0]["loc"] == ["path", "job_id"]
    r = client.get(f"/v1/assessments/{job}/plots/life.png", params={"dropper": "zz"})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "dropper"]


@pytest.mark.parametrize(
    "raw",
    [b"[" * 20000, b'[1, "\\ud800"]'],
    ids=["nested too deep", "lone surrogate"],
)
def test_a_cursor_that_is_no_cursor_is_400_at_the_cursor(client: TestClient, raw: bytes) -> None:
    cursor = base64.urlsafe_b64encode(raw).decode().rstrip("=")
    for kind in ("assessments", "studies", "simulations"):
        r = client.get(f"/v1/{kind}", params={"cursor": cursor})
        assert r.status_code == 400 and r.json()["detail"][0]["loc"] == ["query", "cursor"], kind


def test_a_lone_surrogate_in_a_body_is_422_not_500(client: TestClient) -> None:
    for path, body in (
        ("/v1/fatigue", b'{"force_n": [1, 2], "\\ud800": 1}'),
        ("/v1/fatigue", b'{"force_n": [1, 2], "\\ud800": 1, "\\ud800": 2}'),
        (
            "/v1/assessments",
            b'{"traffic": {"trains_per_day": 1}, "in_service": {"consumed_damage": {"\\ud800": 0.1}}}',
        ),
    ):
        r = client.post(path, content=body, headers={"content-type": "application/json"})
        assert r.status_code == 422, (path, r.text)
        assert r.json()["detail"][0]["loc"][0] == "body"


def test_head_answers_every_get_with_its_headers_and_no_body(client: TestClient) -> None:
    store: JobStore = client.app.state.store  # type: ignore[attr-defined]
    job = submit(client, 250)
    finish(store, job)
    for path in ("/health", f"/v1/assessments/{job}", f"/v1/assessments/{job}/droppers.csv"):
        got, head = client.get(path), client.head(path)
        assert head.status_code == got.status_code == 200, path
        assert head.content == b"" and head.headers["content-length"] == str(len(got.content)), path
        assert head.headers.get("etag") == got.headers.get("etag"), path
    for path in ("/ready", "/metrics"):  # bodies that change from one request to the next
        got, head = client.get(path), client.head(path)
        assert head.status_code == got.status_code and head.content == b"", path
    assert client.head("/v1/assessments/nope").status_code == 404
    assert client.post("/health").status_code == 405
    # Allow lists every method at the path (a job's GET, HEAD and DELETE; Starlette named one route's)
    r = client.put(f"/v1/assessments/{job}")
    assert r.status_code == 405 and r.headers["allow"] == "DELETE, GET, HEAD", r.headers
    assert client.post("/docs").headers["allow"] == "GET, HEAD"  # a page outside the API's schema: Starlette's


def test_a_content_length_that_is_no_number_is_400(client: TestClient) -> None:
    r = client.post("/v1/fatigue", content=b"{}", headers={"content-type": "application/json", "content-length": "abc"})
    assert r.status_code == 400 and r.json()["detail"][0]["loc"] == ["header", "content-length"]


def test_a_done_job_whose_result_files_are_gone_fails_saying_so_and_runs_again(client: TestClient) -> None:
    """A partial restore of the volume left a succeeded job without its files: its results
    answered 500 (FileNotFoundError), and the same request submitted again was that job."""
    job = submit(client, 250)
    store: JobStore = client.app.state.store  # type: ignore[attr-defined]
    finish(store, job, files=False)
    r = client.get(f"/v1/assessments/{job}/droppers")
    assert r.status_code == 409, r.text
    detail = r.json()["detail"][0]
    assert detail["type"] == "results_missing" and "submit its request again" in detail["msg"]
    status = client.get(f"/v1/assessments/{job}").json()
    assert status["status"] == "failed" and "missing from the data volume" in status["error"]
    assert client.get(f"/v1/assessments/{job}/arrays.npz").status_code == 409  # failed now, as any
    again = client.post("/v1/assessments", json={"train": {"speed_kmh": 250}, "traffic": {"trains_per_day": 1}})
    assert again.status_code == 202 and again.json()["id"] == job and again.json()["status"] == "queued"
