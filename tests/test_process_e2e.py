"""Failures of the processes that run a job, end to end against real servers.

In each stage of a member (catenary, droppers, fatigue), for an assessment and for a study on
the local pool: kill -9 of the server, of the job worker and of a member process, and SIGTERM
of the server. After each: no process the server started is left (found by walking the process
tree with psutil while the member is in the stage), the job is requeued or failed within 10 s
with a clear message, and a requeued job's result is identical to an uninterrupted run.

The stage is found, and held for a few seconds, by the test probe ``tests/probe/sitecustomize.py``
(on the servers' PYTHONPATH): it changes no result.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import psutil
import pytest

from .test_service_e2e import SMALL, Server

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="process-tree checks need Linux"),
]

PROBE = Path(__file__).parent / "probe"
STUDY: dict[str, Any] = {
    "line": {"preset": "en50318-2002", "n_spans": 3},
    "speeds_kmh": [250],
    "traffic": {"trains_per_day": 50},
    "options": {"droppers": {"spans": [2, 2]}, "ensemble": {"members": 2}},
}
KINDS = {"assessment": ("/v1/assessments", SMALL), "study": ("/v1/studies", STUDY)}
DEADLINE_S = 10.0


def probe_env(probe_dir: Path, stage: str | None, hold_s: float = 6.0, **env: str) -> dict[str, str]:
    return {
        "PYTHONPATH": os.pathsep.join([str(PROBE), *filter(None, [os.environ.get("PYTHONPATH")])]),
        "DROPPERLIFE_PROBE_DIR": str(probe_dir),
        "DROPPERLIFE_PROBE_STAGE": stage or "",
        "DROPPERLIFE_PROBE_HOLD_S": str(hold_s),
        "DROPPERLIFE_WORKERS": "1",
        "DROPPERLIFE_MEMBER_PROCESSES": "2",
        **env,
    }


def descendants(pid: int) -> dict[int, float]:
    """pid -> create time of every live descendant of pid (a pid may be reused: compare both)."""
    try:
        return {p.pid: p.create_time() for p in psutil.Process(pid).children(recursive=True)}
    except psutil.NoSuchProcess:
        return {}


def alive(procs: dict[int, float]) -> list[int]:
    out = []
    for pid, created in procs.items():
        try:
            p = psutil.Process(pid)
            if p.create_time() == created and p.status() != psutil.STATUS_ZOMBIE:
                out.append(pid)
        except psutil.NoSuchProcess:
            pass
    return out


def wait_gone(procs: dict[int, float], timeout_s: float = DEADLINE_S) -> tuple[float, list[int]]:
    """Seconds until none of procs lives (or the timeout), and the survivors then (killed after)."""
    t0 = time.monotonic()
    while (left := alive(procs)) and time.monotonic() - t0 < timeout_s:
        time.sleep(0.05)
    took = time.monotonic() - t0
    for pid in left:  # leave nothing to the next test
        try:
            psutil.Process(pid).kill()
        except psutil.NoSuchProcess:
            pass
    return took, left


def describe(pids: list[int]) -> list[str]:
    out = []
    for pid in pids:
        try:
            out.append(f"{pid} {' '.join(psutil.Process(pid).cmdline())[:120]}")
        except psutil.NoSuchProcess:
            out.append(f"{pid} (gone)")
    return out


def wait_stage(probe_dir: Path, stage: str, timeout_s: float = 120.0) -> list[int]:
    """PIDs of the member processes that entered the stage (waits for the first)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        found = [int(p.name.split(".")[1]) for p in probe_dir.glob(f"{stage}.*")]
        if found:
            return found
        time.sleep(0.05)
    raise AssertionError(f"no member reached the {stage} stage")


def job_of(c: httpx.Client, kind: str, job_id: str) -> dict[str, Any]:
    job: dict[str, Any] = c.get(f"{KINDS[kind][0]}/{job_id}").json()
    return job


def wait_job(
    c: httpx.Client, kind: str, job_id: str, statuses: tuple[str, ...], timeout_s: float = 300.0
) -> tuple[float, dict[str, Any]]:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        job = job_of(c, kind, job_id)
        if job["status"] in statuses:
            return time.monotonic() - t0, job
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} did not reach {statuses} within {timeout_s} s: {job}")


def result_of(c: httpx.Client, kind: str, job_id: str) -> Any:
    job = job_of(c, kind, job_id)
    if kind == "study":
        return job["result"]
    return {"summary": job["summary"], "table": c.get(f"/v1/assessments/{job_id}/droppers").json()}


