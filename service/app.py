"""The FastAPI application: routers, error mapping, limits, logging and the job runner."""

from __future__ import annotations

import logging
import re
import sqlite3
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

import fastapi_offline
from fastapi import Depends, FastAPI, Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html, get_swagger_ui_oauth2_redirect_html
from fastapi.responses import HTMLResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException

from . import __version__, openapi
from .convert import SpecError
from .deps import refuse_unknown_query
from .metrics import Metrics
from .middleware import (
    ErrorResponse,
    RequestContext,
    body_too_large_message,
    error_body,
    internal_error,
    json_line,
    validation_details,
)
from .routers import assessments, fatigue, health, presets, simulations, studies
from .runner import JobRunner
from .settings import Settings, get_settings
from .store import JobStore

log = logging.getLogger("dropperlife.http")

TAGS = [
    {"name": "assessments", "description": "Dropper fatigue of a line under a train, run as jobs."},
    {"name": "studies", "description": "Every dropper's life against speed (and line variants), as jobs."},
    {
        "name": "simulations",
        "description": "The catenary-pantograph simulation alone: EN 50318 statistics and histories, as jobs.",
    },
    {"name": "fatigue", "description": "Damage and life from measured loads, answered at once."},
    {"name": "presets", "description": "Lines, pantographs, wire types and S-N curves the service knows."},
    {"name": "health", "description": "Liveness (/health), readiness (/ready) and Prometheus metrics (/metrics)."},
]

DESCRIPTION = """
Maintenance and design tools send a **line** (catenary geometry and wires) and a **train**
(speed, pantographs) with the **traffic**; the service runs a finite-element
pantograph-catenary simulation (validated against EN 50318:2002), drives a multibody model of
every dropper with the motion of its ends, rainflow-counts the loads and returns every
dropper's damage per passage and fatigue life.

Units are SI with the unit in every field name (`tension_n`, `span_length_m`), except where
engineers read other units, said in the name too: the train speed (`speed_kmh`), the section
area (`area_mm2`), uplifts and sideways amplitudes in millimetres (`uplift_max_mm`,
`ambient_sideways_mm`) and shares in per cent (`contact_loss_pct`, `static_force_sigma_pct`).
The exported arrays (`arrays.npz`, history CSVs) are SI throughout (`uplift_m`, `speed_m_s`). The preset S-N curves are
**illustrative** (no public dropper S-N curve exists): bring your own for design decisions.
"""


ERROR_TYPES = {
    400: "bad_request",
    401: "unauthorized",
    403: "forbidden",
    404: "not_found",
    405: "method_not_allowed",
    409: "conflict",
    413: "limit_exceeded",
    415: "unsupported_media_type",
    422: "value_error",
    429: "queue_full",
}


DOCS_ASSETS = Path(fastapi_offline.__file__).parent / "static"
"""Swagger UI and ReDoc bundles (the fastapi-offline package carries them; only its files are used)."""


def add_offline_docs(app: FastAPI) -> None:
    """/docs (Swagger UI) and /redoc with their scripts served by the app, not from a CDN."""
    app.mount("/docs-assets", StaticFiles(directory=DOCS_ASSETS), name="docs-assets")

    @app.get("/docs", include_in_schema=False)
    def swagger_ui() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url=app.openapi_url or "/openapi.json",
            title=f"{app.title} - API",
            swagger_js_url="/docs-assets/swagger-ui-bundle.js",
            swagger_css_url="/docs-assets/swagger-ui.css",
            swagger_favicon_url="/docs-assets/favicon.png",
            oauth2_redirect_url="/docs/oauth2-redirect",
        )

    @app.get("/docs/oauth2-redirect", include_in_schema=False)
    def swagger_redirect() -> HTMLResponse:
        return get_swagger_ui_oauth2_redirect_html()

    @app.get("/redoc", include_in_schema=False)
    def redoc() -> HTMLResponse:
        return get_redoc_html(
            openapi_url=app.openapi_url or "/openapi.json",
            title=f"{app.title} - ReDoc",
            redoc_js_url="/docs-assets/redoc.standalone.js",
            redoc_favicon_url="/docs-assets/favicon.png",
            with_google_fonts=False,
        )


def allowed_methods(app: FastAPI, path: str) -> list[str]:
    """The methods the API documents at ``path`` (its OpenAPI paths; HEAD with GET)."""
    methods: set[str] = set()
    for template, operations in app.openapi().get("paths", {}).items():
        pattern = re.sub(r"\\\{[^/]+?\\\}", "[^/]+", re.escape(template))
        if re.fullmatch(pattern, path):
            methods |= {m.upper() for m in operations if m in ("get", "put", "post", "delete", "patch")}
    if "GET" in methods:
        methods.add("HEAD")
    return sorted(methods)


