"""End to end over HTTP against real servers (``python -m service``) on loopback ports.

Covers the reference assessment at 300 km/h, a restart while a job runs, cancellation, a worker
crash, ten concurrent submissions and the runtime limit.
"""

from __future__ import annotations

import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx
import pytest

from service.schemas import EXAMPLE_ASSESSMENT, EXAMPLE_ONE_TRAIN

pytestmark = pytest.mark.slow

REFERENCE: dict[str, Any] = {
    **EXAMPLE_ASSESSMENT,
    "options": {**EXAMPLE_ASSESSMENT["options"], "ensemble": {"members": 4}},
}
"""The README's two-type mix on the reference line, with 4 passages per type (the tests' budget)."""

ONE_TRAIN: dict[str, Any] = {**EXAMPLE_ONE_TRAIN, "options": {"ensemble": {"members": 2}}}

SMALL: dict[str, Any] = {
    "line": {"preset": "en50318-2002", "n_spans": 3},
    "train": {"speed_kmh": 250},
    "traffic": {"trains_per_day": 50},
    "options": {"droppers": {"spans": [2, 2]}, "ensemble": {"members": 2}},
}
PNG = b"\x89PNG\r\n\x1a\n"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Server:
    def __init__(self, data_dir: Path, **env: str) -> None:
        self.data_dir = data_dir
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.env = {
            **os.environ,
            "DROPPERLIFE_DATA_DIR": str(data_dir),
            "DROPPERLIFE_PORT": str(self.port),
            "DROPPERLIFE_WORKERS": "2",
            "DROPPERLIFE_LOG_LEVEL": "warning",
            **env,
        }
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self) -> Server:
        self.proc = subprocess.Popen([sys.executable, "-m", "service"], env=self.env, start_new_session=True)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if httpx.get(f"{self.url}/health", timeout=2).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}")
            time.sleep(0.2)
        raise RuntimeError("server did not become healthy")

    def kill(self) -> None:
        """SIGKILL the server process only (its workers are left to notice they are orphans)."""
        assert self.proc is not None
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(timeout=10)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=10)

    def client(self) -> httpx.Client:
        return httpx.Client(base_url=self.url, timeout=30)


@contextmanager
def running(data_dir: Path, **env: str) -> Iterator[Server]:
    server = Server(data_dir, **env).start()
    try:
        yield server
    finally:
        server.stop()


