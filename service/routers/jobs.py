"""What the assessment and study routers share: submit with idempotency and the queue limit,
find, require finished, cancel."""

from __future__ import annotations

import hashlib
import json
from typing import Any

from fastapi import HTTPException, Response
from pydantic import BaseModel

from ..runner import JobRunner
from ..settings import Settings
from ..store import JobRecord, JobStore, QueueFull


def status_fields(job: JobRecord) -> dict[str, Any]:
    """The fields every job's status has (id, status, stage, progress, times, timings, error)."""
    return {
        "id": job.id,
        "status": job.status,
        "stage": job.stage,
        "progress": job.progress,
        "created_at": job.created_at,
        "started_at": job.started_at,
        "finished_at": job.finished_at,
        "timings_s": job.timings,
        "error": job.error,
    }


def canonical(req: BaseModel, kind: str) -> tuple[str, str]:
    """The request with every default filled in, as sorted JSON, and its SHA-256 (kind-salted)."""
    text = json.dumps(req.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return text, hashlib.sha256(f"{kind}:{text}".encode()).hexdigest()


def submit(
    store: JobStore,
    runner: JobRunner,
    settings: Settings,
    response: Response,
    req: BaseModel,
    kind: str,
    base_path: str,
) -> JobRecord:
    """Queue the request (or return its existing job); 429 with Retry-After when the queue is full."""
    text, digest = canonical(req, kind)
    try:
        job, _ = store.submit(f"{kind[0]}{digest[:23]}", kind, text, digest, max_queued=settings.max_queue)
    except QueueFull:
        raise HTTPException(
            429,
            detail=f"the queue is full ({settings.max_queue} jobs, DROPPERLIFE_MAX_QUEUE); retry later",
            headers={"Retry-After": "30"},
        ) from None
    runner.notify()
    response.headers["Location"] = f"{base_path}/{job.id}"
    return job


def find(store: JobStore, job_id: str, kind: str) -> JobRecord:
    job = store.get(job_id)
    if job is None or job.kind != kind:
        raise HTTPException(404, detail=f"no {kind} {job_id!r}")
    return job


def finished(store: JobStore, job_id: str, kind: str) -> JobRecord:
    job = find(store, job_id, kind)
    if job.status != "succeeded":
        raise HTTPException(409, detail=f"{kind} {job_id} is {job.status}, not succeeded")
    return job


def cancel(store: JobStore, job_id: str, kind: str) -> JobRecord:
    job = find(store, job_id, kind)
    if job.status not in ("queued", "running"):
        raise HTTPException(
            409, detail=f"{kind} {job_id} is {job.status}; only queued or running jobs can be cancelled"
        )
    cancelled = store.cancel(job_id)
    assert cancelled is not None
    return cancelled
