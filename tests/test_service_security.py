"""API keys and limits (issue 6): keys on mutating calls, open reads, a full queue."""

from __future__ import annotations

import hashlib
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
    assert client.delete(f"/v1/assessments/{job}", headers={"X-API-Key": "k-one"}).status_code == 403  # not its key
    assert client.delete(f"/v1/assessments/{job}", headers={"X-API-Key": "k-two"}).status_code == 200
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


def test_only_the_submitting_key_or_an_admin_may_cancel_or_purge(tmp_path: Path) -> None:
    settings = Settings(
        data_dir=tmp_path, api_keys=["alice=a-secret", "bob=b-secret"], admin_keys=["ops=o-secret"], max_queue=10
    )
    with TestClient(create_app(settings, start_runner=False)) as c:
        alice, bob, ops = ({"X-API-Key": k} for k in ("a-secret", "b-secret", "o-secret"))
        mine = c.post("/v1/assessments", json=BODY, headers=alice).json()["id"]
        store = c.app.state.store  # type: ignore[attr-defined]
        assert store.get(mine).owner == "alice"  # the key's name is kept, never the key
        assert "a-secret" not in store.get(mine).request_json
        r = c.delete(f"/v1/assessments/{mine}", headers=bob)
        assert r.status_code == 403 and "another API key" in r.json()["detail"][0]["msg"]
        assert c.delete(f"/v1/assessments/{mine}", headers=alice).json()["status"] == "cancelled"
        assert c.delete(f"/v1/assessments/{mine}?purge=true", headers=bob).status_code == 403
        assert c.delete(f"/v1/assessments/{mine}?purge=true", headers=ops).status_code == 204  # an admin may
        study = {"speeds_kmh": [200], "traffic": {"trains_per_day": 1}}
        theirs = c.post("/v1/studies", json=study, headers=bob).json()["id"]
        assert c.delete(f"/v1/studies/{theirs}", headers=alice).status_code == 403
        assert c.delete(f"/v1/studies/{theirs}", headers=ops).status_code == 200
        assert c.post("/v1/assessments", json=BODY, headers=ops).status_code == 202  # admins submit too
        assert c.get(f"/v1/studies/{theirs}").status_code == 200  # reads stay open


def test_reads_can_be_closed(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path, api_keys=["alice=a-secret"], protect_reads=True)
    with TestClient(create_app(settings, start_runner=False)) as c:
        job = c.post("/v1/assessments", json=BODY, headers={"X-API-Key": "a-secret"}).json()["id"]
        for path in (f"/v1/assessments/{job}", "/v1/assessments", "/v1/studies", "/v1/presets"):
            assert c.get(path).status_code == 401, path
            assert c.get(path, headers={"X-API-Key": "wrong"}).status_code == 403, path
            assert c.get(path, headers={"X-API-Key": "a-secret"}).status_code == 200, path
        assert c.get("/health").status_code == 200 and c.get("/docs").status_code == 200  # probes and docs open


def test_key_entries_are_named() -> None:
    from service.security import named_keys

    digest = hashlib.sha256(b"s2").hexdigest()[:8]
    assert named_keys(["alice=s1", "s2", " bob = s3 "]) == [("alice", "s1"), (f"key-{digest}", "s2"), ("bob", "s3")]
    # a bare secret is named by its digest, not its place: revoking the key before it leaves it
    # its name (and its jobs; by place, the next key took over the first one's jobs)
    assert named_keys(["s1", "s2"])[1] == named_keys(["s2"])[0]


def test_a_base64_key_with_padding_is_one_secret_not_a_name_and_a_secret(tmp_path: Path) -> None:
    """'Zm9vYmFy...==' split at its first '=' was the name 'Zm9v...' with the secret '=': the key
    itself was refused and '=' let anyone in."""
    from service.security import named_keys

    key = "Zm9vYmFyYmF6cXV4MTIzNA=="
    digest = hashlib.sha256(key.encode()).hexdigest()[:8]
    assert named_keys([key, "alice=s3cret-A"]) == [(f"key-{digest}", key), ("alice", "s3cret-A")]
    Settings(data_dir=tmp_path, api_keys=["YWJjZGVmZ2hpams="])  # one '=' of padding: a secret, not a name
    app = create_app(Settings(data_dir=tmp_path, api_keys=[key]), start_runner=False)
    with TestClient(app) as c:
        body = {"force_n": [0.0, 100.0, 0.0]}
        assert c.post("/v1/fatigue", json=body, headers={"X-API-Key": key}).status_code == 200
        assert c.post("/v1/fatigue", json=body, headers={"X-API-Key": "="}).status_code == 403


@pytest.mark.parametrize(
    ("keys", "admins", "said"),
    [
        (["key-3e744b9d=aaa", "bbb"], [], "'key-3e744b9d' twice"),  # a name that is a bare key's too
        (["key-1=aaa"], ["admin-0123abcd=bbb"], "'admin-0123abcd'"),  # key-1 is free: the old bare keys' names
        (["alice=", "bob=bbb"], [], "without a secret: 'alice'"),  # 'alice=' was a key anyone could guess
        (["ops=", "bob=bbb"], [], "without a secret: 'ops'"),  # 'ops=' reads as base64 too
        (" ", [], "holds no key"),
        ("[]", [], "holds no key"),
        (["alice=aaa", "bob=aaa"], [], "the same secret"),  # the first always matched
        (["alice=aaa"], ["ops=aaa"], "the same secret"),  # ... and the admin's rights were lost
        (",, ,", [], "holds no key"),  # "${A},${B}" unset: the service was left open
        (["ops=aaa"], ["ops=bbb"], "'ops' twice"),
        ('{"alice": "s3cr3t-A"}', [], "not an object"),
        ('["alice=s3cr3t-A", "bob=s3cr3t-B"', [], "not a JSON list of keys"),
    ],
)
def test_keys_that_would_share_jobs_or_cannot_be_read_are_refused_without_their_secrets(
    tmp_path: Path, keys: object, admins: list[str], said: str
) -> None:
    with pytest.raises(ValueError, match=said) as err:
        Settings(data_dir=tmp_path, api_keys=keys, admin_keys=admins)
    assert "s3cr3t" not in str(err.value) and "aaa" not in str(err.value) and "bbb" not in str(err.value)


def test_no_key_is_401_before_the_body_is_read(client: TestClient) -> None:
    """A caller without a key learns nothing of the body's checks (it was 415 / 422)."""
    for body, kind in (("{bad", "application/json"), ("{}", "text/plain"), ('{"a": 1, "a": 2}', "application/json")):
        for path in ("/v1/assessments", "/v1/fatigue"):
            r = client.post(path, content=body, headers={"content-type": kind})
            assert r.status_code == 401, (path, body, r.text)
    r = client.post("/v1/fatigue", content="{bad", headers={"content-type": "application/json", "X-API-Key": "nope"})
    assert r.status_code == 403


def test_answers_are_never_sniffed_and_vary_by_key(client: TestClient) -> None:
    for r in (client.get("/health"), client.get("/v1/presets"), client.post("/v1/fatigue", json={})):
        assert r.headers["x-content-type-options"] == "nosniff", r.headers
        assert "X-API-Key" in r.headers["vary"], r.headers