def attempts(data_dir: Path, job_id: str) -> int:
    with sqlite3.connect(data_dir / "jobs.sqlite3") as con:
        return int(con.execute("SELECT attempt FROM jobs WHERE id=?", (job_id,)).fetchone()[0])


def worker_pid(data_dir: Path, job_id: str) -> int:
    with sqlite3.connect(data_dir / "jobs.sqlite3") as con:
        return int(con.execute("SELECT worker_pid FROM jobs WHERE id=?", (job_id,)).fetchone()[0])


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Each kind's result run without interruption (same probe, nothing held)."""
    out = {}
    base = tmp_path_factory.mktemp("uninterrupted")
    (base / "probe").mkdir()
    server = Server(base / "data", **probe_env(base / "probe", None)).start()
    try:
        with server.client() as c:
            for kind, (path, body) in KINDS.items():
                job_id = c.post(path, json=body).json()["id"]
                _, job = wait_job(c, kind, job_id, ("succeeded", "failed"))
                assert job["status"] == "succeeded", job
                out[kind] = result_of(c, kind, job_id)
    finally:
        server.stop()
    return out


@pytest.fixture
def dirs(tmp_path: Path) -> Iterator[tuple[Path, Path]]:
    (tmp_path / "probe").mkdir()
    yield tmp_path / "data", tmp_path / "probe"


STAGES = ["catenary", "droppers", "fatigue"]


def hold(probe_dir: Path, stage: str) -> None:
    """From now on the probe holds the members in ``stage`` ('' = none); earlier marks cleared."""
    for f in probe_dir.glob("*.*"):
        f.unlink()
    (probe_dir / "STAGE").write_text(stage)


@pytest.mark.parametrize("kind", list(KINDS))
@pytest.mark.parametrize("how", ["kill-server", "sigterm-server"])
def test_server_killed_or_stopped_in_each_stage_leaves_no_process_and_the_job_reruns_identically(
    kind: str, how: str, dirs: tuple[Path, Path], uninterrupted: dict[str, Any]
) -> None:
    """One job, interrupted in the catenary, then (requeued) in the droppers, then in the fatigue
    stage; its fourth attempt runs through and gives the uninterrupted result."""
    data_dir, probe_dir = dirs
    server = Server(data_dir, **probe_env(probe_dir, None))
    job_id = ""
    try:
        for stage in STAGES:
            hold(probe_dir, stage)
            server.start()
            assert server.proc is not None
            if not job_id:
                with server.client() as c:
                    job_id = c.post(KINDS[kind][0], json=KINDS[kind][1]).json()["id"]
            members = wait_stage(probe_dir, stage)
            procs = descendants(server.proc.pid)
            assert set(members) <= set(procs) and worker_pid(data_dir, job_id) in procs, (members, procs)
            t0 = time.monotonic()
            if how == "kill-server":
                server.kill()
            else:
                server.proc.send_signal(signal.SIGTERM)  # as docker stop: the server alone
                server.proc.wait(timeout=DEADLINE_S + 5)
                exited = time.monotonic() - t0
                assert exited < DEADLINE_S, f"the server took {exited:.1f} s to stop"
            took, left = wait_gone(procs)
            assert not left, f"left {took:.1f} s after the {how} in the {stage} stage: {describe(left)}"
            print(f"{kind} {stage} {how}: all {len(procs)} processes gone {time.monotonic() - t0:.2f} s after")
        hold(probe_dir, "")
        server.start()
        with server.client() as c:
            _, job = wait_job(c, kind, job_id, ("succeeded", "failed"))
            assert job["status"] == "succeeded", job
            assert result_of(c, kind, job_id) == uninterrupted[kind]
        assert attempts(data_dir, job_id) == 4
    finally:
        server.stop()


@pytest.mark.parametrize("kind", list(KINDS))
@pytest.mark.parametrize("victim", ["job-worker", "member"])
def test_a_killed_worker_or_member_in_each_stage_fails_its_job_within_seconds_and_leaves_no_process(
    kind: str, victim: str, dirs: tuple[Path, Path]
) -> None:
    data_dir, probe_dir = dirs
    server = Server(data_dir, **probe_env(probe_dir, None))
    server.start()
    try:
        with server.client() as c:
            for n, stage in enumerate(STAGES):
                hold(probe_dir, stage)
                body = {**KINDS[kind][1], "traffic": {"trains_per_day": 50 + n}}  # a new job each time
                job_id = c.post(KINDS[kind][0], json=body).json()["id"]
                members = wait_stage(probe_dir, stage)
                worker = worker_pid(data_dir, job_id)
                procs = descendants(worker)
                os.kill(worker if victim == "job-worker" else members[0], signal.SIGKILL)
                took, job = wait_job(c, kind, job_id, ("failed", "queued", "succeeded"), timeout_s=60)
                assert took < DEADLINE_S, f"the job noticed the killed {victim} after {took:.1f} s: {job}"
                assert job["status"] == "failed" and "died" in job["error"] and "exit code -9" in job["error"], job
                gone, left = wait_gone(procs if victim == "job-worker" else {p: procs[p] for p in procs if p != worker})
                assert not left, f"left {gone:.1f} s after the kill: {describe(left)}"
                print(f"{kind} {stage} kill {victim}: failed {took:.2f} s after ({job['error']}); no process left")
            hold(probe_dir, "")  # the server goes on
            job_id = c.post(KINDS[kind][0], json={**KINDS[kind][1], "traffic": {"trains_per_day": 60}}).json()["id"]
            _, job = wait_job(c, kind, job_id, ("succeeded", "failed"))
            assert job["status"] == "succeeded", job
    finally:
        server.stop()


