"""What the job routers (assessments, studies, simulations) share: submit with idempotency and
the queue limit, find, require finished, list by pages, status with ETag, cancel and purge."""

from __future__ import annotations

import base64
import binascii
import hashlib
import json
import math
from collections.abc import Callable
from typing import Annotated, Any
from urllib.parse import urlencode

from fastapi import HTTPException, Query, Request, Response
from pydantic import BaseModel

from ..runner import JobRunner
from ..schemas import JobStatus
from ..security import Caller, may_change
from ..settings import Settings
from ..store import JobRecord, JobStore, QueueFull

ANYONE = Caller(None)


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


def _unsigned_zeros(value: Any) -> Any:
    """``value`` with every -0.0 as 0.0 (equal numbers, one request: -0.0 made another job)."""
    if isinstance(value, float):
        return 0.0 if value == 0.0 else value
    if isinstance(value, dict):
        return {k: _unsigned_zeros(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_unsigned_zeros(v) for v in value]
    return value


def canonical(req: BaseModel, kind: str) -> tuple[str, str]:
    """The request with every default filled in, as sorted JSON, and its SHA-256 (kind-salted)."""
    text = json.dumps(_unsigned_zeros(req.model_dump(mode="json")), sort_keys=True, separators=(",", ":"))
    return text, hashlib.sha256(f"{kind}:{text}".encode()).hexdigest()


def queue_full(settings: Settings) -> HTTPException:
    """The 429 of a full queue, with when to retry."""
    return HTTPException(
        429,
        detail=f"the queue is full ({settings.max_queue} jobs, DROPPERLIFE_MAX_QUEUE); retry later",
        headers={"Retry-After": "30"},
    )


def refuse_when_full(store: JobStore, settings: Settings) -> None:
    """429 before a new request is validated when the queue is full already (a study's statics
    cost 1.4 s before the 429 that :func:`submit` gives); :func:`submit` checks again atomically."""
    if store.count("queued") >= settings.max_queue:
        raise queue_full(settings)


def submit(
    store: JobStore,
    runner: JobRunner,
    settings: Settings,
    response: Response,
    req: BaseModel,
    kind: str,
    base_path: str,
    owner: str | None = None,
) -> JobRecord:
    """Queue the request (or return its existing job); 429 with Retry-After when the queue is full."""
    text, digest = canonical(req, kind)
    try:
        job, _ = store.submit(f"{kind[0]}{digest[:23]}", kind, text, digest, max_queued=settings.max_queue, owner=owner)
    except QueueFull:
        raise queue_full(settings) from None
    runner.notify()
    response.headers["Location"] = f"{base_path}/{job.id}"
    return job


def known(store: JobStore, response: Response, req: BaseModel, kind: str, base_path: str) -> JobRecord | None:
    """The job of this very request if it is queued, running or done (what :func:`submit` would
    return), so that sending it again costs no validation (a study's statics took 7.6 s); None for
    a request not seen, or whose job failed or was cancelled (it is validated and queued again)."""
    _, digest = canonical(req, kind)
    job = store.find(digest)
    if job is None or job.kind != kind or job.status in ("failed", "cancelled"):
        return None
    response.headers["Location"] = f"{base_path}/{job.id}"
    return job


def find(store: JobStore, job_id: str, kind: str) -> JobRecord:
    job = store.get(job_id)
    if job is None or job.kind != kind:
        raise Located(404, ("path", "job_id"), f"no {kind} {job_id!r}")
    return job


def finished(store: JobStore, job_id: str, kind: str) -> JobRecord:
    job = find(store, job_id, kind)
    if job.status != "succeeded":
        raise HTTPException(409, detail=f"{kind} {job_id} is {job.status}, not succeeded")
    return job


def encode_cursor(job: JobRecord) -> str:
    """An opaque cursor: the (created_at, id) of the last job of a page."""
    return base64.urlsafe_b64encode(json.dumps([job.created_at, job.id]).encode()).decode().rstrip("=")


class Located(HTTPException):
    """An HTTP error located at the request part it is about (``loc``, as the 422s are)."""

    def __init__(self, status_code: int, loc: tuple[str, ...], detail: str) -> None:
        super().__init__(status_code, detail=detail)
        self.loc = loc


class CursorError(HTTPException):
    """400 for a cursor this service did not give, located at the query's ``cursor``."""

    loc = ("query", "cursor")

    def __init__(self) -> None:
        super().__init__(400, detail="cursor: not a cursor this service gave (use the page's next link)")


def decode_cursor(cursor: str) -> tuple[float, str]:
    try:
        created_at, job_id = json.loads(base64.urlsafe_b64decode(cursor + "=" * (-len(cursor) % 4)))
        if isinstance(created_at, bool) or not isinstance(created_at, int | float) or not isinstance(job_id, str):
            raise ValueError
        if not math.isfinite(created_at):  # json reads 1e400 as inf: no job was created then
            raise ValueError
        job_id.encode("utf-8")  # a lone surrogate (json reads "\ud800") is no id: UnicodeEncodeError
        return float(created_at), job_id
    except (ValueError, TypeError, binascii.Error, UnicodeError, RecursionError):
        raise CursorError from None


def page(
    store: JobStore, kind: str, status: str | None, limit: int, cursor: str | None
) -> tuple[list[JobRecord], str | None]:
    """One page of jobs, newest first, and the cursor of the next page (None on the last)."""
    jobs = store.page(kind, status, limit + 1, None if cursor is None else decode_cursor(cursor))
    more = len(jobs) > limit
    jobs = jobs[:limit]
    return jobs, encode_cursor(jobs[-1]) if more else None


def next_link(base_path: str, status: str | None, limit: int, cursor: str | None) -> str | None:
    if cursor is None:
        return None
    query = {"limit": limit, "cursor": cursor} | ({"status": status} if status else {})
    return f"{base_path}?{urlencode(query)}"


def authorize(job: JobRecord, caller: Caller, kind: str) -> None:
    """403 unless the caller may cancel or purge the job (its own key, or an admin key)."""
    if not may_change(caller, job.owner):
        raise HTTPException(403, detail=f"{kind} {job.id} was submitted with another API key (or use an admin key)")


def purge(store: JobStore, job_id: str, kind: str, caller: Caller = ANYONE) -> None:
    """Remove a finished job and its files (409 while it is queued or running)."""
    job = find(store, job_id, kind)
    authorize(job, caller, kind)
    if not store.purge(job_id):
        raise HTTPException(409, detail=f"{kind} {job_id} is {job.status}; cancel it before purging it")


def etag(job: JobRecord) -> str:
    """A finished job's results never change: its id, attempt and finish time name them."""
    return '"' + hashlib.sha256(f"{job.id}:{job.attempt}:{job.finished_at}".encode()).hexdigest()[:32] + '"'


def cache_headers(job: JobRecord, part: str = "") -> dict[str, str]:
    """ETag (of the job's result, or of one ``part`` of it) and Cache-Control: a succeeded job's
    result is kept a day; a failed or cancelled one's status may change (the same request
    submitted again runs it), so it is revalidated each time (``no-cache``)."""
    tag = etag(job) if not part else etag(job)[:-1] + f':{part}"'
    return {"ETag": tag, "Cache-Control": "private, max-age=86400" if job.status == "succeeded" else "no-cache"}


def client_has(request: Request, tag: str) -> bool:
    """The request's If-None-Match names ``tag``, by the weak comparison RFC 9110 13.1.2 asks for
    (``W/"x"`` matches ``"x"``), or is ``*``."""
    given = [t.strip() for t in request.headers.get("if-none-match", "").split(",")]
    opaque = tag.removeprefix("W/")
    return "*" in given or any(t.removeprefix("W/") == opaque for t in given if t)


def cached(request: Request, response: Response, job: JobRecord) -> Response | None:
    """Set ETag and Cache-Control for a finished job's result; a 304 when the client has it. The
    tag names what was asked for too (the route's path and query: a dropper's detail, its
    max_points), so one answer's tag never validates another's."""
    part = request.url.path.rsplit(job.id, 1)[-1].strip("/")
    query = "&".join(f"{k}={v}" for k, v in sorted(request.query_params.multi_items()))
    asked = hashlib.sha256(f"{part}?{query}".encode()).hexdigest()[:12] if part or query else ""
    headers = cache_headers(job, asked)
    if client_has(request, headers["ETag"]):
        return Response(status_code=304, headers=headers)
    response.headers.update(headers)
    return None


FINISHED = ("succeeded", "failed", "cancelled")
StatusFilter = Annotated[JobStatus | None, Query(description="Only jobs in this state")]
Limit = Annotated[int, Query(ge=1, le=200, description="Jobs per page")]
Cursor = Annotated[str | None, Query(description="next_cursor of the previous page")]
Purge = Annotated[bool, Query(description="Remove the finished job and its result files")]
CANCEL_RESPONSES: dict[int | str, dict[str, Any]] = {
    204: {"description": "Purged"},
    409: {"description": "Not cancellable, or not finished for a purge"},
}


def listing(
    store: JobStore,
    kind: str,
    status: str | None,
    limit: int,
    cursor: str | None,
    base_path: str,
    to_status: Callable[[JobRecord], Any],
) -> dict[str, Any]:
    """A page's fields (items without their summaries, next_cursor, links) for the page model.
    Each item's links are those of the job itself (built from its summary, then left out)."""
    items, next_cursor = page(store, kind, status, limit, cursor)

    def without_summary(job: JobRecord) -> Any:
        full = to_status(job)
        return full.model_copy(update=dict.fromkeys(set(type(full).model_fields) & {"summary", "result"}))

    return {
        "items": [without_summary(j) for j in items],
        "next_cursor": next_cursor,
        "links": {"next": next_link(base_path, status, limit, next_cursor)},
    }


def status_or_not_modified(
    request: Request, response: Response, job: JobRecord, to_status: Callable[[JobRecord], Any]
) -> Any:
    """A job's status; for a finished one with ETag, and 304 when the client has it."""
    if job.status in FINISHED and (not_modified := cached(request, response, job)) is not None:
        return not_modified
    return to_status(job)


def cancel_or_purge(
    store: JobStore, job_id: str, kind: str, caller: Caller, remove: bool, to_status: Callable[[JobRecord], Any]
) -> Any:
    """DELETE: cancel (the status), or with ``remove`` (``?purge=true``) remove a finished job (204)."""
    if remove:
        purge(store, job_id, kind, caller)
        return Response(status_code=204)
    return to_status(cancel(store, job_id, kind, caller))


def cancel(store: JobStore, job_id: str, kind: str, caller: Caller = ANYONE) -> JobRecord:
    job = find(store, job_id, kind)
    authorize(job, caller, kind)
    if job.status not in ("queued", "running"):
        raise HTTPException(
            409, detail=f"{kind} {job_id} is {job.status}; only queued or running jobs can be cancelled"
        )
    cancelled = store.cancel(job_id)
    assert cancelled is not None
    return cancelled


CSV = "text/csv; charset=utf-8"
CSV_RESPONSE: dict[int | str, dict[str, Any]] = {200: {"content": {"text/csv": {}}}}
"""The OpenAPI response of a CSV download."""


def download(content: bytes | str, media_type: str, job: JobRecord, name: str, request: Request) -> Response:
    """A finished job's file as an attachment ``<job id>-<name>``, with its ETag (304 when the
    client has it)."""
    headers = cache_headers(job, name) | {"Content-Disposition": f'attachment; filename="{job.id}-{name}"'}
    if client_has(request, headers["ETag"]):
        return Response(status_code=304, headers=headers)
    return Response(content=content, media_type=media_type, headers=headers)
