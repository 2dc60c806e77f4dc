"""/v1/studies: every dropper's life against speed (and line variants), as jobs."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, Request, Response

from models.assessment import edge_spans, line_dropper_ids, selected_droppers

from ..convert import LimitError, SpecError, assessment_from_request, check_statics
from ..deps import RunnerDep, SettingsDep, StoreDep
from ..middleware import JsonRoute
from ..schemas import EXAMPLE_STUDY, StudyPage, StudyRequest, StudyStatus
from ..security import CallerDep, ReadGuard
from ..store import JobRecord, JobStore
from ..studies import case_requests
from . import jobs
from .assessments import check_limits

router = APIRouter(prefix="/v1/studies", tags=["studies"], route_class=JsonRoute, dependencies=[ReadGuard])
KIND = "study"


def _status(job: JobRecord) -> StudyStatus:
    base = f"/v1/studies/{job.id}"
    links = {"self": base}
    if job.status == "succeeded":
        links["life_plot"] = f"{base}/plots/life.png"
    return StudyStatus(**jobs.status_fields(job), result=job.summary, links=links)


@router.post(
    "",
    status_code=202,
    operation_id="createStudy",
    summary="Submit a speed study (202 with the job; the same request again gives the same job)",
    response_model=StudyStatus,
)
def create_study(
    req: Annotated[StudyRequest, Body(openapi_examples={"speeds": {"summary": "five speeds", "value": EXAMPLE_STUDY}})],
    response: Response,
    store: StoreDep,
    runner: RunnerDep,
    settings: SettingsDep,
    caller: CallerDep,
) -> StudyStatus:
    names = [v.name for v in req.variants or []]
    if len(set(names)) != len(names) or "base" in names:
        raise SpecError(("variants",), "variant names must be distinct and not 'base'")
    for i, v in enumerate(req.variants or []):
        if "preset" in v.line.model_fields_set:
            raise SpecError(
                ("variants", i, "line", "preset"),
                "a variant starts from the study's line, so its preset would be ignored: leave it out and give the "
                "fields that differ (or study the other line as a study of its own)",
            )
    known = jobs.known(store, response, req, KIND, router.prefix)
    if known is not None:  # the same request again: its job, without its lines' statics solved again
        return _status(known)
    jobs.refuse_when_full(store, settings)
    cases = []
    runs = 0
    for name, speed, case in case_requests(req):  # first what costs nothing: each case built, the limits
        try:
            a = assessment_from_request(case)
            check_limits(a, settings, one_train=True, spec=case.line)
        except SpecError as exc:
            raise study_error(req, name, speed, exc) from exc
        runs += a.ensemble.members * len(a.traffic)
        cases.append((name, speed, case, a))
    if runs > settings.max_member_runs:
        raise LimitError(
            ("speeds_kmh",),
            f"{len(req.speeds_kmh)} speeds x {1 + len(names)} lines x {a.ensemble.members} members = {runs} "
            f"simulated passages exceed the limit of {settings.max_member_runs} of one job "
            "(DROPPERLIFE_MAX_MEMBER_RUNS): fewer speeds, variants or members",
        )
    built: set[str] = set()
    base_ids: tuple[str, ...] | None = None
    base_edges = (0, 0)
    for name, speed, case, a in cases:  # then each line's statics, once (the speeds of a line share them)
        if name in built:
            continue
        built.add(name)
        prefix: tuple[str | int, ...] = () if name == "base" else ("variants", names.index(name))
        try:
            check_statics(a.line, a.settings.element_length_m, case.line)
        except SpecError as exc:
            raise study_error(req, name, speed, exc) from exc
        all_ids = line_dropper_ids(a.line)
        ids = tuple(all_ids[i] for i in selected_droppers(a))
        edges = edge_spans(a)
        if base_ids is None:
            base_ids, base_edges = ids, edges
        elif edges != base_edges and ids == base_ids:
            raise SpecError(
                (*prefix, "line"),
                f"on variant {name!r}: it changes the run-in and run-out spans ({edges[0]} and {edges[1]} against the "
                f"base line's {base_edges[0]} and {base_edges[1]}), so the same droppers would be ranked by other "
                "rules; keep the number of spans, or give options.run_in_spans / run_out_spans",
            )
        elif ids != base_ids:
            replaced = (
                " (its uniform layout fields replaced the line's spans with the preset's layout: give the "
                "variant spans instead)"
                if req.line.spans is not None and (case.line.spans is None)
                else ""
            )
            raise SpecError(
                (*prefix, "line"),
                f"a variant must keep the droppers the study assesses ({len(base_ids)} on the base line, "
                f"{len(ids)} here, or other ids){replaced}: its cases are compared dropper by dropper; "
                "study a line of another layout as a study of its own",
            )
    return _status(jobs.submit(store, runner, settings, response, req, KIND, router.prefix, caller.name))


def _job(store: JobStore, job_id: str) -> JobRecord:
    return jobs.find(store, job_id, KIND)


@router.get(
    "",
    operation_id="listStudies",
    summary="Studies, newest first, by pages (filter by status)",
    response_model=StudyPage,
    responses={400: {"description": "A cursor this service did not give"}},
)
def list_studies(
    store: StoreDep, status: jobs.StatusFilter = None, limit: jobs.Limit = 50, cursor: jobs.Cursor = None
) -> StudyPage:
    return StudyPage(**jobs.listing(store, KIND, status, limit, cursor, router.prefix, _status))


@router.get("/{job_id}", operation_id="getStudy", summary="Status and results of a study", response_model=StudyStatus)
def get_study(job_id: str, store: StoreDep, request: Request, response: Response) -> Any:
    return jobs.status_or_not_modified(request, response, _job(store, job_id), _status)


@router.delete(
    "/{job_id}",
    operation_id="cancelStudy",
    summary="Cancel a queued or running study; with purge=true remove a finished one and its files",
    response_model=StudyStatus | None,
    responses=jobs.CANCEL_RESPONSES,
)
def cancel_study(job_id: str, store: StoreDep, caller: CallerDep, purge: jobs.Purge = False) -> Any:
    return jobs.cancel_or_purge(store, job_id, KIND, caller, purge, _status)


@router.get(
    "/{job_id}/plots/life.png",
    operation_id="getStudyPlot",
    summary="Dropper life against speed (PNG)",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}}},
)
def get_study_plot(job_id: str, store: StoreDep, request: Request) -> Response:
    job = jobs.finished(store, job_id, KIND)
    headers = jobs.cache_headers(job)
    if jobs.client_has(request, headers["ETag"]):
        return Response(status_code=304, headers=headers)
    png = (store.result_dir(job_id) / "life.png").read_bytes()
    return Response(content=png, media_type="image/png", headers=headers)


def study_error(req: StudyRequest, name: str, speed: float, exc: SpecError) -> SpecError:
    """A case's 422 at the study's own field (the loc the user sent): a speed (or a member's
    draw about it, the scatter being the default's) at ``speeds_kmh[i]``; on a variant, a field of
    its line that it gave at ``variants[i].line``, another field of the line (the base's, which it
    kept) at ``variants[i].line`` as a whole, and any other field (options, traffic, fatigue, the
    train) where the study has it; the variant named in the message."""
    on = "" if name == "base" else f"on variant {name!r}: "
    if exc.loc in (("train", "speed_kmh"), ("train", "speed_sigma_kmh")):
        return SpecError(("speeds_kmh", req.speeds_kmh.index(speed)), on + exc.msg, exc.kind)
    if name == "base":
        return exc
    i = [v.name for v in req.variants or []].index(name)
    if exc.loc[:1] == ("line",):
        given = req.variants[i].line.model_fields_set if req.variants else set()
        loc = exc.loc if len(exc.loc) > 1 and exc.loc[1] in given else ("line",)
        return SpecError(("variants", i, *loc), exc.msg if loc == exc.loc else on + exc.msg, exc.kind)
    return SpecError(exc.loc, on + exc.msg, exc.kind)