def test_a_killed_worker_started_by_a_later_job_is_noticed_at_once(dirs: tuple[Path, Path]) -> None:
    """The pool starts a worker per submission, after waking its manager thread, which then
    does not watch the new worker: killed, its job stayed 'running' until another job ended
    (for ever, with long jobs). The runner wakes the pool when one of its workers is dead."""
    data_dir, probe_dir = dirs
    server = Server(data_dir, **probe_env(probe_dir, None, hold_s=300.0, DROPPERLIFE_WORKERS="2"))
    server.start()
    try:
        with server.client() as c:
            hold(probe_dir, "droppers")
            first = c.post("/v1/assessments", json=SMALL).json()["id"]
            wait_stage(probe_dir, "droppers")
            second = c.post("/v1/assessments", json={**SMALL, "traffic": {"trains_per_day": 51}}).json()["id"]
            deadline = time.monotonic() + 60
            while len(list(probe_dir.glob("droppers.*"))) < 4 and time.monotonic() < deadline:
                time.sleep(0.05)
            worker = worker_pid(data_dir, second)
            procs = descendants(worker)
            os.kill(worker, signal.SIGKILL)
            took, job = wait_job(c, "assessment", second, ("failed", "succeeded"), timeout_s=60)
            assert took < DEADLINE_S and job["status"] == "failed" and "died" in job["error"], (took, job)
            _, left = wait_gone(procs)
            assert not left, describe(left)
            hold(probe_dir, "")
            _, job = wait_job(c, "assessment", first, ("succeeded", "failed"))
            assert job["status"] == "succeeded", job  # queued again when the pool broke, then run through
            print(f"the later job's worker killed: failed {took:.2f} s after; the other job ran again")
        assert attempts(data_dir, first) == 2
    finally:
        server.stop()


@pytest.mark.parametrize("kind", list(KINDS))
def test_a_job_past_its_time_limit_ends_its_members_and_frees_its_slot(kind: str, dirs: tuple[Path, Path]) -> None:
    """The limit is checked every half second while members run: the job fails at the limit,
    its member processes end, and the next job starts on the freed worker."""
    data_dir, probe_dir = dirs
    limit = 4.0
    env = probe_env(probe_dir, "droppers", hold_s=300.0, DROPPERLIFE_JOB_TIMEOUT_S=str(limit))
    server = Server(data_dir, **env)
    server.start()
    try:
        with server.client() as c:
            path, body = KINDS[kind]
            first = c.post(path, json=body).json()["id"]
            second = c.post(path, json={**body, "traffic": {"trains_per_day": 51}}).json()["id"]
            t0 = time.monotonic()
            wait_stage(probe_dir, "droppers")
            procs = descendants(worker_pid(data_dir, first))
            assert len(procs) >= 2, procs
            _, job = wait_job(c, kind, first, ("failed", "succeeded"), timeout_s=60)
            failed_after = time.monotonic() - t0
            assert job["status"] == "failed" and f"runtime limit of {limit:g} s" in job["error"], job
            assert failed_after < limit + DEADLINE_S, f"failed {failed_after:.1f} s after submission"
            took, left = wait_gone(procs)
            assert not left, f"members left {took:.1f} s after the job failed: {describe(left)}"
            started, job = wait_job(c, kind, second, ("running", "failed", "succeeded"), timeout_s=DEADLINE_S)
            print(
                f"{kind}: failed {failed_after:.2f} s after submission (limit {limit:g} s), members gone "
                f"{took:.2f} s later, next job running {started:.2f} s later"
            )
    finally:
        server.stop()


# --- Dask -----------------------------------------------------------------------------------------


def free_address() -> str:
    from .test_service_e2e import free_port

    return f"tcp://127.0.0.1:{free_port()}"