def wait_for(client: httpx.Client, job_id: str, statuses: tuple[str, ...], timeout_s: float = 300.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        job: dict[str, Any] = client.get(f"/v1/assessments/{job_id}").json()
        if job["status"] in statuses:
            return job
        time.sleep(0.25)
    raise AssertionError(f"job {job_id} did not reach {statuses}: {job}")


def wait_running(client: httpx.Client, job_id: str, stage: str | None = None) -> dict[str, Any]:
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        job: dict[str, Any] = client.get(f"/v1/assessments/{job_id}").json()
        if job["status"] == "running" and (stage is None or job["stage"] == stage):
            return job
        assert job["status"] in ("queued", "running"), job
        time.sleep(0.05)
    raise AssertionError("the job did not start")


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The reference assessment run uninterrupted: its status, table and a plot."""
    with running(tmp_path_factory.mktemp("reference")) as server, server.client() as c:
        r = c.post("/v1/assessments", json=REFERENCE)
        assert r.status_code == 202, r.text
        job_id = r.json()["id"]
        assert r.headers["location"] == f"/v1/assessments/{job_id}"
        seen_stages = set()
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            job = c.get(f"/v1/assessments/{job_id}").json()
            if job["stage"]:
                seen_stages.add(job["stage"])
            if job["status"] in ("succeeded", "failed"):
                break
            time.sleep(0.1)
        table = c.get(f"/v1/assessments/{job_id}/droppers").json() if job["status"] == "succeeded" else None
        plots = {
            name: c.get(f"/v1/assessments/{job_id}/plots/{name}.png")
            for name in ("contact-force", "dropper-force", "dropper-sideways", "life")
        }
        detail = c.get(f"/v1/assessments/{job_id}/droppers/5-1", params={"max_points": 500})
        return {"job": job, "table": table, "plots": plots, "detail": detail, "stages": seen_stages}


def test_reference_assessment_over_http(reference: dict[str, Any]) -> None:
    job = reference["job"]
    assert job["status"] == "succeeded", job.get("error")
    assert "members" in job["timings_s"] and reference["stages"] == {"members"}
    table = reference["table"]
    assert len(table) == 90
    for row in table:
        assert row["life_years"] is not None and 0 < row["life_years"] < float("inf")
        assert row["life_passages"] > 0 and row["damage_per_passage"] > 0 and row["damage_per_year_se"] > 0
        assert row["max_force_n"] >= row["static_force_n"] > 0
        lo, hi = row["life_years_ci95"]
        # null above: unbounded, where the expected damage's interval reaches 0 (4 members give
        # Student's t at 2-4 degrees of freedom, so the noisiest droppers have no upper bound)
        assert lo < row["life_years"] and (hi is None or row["life_years"] < hi)
        if hi is None:
            assert row["damage_per_year_se"] > row["damage_per_year"] / 12.8  # t <= t(1 dof) = 12.7
        assert set(row["damage_per_passage_by_type"]) == {"single unit", "double unit"}
    summary = job["summary"]
    critical = summary["critical_droppers"]
    inside = [r for r in table if r["edge"] is None]
    assert critical and critical[0]["id"] == min(inside, key=lambda r: r["life_years"])["id"]
    assert {r["edge"] for r in table} == {None, "run-in", "run-out"}
    assert all(c["edge"] is None for c in critical)
    assert sum(r["prob_top5"] for r in table) == pytest.approx(5.0)
    stats = {(s["train_type"], s["pantograph"]): s for s in summary["contact_force"]}
    assert set(stats) == {("single unit", 0), ("double unit", 0), ("double unit", 1)}
    single = stats[("single unit", 0)]
    assert 110 <= single["mean_n"] <= 120 and 32 <= single["std_n"] <= 40  # the EN 50318 ranges at 300 km/h
    assert summary["ensemble"]["members"] == 4 and len(summary["ensemble"]["train_types"][1]["member_speeds_kmh"]) == 4
    # the plots and exports show one passage: the first type's member 0, said so in the summary
    first = summary["ensemble"]["train_types"][0]
    assert summary["histories_from"] == {
        "train_type": first["name"],
        "member": 0,
        "speed_kmh": first["member_speeds_kmh"][0],
    }
    assert all(s["section_m"] == summary["analysis_section_m"] for s in summary["contact_force"])
    assert any("illustrative" in w for w in summary["warnings"])
    assert any("mean over 4 simulated passages" in w for w in summary["warnings"])  # every dropper goes slack
    for name, resp in reference["plots"].items():
        assert resp.status_code == 200 and resp.headers["content-type"] == "image/png", name
        assert resp.content.startswith(PNG) and len(resp.content) > 5000, name
    detail = reference["detail"].json()
    assert len(detail["time_s"]) <= 500 and len(detail["bottom_force_n"]) == len(detail["time_s"])
    assert sum(detail["cycles"]["counts"]) > 0 and detail["critical_end"] in ("top", "bottom")
    assert detail["life"]["id"] == "5-1" and len(detail["member_damage_per_passage"]["double unit"]) == 4


def test_restart_while_running_gives_the_uninterrupted_result(reference: dict[str, Any], tmp_path: Path) -> None:
    server = Server(tmp_path).start()
    try:
        with server.client() as c:
            job_id = c.post("/v1/assessments", json=REFERENCE).json()["id"]
            wait_running(c, job_id, stage="members")
        server.kill()
        server.start()
        with server.client() as c:
            job = wait_for(c, job_id, ("succeeded", "failed"))
            assert job["status"] == "succeeded", job.get("error")
            assert c.get(f"/v1/assessments/{job_id}/droppers").json() == reference["table"]
    finally:
        server.stop()
    with sqlite3.connect(tmp_path / "jobs.sqlite3") as con:
        assert con.execute("SELECT attempt FROM jobs WHERE id=?", (job_id,)).fetchone()[0] == 2


def test_cancel_a_running_job_and_a_crash_fails_only_its_job(tmp_path: Path) -> None:
    with running(tmp_path) as server, server.client() as c:
        body = {**ONE_TRAIN, "train": {"speed_kmh": 280}}
        job_id = c.post("/v1/assessments", json=body).json()["id"]
        wait_running(c, job_id)
        r = c.delete(f"/v1/assessments/{job_id}")
        assert r.status_code == 200 and r.json()["status"] == "cancelled"
        time.sleep(2.0)
        assert c.get(f"/v1/assessments/{job_id}").json()["status"] == "cancelled"

        # a worker that dies fails its job, and the server goes on
        body = {**ONE_TRAIN, "train": {"speed_kmh": 270}}
        victim = c.post("/v1/assessments", json=body).json()["id"]
        wait_running(c, victim, stage="members")
        time.sleep(0.3)
        with sqlite3.connect(tmp_path / "jobs.sqlite3") as con:
            pid = con.execute("SELECT worker_pid FROM jobs WHERE id=?", (victim,)).fetchone()[0]
        os.kill(pid, signal.SIGKILL)
        job = wait_for(c, victim, ("failed", "succeeded"), timeout_s=60)
        assert job["status"] == "failed" and "died" in job["error"], job
        assert c.get("/health").json()["status"] == "ok"
        small = c.post("/v1/assessments", json=SMALL).json()["id"]
        assert wait_for(c, small, ("succeeded", "failed"))["status"] == "succeeded"


def test_a_crash_requeues_the_other_job_of_the_broken_pool(tmp_path: Path) -> None:
    """Two jobs run; one worker is killed: its job fails, the other (its worker stopped by the
    broken pool, not by its job) runs again and succeeds on its second attempt."""
    with running(tmp_path) as server, server.client() as c:
        victim = c.post("/v1/assessments", json={**ONE_TRAIN, "train": {"speed_kmh": 260}}).json()["id"]
        innocent = c.post("/v1/assessments", json={**ONE_TRAIN, "train": {"speed_kmh": 250}}).json()["id"]
        wait_running(c, victim, stage="members")
        wait_running(c, innocent)
        with sqlite3.connect(tmp_path / "jobs.sqlite3") as con:
            pid = con.execute("SELECT worker_pid FROM jobs WHERE id=?", (victim,)).fetchone()[0]
        os.kill(pid, signal.SIGKILL)
        job = wait_for(c, victim, ("failed", "succeeded"), timeout_s=60)
        assert job["status"] == "failed" and "died" in job["error"], job
        job = wait_for(c, innocent, ("failed", "succeeded"))
        assert job["status"] == "succeeded", job
    with sqlite3.connect(tmp_path / "jobs.sqlite3") as con:
        assert con.execute("SELECT attempt FROM jobs WHERE id=?", (innocent,)).fetchone()[0] == 2
        assert con.execute("SELECT attempt FROM jobs WHERE id=?", (victim,)).fetchone()[0] == 1


def test_ten_concurrent_submissions_all_complete(tmp_path: Path) -> None:
    import concurrent.futures

    with running(tmp_path) as server:

        def submit(i: int) -> str:
            with server.client() as c:
                body = {**SMALL, "traffic": {"trains_per_day": 40 + i}}
                r = c.post("/v1/assessments", json=body)
                assert r.status_code == 202, r.text
                return str(r.json()["id"])

        with concurrent.futures.ThreadPoolExecutor(10) as pool:
            ids = list(pool.map(submit, range(10)))
        assert len(set(ids)) == 10
        with server.client() as c:
            jobs = [wait_for(c, i, ("succeeded", "failed")) for i in ids]
            assert all(j["status"] == "succeeded" for j in jobs), [j.get("error") for j in jobs]
            # the traffic differs, the simulation does not: lives scale inversely with trains a day
            lives = [c.get(f"/v1/assessments/{i}/droppers").json()[0]["life_years"] for i in ids]
            for i, life in enumerate(lives):
                assert life * (40 + i) == pytest.approx(lives[0] * 40, rel=1e-9)


def test_a_job_past_the_runtime_limit_fails_with_a_clear_error(tmp_path: Path) -> None:
    with running(tmp_path, DROPPERLIFE_JOB_TIMEOUT_S="1") as server, server.client() as c:
        job_id = c.post("/v1/assessments", json=ONE_TRAIN).json()["id"]
        job = wait_for(c, job_id, ("failed", "succeeded"), timeout_s=120)
        assert job["status"] == "failed"
        assert "runtime limit of 1 s" in job["error"] and "DROPPERLIFE_JOB_TIMEOUT_S" in job["error"]
