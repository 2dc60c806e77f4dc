"""FastAPI dependencies (``Annotated`` aliases) for the routers."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request
from fastapi.dependencies.models import Dependant
from fastapi.exceptions import RequestValidationError
from fastapi.routing import APIRoute

from .runner import JobRunner
from .settings import Settings
from .store import JobStore

UNCHECKED_QUERY_PATHS = frozenset({"/health", "/ready", "/metrics"})
"""Endpoints that take no input and are called by infrastructure (probes, scrapers), which may
add a cache-buster such as ``?_=123``: their query is not checked."""


async def refuse_unknown_query(request: Request) -> None:
    """422 for a query parameter the endpoint does not take: it would be ignored (a misspelled
    ``max_point=10`` gave every history at the default resolution), located at it. Not on the
    documentation pages (left out of the API's schema: Swagger's OAuth callback carries ``code``
    and ``state``) nor on :data:`UNCHECKED_QUERY_PATHS`."""
    route = request.scope.get("route")
    if not isinstance(route, APIRoute) or not route.include_in_schema or route.path in UNCHECKED_QUERY_PATHS:
        return
    known = _query_names(route.dependant)
    for name in request.query_params:
        if name not in known:
            takes = ", ".join(sorted(known)) or "none"
            reason = f"this endpoint takes no query parameter {name!r} (it would be ignored); it takes: {takes}"
            raise RequestValidationError([{"loc": ("query", name), "msg": reason, "type": "extra_forbidden"}])


def _query_names(dependant: Dependant) -> set[str]:
    """The query parameters of an endpoint and of its dependencies."""
    names = {param.alias for param in dependant.query_params}
    for sub in dependant.dependencies:
        names |= _query_names(sub)
    return names


def get_store(request: Request) -> JobStore:
    store: JobStore = request.app.state.store
    return store


def get_runner(request: Request) -> JobRunner:
    runner: JobRunner = request.app.state.runner
    return runner


def get_app_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


StoreDep = Annotated[JobStore, Depends(get_store)]
RunnerDep = Annotated[JobRunner, Depends(get_runner)]
SettingsDep = Annotated[Settings, Depends(get_app_settings)]
