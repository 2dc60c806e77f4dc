"""GET /health (liveness), /ready (readiness: the store, the pool, Dask) and /metrics."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request, Response
from fastapi.responses import JSONResponse
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

from .. import __version__
from ..deps import RunnerDep, SettingsDep, StoreDep
from ..schemas import HealthOut, ReadyOut

router = APIRouter(tags=["health"])


@router.get("/health", operation_id="health", summary="Liveness and queue state", response_model=HealthOut)
def health(store: StoreDep, runner: RunnerDep) -> dict[str, object]:
    return {
        "status": "ok",
        "version": __version__,
        "workers": runner.workers,
        "queued": store.count("queued"),
        "running": store.count("running"),
    }


def dask_workers(address: str, timeout_s: float) -> int:
    """Workers connected to the Dask scheduler (raises when it does not answer in time)."""
    from distributed import Client

    from ..studies import _probe_scheduler

    _probe_scheduler(address, timeout_s)
    with Client(address, timeout=f"{timeout_s}s", set_as_default=False) as client:
        return len(client.scheduler_info(n_workers=-1).get("workers", {}))


@router.get(
    "/ready",
    operation_id="ready",
    summary="Readiness: the job store, the worker pool and, when configured, Dask with its workers",
    response_model=ReadyOut,
    responses={503: {"description": "Not ready: the checks say which part is not", "model": ReadyOut}},
)
def ready(store: StoreDep, runner: RunnerDep, settings: SettingsDep) -> Any:
    checks: dict[str, dict[str, Any]] = {}
    try:
        store.ping()
        checks["store"] = {"ok": True}
    except Exception as exc:  # any failure to read the database means not ready
        checks["store"] = {"ok": False, "reason": f"the job database cannot be read ({exc})"}
    else:
        try:
            store.check_writable()
        except Exception as exc:  # jobs could be neither queued nor finished, nor results saved
            checks["store"] = {"ok": False, "reason": f"the job store cannot be written ({exc})"}
    reason = runner.ready
    checks["pool"] = {"ok": reason is None, "workers": runner.workers} | ({"reason": reason} if reason else {})
    if settings.dask_scheduler:
        try:
            n = dask_workers(settings.dask_scheduler, min(settings.dask_timeout_s, 5.0))
            checks["dask"] = {"ok": n > 0, "address": settings.dask_scheduler, "workers": n} | (
                {} if n else {"reason": "no workers are connected to the scheduler"}
            )
        except Exception as exc:  # unreachable, timed out, refused: not ready, with the reason
            checks["dask"] = {"ok": False, "address": settings.dask_scheduler, "reason": str(exc)}
    ok = all(c["ok"] for c in checks.values())
    return JSONResponse(status_code=200 if ok else 503, content={"status": "ready" if ok else "not ready", **checks})


@router.get(
    "/metrics",
    operation_id="metrics",
    summary="Prometheus metrics: requests, latencies, jobs by state, queue length, stage durations",
    response_class=Response,
    responses={200: {"content": {CONTENT_TYPE_LATEST: {}}}},
)
def metrics(request: Request) -> Response:
    return Response(generate_latest(request.app.state.metrics.registry), media_type=CONTENT_TYPE_LATEST)