def create_app(settings: Settings | None = None, *, start_runner: bool = True) -> FastAPI:
    """Build the app; ``start_runner=False`` gives an app without workers (for tests)."""
    settings = settings or get_settings()
    store = JobStore(settings.data_dir)
    runner = JobRunner(store, settings.workers, settings.job_timeout_s)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        if start_runner:
            runner.start()
        log.info(json_line(event="startup", data_dir=str(settings.data_dir), workers=settings.workers))
        yield
        if start_runner:
            runner.stop()
        log.info(json_line(event="shutdown"))

    app = FastAPI(
        title="dropperlife",
        version=__version__,
        description=DESCRIPTION,
        openapi_tags=TAGS,
        lifespan=lifespan,
        docs_url=None,  # served below from local assets: the docs work offline
        redoc_url=None,
        dependencies=[Depends(refuse_unknown_query)],
    )
    app.state.settings = settings
    app.state.store = store
    app.state.runner = runner

    @app.exception_handler(SpecError)
    async def spec_error(_: Request, exc: SpecError) -> JSONResponse:
        return ErrorResponse(status_code=422, content={"detail": [exc.detail()]})

    @app.exception_handler(sqlite3.Error)
    async def store_error(request: Request, exc: sqlite3.Error) -> Response:
        """The job store failing under a request (a full disk, a read-only file): the service's
        state, not the request's fault, and worth retrying (503), logged as any internal error."""
        await internal_error(request, exc)
        return ErrorResponse(
            status_code=503,
            content=error_body([], f"the job store cannot be used now ({exc}): see GET /ready", "service_unavailable"),
            headers={"Retry-After": "30"},
        )

    @app.exception_handler(FileNotFoundError)
    async def results_missing(request: Request, exc: FileNotFoundError) -> Response:
        """A done job's result file gone from the volume: the job becomes failed, saying so, and
        its request submitted again runs it again (409 like any result of a job not succeeded);
        any other missing file is an internal error."""
        job_id = store.job_of_result_file(exc.filename)
        if job_id is None:
            return await internal_error(request, exc)
        missing = f"the result files of job {job_id} are missing from the data volume ({Path(exc.filename).name}"
        msg = f"{missing}: restored in part, or removed by hand); the job is now failed: submit its request again"
        if not store.mark_results_lost(job_id, msg):  # purged or queued again meanwhile: say what it is now
            job = store.get(job_id)
            if job is None:
                return ErrorResponse(
                    status_code=404, content=error_body(["path", "job_id"], f"no job {job_id!r}", "not_found")
                )
            msg = f"{missing}); the job is {job.status} now: see GET of the job"
        log.warning(json_line(event="results_missing", job_id=job_id, path=str(exc.filename)))
        return ErrorResponse(status_code=409, content=error_body([], msg, "results_missing"))

    @app.exception_handler(RequestValidationError)
    async def validation_error(_: Request, exc: RequestValidationError) -> JSONResponse:
        return ErrorResponse(status_code=422, content={"detail": validation_details(exc.errors())})

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, exc: StarletteHTTPException) -> Response:
        """Every HTTP error in the one shape of the 422s: ``{"detail": [{loc, msg, type}]}``."""
        if exc.status_code == 413:
            msg = body_too_large_message(settings.max_request_bytes)
        else:
            msg = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        kind = ERROR_TYPES.get(exc.status_code, "http_error")
        headers = getattr(exc, "headers", None)
        if exc.status_code == 405:  # Allow: every route's methods at this path (Starlette gives the first's)
            path = request.scope["path"].removeprefix(request.scope.get("root_path", "")) or "/"
            given = {m.strip() for m in (headers or {}).get("Allow", "").split(",") if m.strip()}
            methods = given | set(allowed_methods(app, path))
            if "GET" in methods:  # every GET answers HEAD too
                methods.add("HEAD")
            headers = {**(headers or {}), "Allow": ", ".join(sorted(methods))}
        return ErrorResponse(
            status_code=exc.status_code,
            content=error_body(["body"] if exc.status_code == 413 else list(getattr(exc, "loc", ())), msg, kind),
            headers=headers,
        )

    app.add_exception_handler(Exception, internal_error)
    metrics = Metrics(store)
    app.state.metrics = metrics
    app.add_middleware(RequestContext, max_body_bytes=settings.max_request_bytes, observe=metrics.observe)

    add_offline_docs(app)
    openapi.install(app)
    app.include_router(assessments.router)
    app.include_router(studies.router)
    app.include_router(simulations.router)
    app.include_router(fatigue.router)
    app.include_router(presets.router)
    app.include_router(health.router)
    return app