def test_an_unreachable_dask_scheduler_fails_the_job_at_once(tmp_path: Path) -> None:
    address = free_address()  # nothing listens there
    server = Server(tmp_path, DROPPERLIFE_DASK_SCHEDULER=address).start()
    try:
        with server.client() as c:
            job_id = c.post("/v1/studies", json=STUDY).json()["id"]
            took, job = wait_job(c, "study", job_id, ("failed", "succeeded"), timeout_s=60)
            assert job["status"] == "failed" and "unreachable" in job["error"] and address in job["error"], job
            assert "time_step_s" not in job["error"], job  # not a numerical failure
            assert took < DEADLINE_S, took
            print(f"unreachable scheduler: failed {took:.2f} s after submission: {job['error']}")
    finally:
        server.stop()


@pytest.mark.parametrize("kind", list(KINDS))
def test_a_dask_scheduler_without_workers_fails_the_job_within_its_timeout(kind: str, tmp_path: Path) -> None:
    from distributed import LocalCluster

    with LocalCluster(n_workers=0, processes=True, dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        server = Server(tmp_path, DROPPERLIFE_DASK_SCHEDULER=address, DROPPERLIFE_DASK_TIMEOUT_S="2").start()
        try:
            with server.client() as c:
                job_id = c.post(KINDS[kind][0], json=KINDS[kind][1]).json()["id"]
                took, job = wait_job(c, kind, job_id, ("failed", "succeeded"), timeout_s=60)
                assert job["status"] == "failed", job
                assert f"no Dask workers connected to {address} within 2 s" in job["error"], job
                assert job["error"].startswith("the job could not run") and "time_step_s" not in job["error"], job
                assert took < DEADLINE_S, took
                print(f"{kind}, scheduler without workers: failed {took:.2f} s after submission: {job['error']}")
        finally:
            server.stop()


@pytest.fixture
def probed_cluster(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[str, Path]]:
    """A Dask LocalCluster whose worker processes carry the stage probe (held in the droppers)."""
    from distributed import LocalCluster

    probe_dir = tmp_path / "probe"
    probe_dir.mkdir()
    for k, v in probe_env(probe_dir, "droppers").items():
        if k.startswith("DROPPERLIFE_PROBE") or k == "PYTHONPATH":
            monkeypatch.setenv(k, v)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        yield cluster.scheduler_address, probe_dir


@pytest.mark.parametrize("how", ["kill-server", "sigterm-server", "kill-dask-worker"])
def test_a_study_on_dask_survives_or_fails_cleanly(
    how: str, tmp_path: Path, probed_cluster: tuple[str, Path], uninterrupted: dict[str, Any]
) -> None:
    """On Dask the members run in the cluster's processes, not the server's: a killed server or
    job worker leaves none of its own; the requeued study gives the local pool's result; a killed
    Dask worker's task is rerun by the cluster and the study still gives it. (A killed job worker
    is the runner's business whatever the executor: the tests above.)"""
    address, probe_dir = probed_cluster
    data_dir = tmp_path / "data"
    server = Server(data_dir, DROPPERLIFE_DASK_SCHEDULER=address, DROPPERLIFE_WORKERS="1")
    server.start()
    try:
        assert server.proc is not None
        with server.client() as c:
            job_id = c.post("/v1/studies", json=STUDY).json()["id"]
            members = wait_stage(probe_dir, "droppers")
            procs = descendants(server.proc.pid)
            t0 = time.monotonic()
            if how == "kill-dask-worker":
                os.kill(members[0], signal.SIGKILL)
                _, job = wait_job(c, "study", job_id, ("failed", "succeeded"))
                assert job["status"] == "succeeded", job
                assert {**job["result"], "executor": "local"} == uninterrupted["study"]
                print(f"dask, {how}: the cluster reran the task, the study succeeded with the uninterrupted result")
                return
        if how == "kill-server":
            server.kill()
        else:
            server.proc.send_signal(signal.SIGTERM)
            server.proc.wait(timeout=DEADLINE_S + 5)
            assert time.monotonic() - t0 < DEADLINE_S
        took, left = wait_gone(procs)
        assert not left, f"left {took:.1f} s after the {how}: {describe(left)}"
        print(f"dask, {how}: the server's processes gone {time.monotonic() - t0:.2f} s after")
        server.start()
        with server.client() as c:
            _, job = wait_job(c, "study", job_id, ("succeeded", "failed"))
            assert job["status"] == "succeeded", job
            assert {**job["result"], "executor": "local"} == uninterrupted["study"]
        assert attempts(data_dir, job_id) == 2
    finally:
        server.stop()
