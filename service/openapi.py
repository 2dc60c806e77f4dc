"""The OpenAPI document completed with every error response of every operation.

One table says which errors an operation can answer (from what it is: has a body, takes a job
id, needs an API key, submits a job, reads a finished result, pages); all of them share the one
error shape, :class:`service.schemas.ErrorResponse`.
"""

from __future__ import annotations

import json
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from .deps import UNCHECKED_QUERY_PATHS
from .schemas import ErrorResponse

ERRORS: dict[int, str] = {
    400: "A malformed parameter (such as a cursor this service did not give)",
    401: "No API key (header X-API-Key) where the service has keys",
    403: "An API key that is not valid",
    404: "No such job, dropper, plot or preset",
    409: "The job is not in a state for this (results need a succeeded job; cancel needs a queued or running one)",
    413: "The request body is larger than the limit (setting DROPPERLIFE_MAX_REQUEST_BYTES)",
    415: "The request body is not declared JSON (content-type application/json)",
    422: "Invalid, physically impossible, or beyond a size limit; loc names the field",
    429: "The queue is full (setting DROPPERLIFE_MAX_QUEUE); retry after the Retry-After header's seconds",
    500: "An internal error; msg gives the request id under which the server logged it",
    503: "The job store cannot be used now (a read-only file, a full disk: GET /ready says); retry after the "
    "Retry-After header's seconds",
}

NOT_MODIFIED = "Not modified: If-None-Match names the current ETag (no body)"

PATH_PARAMETERS = {
    "job_id": "The job's id, as its submission answered it (the same request always gets the same id)",
    "dropper_id": "A dropper's id, 'span-k' (the k-th dropper of span span, in position order)",
    "name": "Which plot or history (the values listed)",
    "kind": "Which presets (the values listed)",
}

HEADERS = {
    "Location": "The job's URL",
    "Retry-After": "Seconds to wait before trying again",
    "ETag": "The result's tag, for If-None-Match",
    "Cache-Control": "private, max-age=86400 for a succeeded job's result; no-cache where it may still change",
    "Content-Disposition": 'attachment; filename="<job id>-<name>"',
}

RESULTS = {
    "listDroppers",
    "getDropper",
    "getPlot",
    "getStudyPlot",
    "exportDroppers",
    "exportArrays",
    "exportDropperHistories",
    "exportDropperCycles",
    "cancelAssessment",
    "cancelStudy",
    "cancelSimulation",
    "getSimulationHistories",
    "exportSimulationHistory",
    "exportSimulationArrays",
    "getSimulationPlot",
}
SUBMISSIONS = {"createAssessment", "createStudy", "createSimulation"}
PAGES = {"listAssessments", "listStudies", "listSimulations"}
STATUSES = {"getAssessment", "getStudy", "getSimulation"}
TAGGED = STATUSES | {op for op in RESULTS if not op.startswith("cancel")}
"""The reads that answer with an ETag (a finished job's), and 304 to If-None-Match."""
DOWNLOADS = {op for op in RESULTS if op.startswith("export")}
STORE_PATHS = ("/v1/assessments", "/v1/studies", "/v1/simulations", "/health")
"""The operations that read or write the job store (503 when it cannot be used; /ready's own 503
is its checks, in its own shape)."""


def error_codes(path: str, operation: dict[str, Any]) -> list[int]:
    """The error statuses ``operation`` (at ``path``) can answer."""
    op_id = operation.get("operationId", "")
    codes = [500]
    if "requestBody" in operation:
        codes += [400, 413, 415, 422]  # 400: a Content-Length that is no number
    elif operation.get("parameters") or path not in UNCHECKED_QUERY_PATHS:
        codes.append(422)  # a query or path parameter out of its range, or one the endpoint does not take
    if "{job_id}" in path:
        codes.append(404)
    if path.startswith(STORE_PATHS):
        codes.append(503)
    if operation.get("security"):
        codes += [401, 403]
    if op_id in SUBMISSIONS:
        codes.append(429)
    if op_id in RESULTS:
        codes.append(409)
    if op_id in PAGES:
        codes.append(400)
    return sorted(set(codes))


def complete(schema: dict[str, Any]) -> dict[str, Any]:
    """Add every operation's error responses (keeping descriptions already written)."""
    components = schema.setdefault("components", {}).setdefault("schemas", {})
    error_schema = ErrorResponse.model_json_schema(ref_template="#/components/schemas/{model}")
    components.update(error_schema.pop("$defs", {}))
    components["ErrorResponse"] = error_schema
    content = {"application/json": {"schema": {"$ref": "#/components/schemas/ErrorResponse"}}}
    for path, item in schema.get("paths", {}).items():
        for operation in item.values():
            op_id = operation.get("operationId", "")
            responses = operation.setdefault("responses", {})
            for code in error_codes(path, operation):
                entry = responses.setdefault(str(code), {})
                entry.setdefault("description", ERRORS[code])
                entry["content"] = content
            for parameter in operation.get("parameters", []):
                if parameter.get("in") == "path" and parameter["name"] in PATH_PARAMETERS:
                    parameter.setdefault("description", PATH_PARAMETERS[parameter["name"]])
            named: dict[str, tuple[str, ...]] = {"429": ("Retry-After",), "503": ("Retry-After",)}
            if op_id in SUBMISSIONS:
                named["202"] = ("Location",)
            if op_id in TAGGED:
                responses.setdefault("304", {"description": NOT_MODIFIED})
                named["200"] = ("ETag", "Cache-Control", *(("Content-Disposition",) if op_id in DOWNLOADS else ()))
            for status, headers in named.items():
                if status in responses:
                    responses[status].setdefault("headers", {}).update(
                        {h: {"description": HEADERS[h], "schema": {"type": "string"}} for h in headers}
                    )
    # FastAPI's own 422 shape, which no operation answers (every error is ErrorResponse)
    for unused in ("HTTPValidationError", "ValidationError"):  # the second is only the first's
        if f'"#/components/schemas/{unused}"' not in json.dumps(schema):
            components.pop(unused, None)
    return schema


def install(app: FastAPI) -> None:
    """``app.openapi()`` returns the completed document (built once)."""

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = complete(
                get_openapi(
                    title=app.title,
                    version=app.version,
                    description=app.description,
                    routes=app.routes,
                    tags=app.openapi_tags,
                )
            )
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
