"""Job storage: a SQLite database (WAL) plus one result folder per job under the data directory.

Every call opens its own connection, so the store is safe to use from the server's threads and
from the worker processes at once. A job's ``attempt`` counter makes writes from a worker that
has been superseded (after a restart, a crash or a cancellation) harmless: they only land while
the job is running under that attempt. A purged job leaves its last attempt behind, so the same
request submitted again counts on from it and a worker of the purged run can never write it.
"""

from __future__ import annotations

import json
import os
import shutil
import sqlite3
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY,
    kind TEXT NOT NULL,
    request_hash TEXT NOT NULL UNIQUE,
    request_json TEXT NOT NULL,
    status TEXT NOT NULL,
    stage TEXT,
    progress REAL NOT NULL DEFAULT 0,
    attempt INTEGER NOT NULL DEFAULT 0,
    created_at REAL NOT NULL,
    started_at REAL,
    finished_at REAL,
    error TEXT,
    timings_json TEXT NOT NULL DEFAULT '{}',
    summary_json TEXT,
    worker_pid INTEGER,
    owner TEXT
);
CREATE INDEX IF NOT EXISTS jobs_status ON jobs (status, created_at);
CREATE INDEX IF NOT EXISTS jobs_kind ON jobs (kind, created_at, id);
CREATE TABLE IF NOT EXISTS purged_attempts (id TEXT PRIMARY KEY, attempt INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS write_probe (id INTEGER PRIMARY KEY);
CREATE TABLE IF NOT EXISTS stage_totals (
    kind TEXT NOT NULL,
    stage TEXT NOT NULL,
    count INTEGER NOT NULL,
    seconds REAL NOT NULL,
    PRIMARY KEY (kind, stage)
);
"""

ADD_STAGES = (
    "INSERT INTO stage_totals (kind, stage, count, seconds) VALUES (?, ?, 1, ?) "
    "ON CONFLICT (kind, stage) DO UPDATE SET count = count + 1, seconds = seconds + excluded.seconds"
)
"""A succeeded job's stage times added to the running totals (which a purge leaves alone)."""


@dataclass(frozen=True)
class JobRecord:
    id: str
    kind: str
    request_hash: str
    request_json: str
    status: str
    stage: str | None
    progress: float
    attempt: int
    created_at: float
    started_at: float | None
    finished_at: float | None
    error: str | None
    timings: dict[str, float]
    summary: dict[str, Any] | None
    owner: str | None = None
    """Name of the API key that submitted the job (None without keys)."""
    worker_pid: int | None = None
    """The process running the current attempt, once it reported it (None before)."""

    @classmethod
    def from_row(cls, row: sqlite3.Row) -> JobRecord:
        return cls(
            id=row["id"],
            kind=row["kind"],
            request_hash=row["request_hash"],
            request_json=row["request_json"],
            status=row["status"],
            stage=row["stage"],
            progress=row["progress"],
            attempt=row["attempt"],
            created_at=row["created_at"],
            started_at=row["started_at"],
            finished_at=row["finished_at"],
            error=row["error"],
            timings=json.loads(row["timings_json"]),
            summary=json.loads(row["summary_json"]) if row["summary_json"] else None,
            owner=row["owner"],
            worker_pid=row["worker_pid"],
        )


class QueueFull(Exception):
    """The queue holds its limit of jobs."""

    def __init__(self, queued: int) -> None:
        super().__init__(f"{queued} jobs queued")
        self.queued = queued


class JobStore:
    def __init__(self, data_dir: Path) -> None:
        self.data_dir = Path(data_dir)
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self.db_path = self.data_dir / "jobs.sqlite3"
        self.results_dir = self.data_dir / "results"
        self.results_dir.mkdir(exist_ok=True)
        with self._connect() as con:
            con.execute("PRAGMA journal_mode=WAL")
            had_totals = con.execute("SELECT 1 FROM sqlite_master WHERE name = 'stage_totals'").fetchone()
            con.executescript(SCHEMA)
            if not had_totals:  # a database made before the totals: start them from its succeeded jobs
                for r in con.execute("SELECT kind, timings_json FROM jobs WHERE status = 'succeeded'").fetchall():
                    for stage, seconds in json.loads(r["timings_json"] or "{}").items():
                        con.execute(ADD_STAGES, (r["kind"], stage, float(seconds)))
            columns = {r[1] for r in con.execute("PRAGMA table_info(jobs)")}
            if "owner" not in columns:  # a database made before jobs had owners
                con.execute("ALTER TABLE jobs ADD COLUMN owner TEXT")

    @contextmanager
    def _connect(self) -> Iterator[sqlite3.Connection]:
        con = sqlite3.connect(self.db_path, timeout=30.0, isolation_level=None)
        con.row_factory = sqlite3.Row
        try:
            yield con
        finally:
            con.close()

    def result_dir(self, job_id: str) -> Path:
        return self.results_dir / job_id

    def job_of_result_file(self, path: str | os.PathLike[str] | None) -> str | None:
        """The job whose result folder holds ``path`` (None for a path elsewhere)."""
        if path is None:
            return None
        try:
            parts = Path(path).resolve().relative_to(self.results_dir.resolve()).parts
        except ValueError:
            return None
        return parts[0] if parts else None

    def mark_results_lost(self, job_id: str, error: str) -> bool:
        """succeeded -> failed for a job whose result files are gone from the volume (a partial
        restore, a hand-cleaned folder), so that its request submitted again runs it again."""
        with self._connect() as con:
            cur = con.execute(
                "UPDATE jobs SET status='failed', error=?, summary_json=NULL WHERE id=? AND status='succeeded'",
                (error, job_id),
            )
            return cur.rowcount == 1

    # --- submission ---------------------------------------------------------------------------

    def submit(
        self,
        job_id: str,
        kind: str,
        request_json: str,
        request_hash: str,
        max_queued: int | None = None,
        owner: str | None = None,
    ) -> tuple[JobRecord, bool]:
        """Queue a job, or return the existing one for the same request (True if newly queued).

        A failed or cancelled job submitted again is queued again under the same id. With
        ``max_queued``, a job that would be queued beyond that many raises :class:`QueueFull`;
        the count and the insert are one transaction, so concurrent submissions cannot pass it.
        ``owner``: the submitting key's name, kept by a new job (a job queued again gets the new
        submitter; the same request while it is queued or done stays the first submitter's).
        """
        now = time.time()
        with self._connect() as con:
            con.execute("BEGIN IMMEDIATE")
            row = con.execute("SELECT * FROM jobs WHERE request_hash = ?", (request_hash,)).fetchone()
            if max_queued is not None and (row is None or row["status"] in ("failed", "cancelled")):
                queued = con.execute("SELECT COUNT(*) FROM jobs WHERE status = 'queued'").fetchone()[0]
                if queued >= max_queued:
                    con.execute("ROLLBACK")
                    raise QueueFull(int(queued))
            if row is None:
                con.execute(
                    "INSERT INTO jobs (id, kind, request_hash, request_json, status, created_at, owner, attempt) "
                    "VALUES (?, ?, ?, ?, 'queued', ?, ?, "
                    "COALESCE((SELECT attempt FROM purged_attempts WHERE id = ?), 0))",
                    (job_id, kind, request_hash, request_json, now, owner, job_id),
                )
                created = True
            elif row["status"] in ("failed", "cancelled"):
                con.execute(
                    "UPDATE jobs SET status='queued', stage=NULL, progress=0, started_at=NULL, "
                    "finished_at=NULL, error=NULL, timings_json='{}', summary_json=NULL, created_at=?, owner=? "
                    "WHERE id=?",
                    (now, owner, row["id"]),
                )
                created = True
            else:
                created = False
            con.execute("COMMIT")
            job = con.execute("SELECT * FROM jobs WHERE request_hash = ?", (request_hash,)).fetchone()
        if created:
            shutil.rmtree(self.result_dir(job["id"]), ignore_errors=True)
        return JobRecord.from_row(job), created

    def find(self, request_hash: str) -> JobRecord | None:
        with self._connect() as con:
            row = con.execute("SELECT * FROM jobs WHERE request_hash = ?", (request_hash,)).fetchone()
        return JobRecord.from_row(row) if row else None

    def get(self, job_id: str) -> JobRecord | None:
        with self._connect() as con:
            row = con.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return JobRecord.from_row(row) if row else None

    def count(self, *statuses: str) -> int:
        marks = ",".join("?" * len(statuses))
        with self._connect() as con:
            return int(con.execute(f"SELECT COUNT(*) FROM jobs WHERE status IN ({marks})", statuses).fetchone()[0])

    def queued(self, limit: int) -> list[str]:
        with self._connect() as con:
            rows = con.execute(
                "SELECT id FROM jobs WHERE status='queued' ORDER BY created_at LIMIT ?", (limit,)
            ).fetchall()
        return [r["id"] for r in rows]

    # --- the life of a job ------------------------------------------------------------------

    def claim(self, job_id: str) -> int | None:
        """queued -> running; returns the new attempt number, or None if it was not queued."""
        with self._connect() as con:
            con.execute("BEGIN IMMEDIATE")
            cur = con.execute(
                "UPDATE jobs SET status='running', attempt=attempt+1, started_at=?, stage=NULL, progress=0, "
                "worker_pid=NULL WHERE id=? AND status='queued'",
                (time.time(), job_id),
            )
            attempt = None
            if cur.rowcount:
                attempt = int(con.execute("SELECT attempt FROM jobs WHERE id=?", (job_id,)).fetchone()[0])
            con.execute("COMMIT")
        return attempt

    def progress(self, job_id: str, attempt: int, stage: str, fraction: float, timings: dict[str, float]) -> bool:
        """Record progress; False if the job is no longer running under this attempt."""
        with self._connect() as con:
            cur = con.execute(
                "UPDATE jobs SET stage=?, progress=?, timings_json=? WHERE id=? AND attempt=? AND status='running'",
                (stage, float(fraction), json.dumps(timings), job_id, attempt),
            )
            return cur.rowcount == 1

    def finish(
        self,
        job_id: str,
        attempt: int,
        status: str,
        *,
        summary: dict[str, Any] | None = None,
        error: str | None = None,
        timings: dict[str, float] | None = None,
    ) -> bool:
        """running -> succeeded/failed/cancelled for this attempt; False if superseded. A job that
        succeeds adds its stage times to the running totals of the metrics."""
        with self._connect() as con:
            con.execute("BEGIN IMMEDIATE")
            cur = con.execute(
                "UPDATE jobs SET status=?, finished_at=?, summary_json=?, error=?, "
                "timings_json=COALESCE(?, timings_json), "
                "progress=CASE WHEN ?='succeeded' THEN 1 ELSE progress END "
                "WHERE id=? AND attempt=? AND status='running'",
                (
                    status,
                    time.time(),
                    json.dumps(summary) if summary is not None else None,
                    error,
                    json.dumps(timings) if timings is not None else None,
                    status,
                    job_id,
                    attempt,
                ),
            )
            done = cur.rowcount == 1
            if done and status == "succeeded":
                row = con.execute("SELECT kind, timings_json FROM jobs WHERE id = ?", (job_id,)).fetchone()
                for stage, seconds in json.loads(row["timings_json"] or "{}").items():
                    con.execute(ADD_STAGES, (row["kind"], stage, float(seconds)))
            con.execute("COMMIT")
            return done

    def cancel(self, job_id: str) -> JobRecord | None:
        """Cancel a queued or running job (a running worker stops at its next progress report)."""
        with self._connect() as con:
            con.execute(
                "UPDATE jobs SET status='cancelled', finished_at=? WHERE id=? AND status IN ('queued','running')",
                (time.time(), job_id),
            )
        return self.get(job_id)

    def set_worker(self, job_id: str, attempt: int, pid: int) -> None:
        with self._connect() as con:
            con.execute("UPDATE jobs SET worker_pid=? WHERE id=? AND attempt=?", (pid, job_id, attempt))

    def worker_pid(self, job_id: str) -> int | None:
        with self._connect() as con:
            row = con.execute("SELECT worker_pid FROM jobs WHERE id=?", (job_id,)).fetchone()
        return None if row is None or row[0] is None else int(row[0])

    def release(self, job_id: str, attempt: int) -> bool:
        """running -> queued for this attempt (the job is run again from the start)."""
        with self._connect() as con:
            cur = con.execute(
                "UPDATE jobs SET status='queued', stage=NULL, progress=0 WHERE id=? AND attempt=? AND status='running'",
                (job_id, attempt),
            )
            return cur.rowcount == 1

    def page(
        self, kind: str, status: str | None, limit: int, before: tuple[float, str] | None = None
    ) -> list[JobRecord]:
        """Jobs of ``kind``, newest first, at most ``limit``; ``before`` = (created_at, id) of the
        last job of the previous page (keyset pagination: stable while jobs are added)."""
        where, args = ["kind = ?"], [kind]
        if status is not None:
            where.append("status = ?")
            args.append(status)
        if before is not None:
            where.append("(created_at < ? OR (created_at = ? AND id < ?))")
            args.extend([before[0], before[0], before[1]])  # type: ignore[list-item]
        with self._connect() as con:
            rows = con.execute(
                f"SELECT * FROM jobs WHERE {' AND '.join(where)} ORDER BY created_at DESC, id DESC LIMIT ?",
                (*args, limit),
            ).fetchall()
        return [JobRecord.from_row(r) for r in rows]

    def statistics(self) -> tuple[dict[tuple[str, str], int], dict[tuple[str, str], tuple[int, float]]]:
        """Jobs by (kind, status), and (count, total seconds) of each (kind, stage) over every job
        that ever succeeded here (running totals: a purge does not take them back, so the metrics'
        summary never goes down)."""
        with self._connect() as con:
            counts = {
                (r["kind"], r["status"]): int(r["n"])
                for r in con.execute("SELECT kind, status, COUNT(*) AS n FROM jobs GROUP BY kind, status")
            }
            stages = {
                (r["kind"], r["stage"]): (int(r["count"]), float(r["seconds"]))
                for r in con.execute("SELECT kind, stage, count, seconds FROM stage_totals")
            }
        return counts, stages

    def ping(self) -> None:
        """Raise if the database cannot be read (readiness)."""
        with self._connect() as con:
            con.execute("SELECT 1 FROM jobs LIMIT 1").fetchall()

    def check_writable(self) -> None:
        """Raise if the database or the results folder cannot be written (readiness): a write
        rolled back (SQLite opens a file it may not write read-only, and a transaction alone
        does not find out) and a file made and removed in the results folder."""
        with self._connect() as con:
            con.execute("BEGIN IMMEDIATE")
            try:
                con.execute("INSERT OR REPLACE INTO write_probe (id) VALUES (1)")
            finally:
                con.execute("ROLLBACK")
        with tempfile.NamedTemporaryFile(dir=self.results_dir, prefix=".ready-"):
            pass

    def purge(self, job_id: str) -> bool:
        """Delete a finished (succeeded, failed or cancelled) job and its result files; False if
        it is queued, running or unknown. Its last attempt number is kept (see the module)."""
        with self._connect() as con:
            con.execute("BEGIN IMMEDIATE")
            con.execute(
                "INSERT OR REPLACE INTO purged_attempts (id, attempt) SELECT id, attempt FROM jobs "
                "WHERE id = ? AND status IN ('succeeded', 'failed', 'cancelled')",
                (job_id,),
            )
            cur = con.execute(
                "DELETE FROM jobs WHERE id = ? AND status IN ('succeeded', 'failed', 'cancelled')", (job_id,)
            )
            gone = cur.rowcount == 1
            con.execute("COMMIT")
        if gone:
            shutil.rmtree(self.result_dir(job_id), ignore_errors=True)
        return gone

    def requeue_interrupted(self) -> int:
        """Jobs left running by a stopped server are queued again (nothing accepted is lost)."""
        with self._connect() as con:
            cur = con.execute("UPDATE jobs SET status='queued', stage=NULL, progress=0 WHERE status='running'")
            return cur.rowcount
