"""API keys and limits (issue 6): keys on mutating calls, open reads, a full queue."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.settings import Settings

BODY = {"train": {"speed_kmh": 300}, "traffic": {"trains_per_day": 100}}


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    app = create_app(Settings(data_dir=tmp_path, api_keys=["k-one", "k-two"], max_queue=2), start_runner=False)
    with TestClient(app) as c:
        yield c


def test_no_key_is_401_a_wrong_key_403_a_right_key_passes(client: TestClient) -> None:
    r = client.post("/v1/assessments", json=BODY)
    assert r.status_code == 401 and "X-API-Key" in r.json()["detail"][0]["msg"]
    assert client.post("/v1/assessments", json=BODY, headers={"X-API-Key": "nope"}).status_code == 403
    r = client.post("/v1/assessments", json=BODY, headers={"X-API-Key": "k-two"})
    assert r.status_code == 202
    job = r.json()["id"]
    assert client.delete(f"/v1/assessments/{job}").status_code == 401
    assert client.delete(f"/v1/assessments/{job}", headers={"X-API-Key": "bad"}).status_code == 403
    assert client.delete(f"/v1/assessments/{job}", headers={"X-API-Key": "k-one"}).status_code == 200
    assert client.post("/v1/fatigue", json={"force_n": [1.0, 2.0, 1.0]}).status_code == 401
    assert client.post("/v1/studies", json={"speeds_kmh": [200], "traffic": {"trains_per_day": 1}}).status_code == 401


def test_reads_health_and_docs_stay_open(client: TestClient) -> None:
    job = client.post("/v1/assessments", json=BODY, headers={"X-API-Key": "k-one"}).json()["id"]
    assert client.get(f"/v1/assessments/{job}").status_code == 200
    assert client.get("/health").status_code == 200
    assert client.get("/docs").status_code == 200
    assert client.get("/openapi.json").status_code == 200
    assert client.get("/v1/presets").status_code == 200
    spec = client.get("/openapi.json").json()
    assert "APIKeyHeader" in spec["components"]["securitySchemes"]


def test_a_bad_key_is_refused_before_the_body_is_read(client: TestClient) -> None:
    assert client.post("/v1/assessments", json={"nonsense": 1}).status_code == 401


def test_a_full_queue_answers_429(client: TestClient) -> None:
    h = {"X-API-Key": "k-one"}
    for n in (10, 11):
        assert (
            client.post("/v1/assessments", json={**BODY, "traffic": {"trains_per_day": n}}, headers=h).status_code
            == 202
        )
    r = client.post("/v1/assessments", json={**BODY, "traffic": {"trains_per_day": 12}}, headers=h)
    assert r.status_code == 429 and r.headers["retry-after"] == "30"
    assert "DROPPERLIFE_MAX_QUEUE" in r.json()["detail"][0]["msg"]


def test_keys_can_be_given_as_a_comma_separated_environment_variable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DROPPERLIFE_API_KEYS", "alpha, beta")
    assert Settings().api_keys == ["alpha", "beta"]
    monkeypatch.setenv("DROPPERLIFE_API_KEYS", '["gamma"]')
    assert Settings().api_keys == ["gamma"]
    monkeypatch.setenv("DROPPERLIFE_API_KEYS", "")
    assert Settings().api_keys == []


def test_secrets_never_reach_the_logs(client: TestClient, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level("INFO")
    client.post("/v1/assessments", json=BODY, headers={"X-API-Key": "k-one"})
    client.post("/v1/assessments", json=BODY, headers={"X-API-Key": "wrong-secret"})
    text = caplog.text
    assert '"event":"request"' in text
    assert "k-one" not in text and "wrong-secret" not in text
