"""/v1/assessments: submit, follow, read and cancel dropper-fatigue assessments."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Body, HTTPException, Query, Request, Response

from models.assessment import passage_row
from models.line import Line
from models.pantograph import Train

from .. import exports, plots
from ..convert import Assessment, LimitError, Loc, assessment_from_request, check_statics
from ..deps import RunnerDep, SettingsDep, StoreDep
from ..middleware import JsonRoute
from ..pipeline import ARRAYS, load_arrays, load_table
from ..schemas import (
    EXAMPLE_ASSESSMENT,
    EXAMPLE_ONE_TRAIN,
    AssessmentPage,
    AssessmentRequest,
    AssessmentStatus,
    DropperDetail,
    DropperRow,
    LineSpec,
)
from ..security import CallerDep, ReadGuard
from ..settings import Settings
from ..store import JobRecord, JobStore
from . import jobs

router = APIRouter(prefix="/v1/assessments", tags=["assessments"], route_class=JsonRoute, dependencies=[ReadGuard])
KIND = "assessment"

EXAMPLES = {
    "en50318-mix": {
        "summary": "EN 50318:2002 reference line under a two-type mix",
        "description": "80 single units at 300 km/h and 40 double units (two pantographs 200 m apart) at 280 km/h a "
        "day, 32 passages per type, illustrative load curve.",
        "value": EXAMPLE_ASSESSMENT,
    },
    "en50318-300": {
        "summary": "EN 50318:2002 reference line, one train at 300 km/h",
        "description": "The reference catenary and pantograph, 120 trains a day, illustrative load curve.",
        "value": EXAMPLE_ONE_TRAIN,
    },
}


def check_line_limits(line: Line, element_length_m: float, settings: Settings, spec: LineSpec | None = None) -> None:
    """422 for a line beyond the service's size limits (spans, droppers, elements). ``spec``: the
    request's line, so that a line sent as ``spans`` is told so there (identical spans make a
    uniform Line, whose fields the request never named)."""
    as_spans = line.spans is not None or (spec is not None and spec.spans is not None)
    if line.n_spans > settings.max_spans:
        raise LimitError(
            ("line", "spans" if as_spans else "n_spans"),
            f"{line.n_spans} spans exceed the limit of {settings.max_spans} (DROPPERLIFE_MAX_SPANS)",
        )
    n_droppers = sum(line.droppers_per_span)
    if n_droppers > settings.max_droppers:
        raise LimitError(
            ("line", "spans" if as_spans else "dropper_positions_m"),
            f"{n_droppers} droppers exceed the limit of {settings.max_droppers} (DROPPERLIFE_MAX_DROPPERS)",
        )
    spans = line.n_spans + 2 * line.anchor_spans
    elements = sum(math.ceil(sp.length_m / element_length_m) for _, _, sp in line.modelled_spans())
    if elements > settings.max_elements:
        lengths = (
            f"{line.span_length_m:g} m"
            if line.spans is None
            else f"{min(line.span_lengths_m):g}-{max(line.span_lengths_m):g} m"
        )
        raise LimitError(
            ("options", "element_length_m"),
            f"{spans} spans of {lengths} in elements of {element_length_m:g} m make "
            f"{elements} elements, beyond the limit of {settings.max_elements} (DROPPERLIFE_MAX_ELEMENTS)",
        )


def check_passage_limits(
    line: Line,
    train: Train,
    slowest_m_s: float,
    time_step_s: float,
    loc: Loc,
    settings: Settings,
    run_length_m: float | None = None,
) -> None:
    """422 for a passage (of ``train`` at ``slowest_m_s``; ``loc`` the train's field; over
    ``run_length_m``, default the line's length) longer than the simulated time or the time steps
    the service allows."""
    length = line.length_m if run_length_m is None else run_length_m
    duration = (length + train.pantograph_offsets_m[-1]) / slowest_m_s
    if duration > settings.max_simulated_s:
        raise LimitError(
            (*loc, "speed_kmh"),
            f"a passage lasts up to {duration:.1f} s of simulated time, beyond the limit of "
            f"{settings.max_simulated_s:g} s (DROPPERLIFE_MAX_SIMULATED_S)",
        )
    steps = duration / time_step_s
    if steps > settings.max_time_steps:
        raise LimitError(
            ("options", "time_step_s"),
            f"{steps:.0f} time steps exceed the limit of {settings.max_time_steps} (DROPPERLIFE_MAX_TIME_STEPS)",
        )


def check_limits(a: Assessment, settings: Settings, one_train: bool = False, spec: LineSpec | None = None) -> None:
    """422 for requests beyond the service's size limits; ``one_train``: the request gave its
    train as ``train`` (not as ``traffic.types``), which is where a speed error points; ``spec``:
    the request's line (:func:`check_line_limits`)."""
    check_line_limits(a.line, a.settings.element_length_m, settings, spec)
    k = a.ensemble.members
    if k > settings.max_members:
        raise LimitError(
            ("options", "ensemble", "members"),
            f"{k} members exceed the limit of {settings.max_members} (DROPPERLIFE_MAX_MEMBERS)",
        )
    runs = k * len(a.traffic)
    if runs > settings.max_member_runs:
        raise LimitError(
            ("options", "ensemble", "members"),
            f"{k} members x {len(a.traffic)} train types = {runs} simulated passages exceed the limit of "
            f"{settings.max_member_runs} (DROPPERLIFE_MAX_MEMBER_RUNS)",
        )
    for i, tt in enumerate(a.traffic):
        loc: Loc = ("train",) if one_train else ("traffic", "types", i, "train")
        train = tt.train
        slowest = max(train.speed_m_s - 4.0 * tt.speed_scatter_m_s, 0.05 * train.speed_m_s)
        check_passage_limits(a.line, train, slowest, a.settings.time_step_s, loc, settings)


def status_of(job: JobRecord) -> AssessmentStatus:
    base = f"/v1/assessments/{job.id}"
    links = {"self": base}
    if job.status == "succeeded":
        links.update(
            droppers=f"{base}/droppers",
            contact_force_plot=f"{base}/plots/contact-force.png",
            life_plot=f"{base}/plots/life.png",
        )
    return AssessmentStatus(**jobs.status_fields(job), summary=job.summary, links=links)


@router.post(
    "",
    status_code=202,
    operation_id="createAssessment",
    summary="Submit an assessment (answers 202 with the job; the same request again gives the same job)",
    response_model=AssessmentStatus,
    responses={
        422: {"description": "Invalid or physically impossible spec, or beyond a size limit"},
        429: {},
    },
)
def create_assessment(
    req: Annotated[AssessmentRequest, Body(openapi_examples=EXAMPLES)],
    response: Response,
    store: StoreDep,
    runner: RunnerDep,
    settings: SettingsDep,
    caller: CallerDep,
) -> AssessmentStatus:
    known = jobs.known(store, response, req, KIND, router.prefix)
    if known is not None:  # the same request again: its job, without the statics solved again
        return status_of(known)
    jobs.refuse_when_full(store, settings)
    assessment = assessment_from_request(req)
    check_limits(assessment, settings, one_train=req.train is not None, spec=req.line)
    check_statics(assessment.line, assessment.settings.element_length_m, req.line)  # statics: physically possible?
    return status_of(jobs.submit(store, runner, settings, response, req, KIND, router.prefix, caller.name))


@router.get(
    "",
    operation_id="listAssessments",
    summary="Assessments, newest first, by pages (filter by status)",
    response_model=AssessmentPage,
    responses={400: {"description": "A cursor this service did not give"}},
)
def list_assessments(
    store: StoreDep, status: jobs.StatusFilter = None, limit: jobs.Limit = 50, cursor: jobs.Cursor = None
) -> AssessmentPage:
    return AssessmentPage(**jobs.listing(store, KIND, status, limit, cursor, router.prefix, status_of))


def _job(store: JobStore, job_id: str) -> JobRecord:
    return jobs.find(store, job_id, KIND)


def _done(store: JobStore, job_id: str) -> JobRecord:
    return jobs.finished(store, job_id, KIND)


@router.get(
    "/{job_id}",
    operation_id="getAssessment",
    summary="Status, progress and summary",
    response_model=AssessmentStatus,
)
def get_assessment(job_id: str, store: StoreDep, request: Request, response: Response) -> Any:
    return jobs.status_or_not_modified(request, response, _job(store, job_id), status_of)


@router.delete(
    "/{job_id}",
    operation_id="cancelAssessment",
    summary="Cancel a queued or running assessment; with purge=true remove a finished one and its files",
    response_model=AssessmentStatus | None,
    responses=jobs.CANCEL_RESPONSES,
)
def cancel_assessment(job_id: str, store: StoreDep, caller: CallerDep, purge: jobs.Purge = False) -> Any:
    return jobs.cancel_or_purge(store, job_id, KIND, caller, purge, status_of)


@router.get(
    "/{job_id}/droppers",
    operation_id="listDroppers",
    summary="One row per dropper",
    response_model=list[DropperRow],
)
def list_droppers(job_id: str, store: StoreDep, request: Request, response: Response) -> Any:
    job = _done(store, job_id)
    if (not_modified := jobs.cached(request, response, job)) is not None:
        return not_modified
    return load_table(store.result_dir(job_id))


@router.get(
    "/{job_id}/droppers.csv",
    operation_id="exportDroppers",
    summary="The dropper table as CSV (the JSON's fields as columns, units in their names)",
    response_class=Response,
    responses=jobs.CSV_RESPONSE,
)
def export_droppers(job_id: str, store: StoreDep, request: Request) -> Response:
    job = _done(store, job_id)
    return jobs.download(
        exports.table_csv(load_table(store.result_dir(job_id))), jobs.CSV, job, "droppers.csv", request
    )


@router.get(
    "/{job_id}/arrays.npz",
    operation_id="exportArrays",
    summary="Every stored array of the job (histories, cycles, every member's damage) as NumPy NPZ",
    description=(
        "The representative passage's histories: `time_s`, the contact force, each dropper's multibody "
        "window (`mb_*`, `mb_samples` valid samples each; the sideways shapes `lateral_m` at `lateral_time_s`, "
        "both NaN past a dropper's own). The FEM force of each dropper and the uplift at "
        "each support are kept over their moving steps only, as `fem_force_n_window` / "
        "`support_uplift_m_window` (rows x widest, float32, NaN past a row's samples) with "
        "`<name>_first_step` (the step of a row's first sample) and `<name>_samples`: before its first "
        "sample a row holds that sample's value, after its last that one's (so the file grows with the "
        "line, not with its square). Then the cycles and `member_damage` (train types x members x droppers x ends)."
    ),
    response_class=Response,
    responses={200: {"content": {"application/octet-stream": {}}}},
)
def export_arrays(job_id: str, store: StoreDep, request: Request) -> Response:
    job = _done(store, job_id)
    data = (store.result_dir(job_id) / ARRAYS).read_bytes()
    return jobs.download(data, "application/octet-stream", job, "arrays.npz", request)


def _dropper_index(store: JobStore, job_id: str, dropper_id: str) -> int:
    ids = [row["id"] for row in load_table(store.result_dir(job_id))]
    if dropper_id not in ids:
        raise jobs.Located(404, ("path", "dropper_id"), f"no dropper {dropper_id!r} in assessment {job_id}")
    return ids.index(dropper_id)


@router.get(
    "/{job_id}/droppers/{dropper_id}/histories.csv",
    operation_id="exportDropperHistories",
    summary="One dropper's multibody force and moment histories (one passage: the output samples every "
    "0.5 ms of its multibody window) as CSV",
    description="The samples the multibody model outputs, every 0.5 ms over the dropper's window. Its rainflow "
    "count uses more: both extremes of every interval (no peak between samples is lost) and the FEM force outside "
    "the window, so counting these samples again gives a smaller damage: about 2 % on 7-1 of the reference line, "
    "but tens of per cent where the window covers a small part of the passage (a 4-span test: median 3 %, up to "
    "88 %; nearly all of it the FEM force outside the window, in arrays.npz). cycles.csv holds the cycles the "
    "damage comes from: count those.",
    response_class=Response,
    responses=jobs.CSV_RESPONSE,
)
def export_histories(job_id: str, dropper_id: str, store: StoreDep, request: Request) -> Response:
    job = _done(store, job_id)
    j = _dropper_index(store, job_id, dropper_id)
    text = exports.histories_csv(load_arrays(store.result_dir(job_id)), j)
    return jobs.download(text, jobs.CSV, job, f"{dropper_id}-histories.csv", request)


@router.get(
    "/{job_id}/droppers/{dropper_id}/cycles.csv",
    operation_id="exportDropperCycles",
    summary="One dropper's rainflow cycles at its critical end (one passage) as CSV, in the curve's unit",
    response_class=Response,
    responses=jobs.CSV_RESPONSE,
)
def export_cycles(job_id: str, dropper_id: str, store: StoreDep, request: Request) -> Response:
    job = _done(store, job_id)
    j = _dropper_index(store, job_id, dropper_id)
    unit = str(((job.summary or {}).get("curve") or {}).get("amplitude_unit", "N"))
    text = exports.cycles_csv(load_arrays(store.result_dir(job_id)), j, unit)
    return jobs.download(text, jobs.CSV, job, f"{dropper_id}-cycles.csv", request)


@router.get(
    "/{job_id}/droppers/{dropper_id}",
    operation_id="getDropper",
    summary="One dropper: its ensemble figures, every member's damage, and one passage's histories and cycles",
    response_model=DropperDetail,
)
def get_dropper(
    job_id: str,
    dropper_id: str,
    store: StoreDep,
    request: Request,
    response: Response,
    max_points: Annotated[int, Query(ge=10, le=200_000, description="Decimate histories to this many points")] = 20_000,
) -> Any:
    job = _done(store, job_id)
    folder = store.result_dir(job_id)
    table = load_table(folder)
    ids = [row["id"] for row in table]
    if dropper_id not in ids:  # before the 304: a dropper that is not there is never "not modified"
        raise jobs.Located(404, ("path", "dropper_id"), f"no dropper {dropper_id!r} in assessment {job_id}")
    if (not_modified := jobs.cached(request, response, job)) is not None:
        return not_modified
    j = ids.index(dropper_id)
    arr = load_arrays(folder)
    n_valid = int(arr["mb_samples"][j])
    t = arr["mb_time_s"][j][:n_valid]
    step = max(1, int(-(-t.size // max_points)))
    fem_t = arr["time_s"]
    fstep = max(1, int(-(-fem_t.size // max_points)))
    lo, hi = int(arr["cycle_offsets"][j]), int(arr["cycle_offsets"][j + 1])
    row = table[j]
    end = 0 if row["critical_end"] == "top" else 1
    types = [t["name"] for t in (job.summary or {}).get("ensemble", {}).get("train_types", [])]
    damage = arr["member_damage"]
    first = types[0] if types else "train"
    return DropperDetail(
        id=dropper_id,
        span=row["span"],
        position_m=row["position_m"],
        life=row,
        member_damage_per_passage={
            name: damage[t, :, j, end].astype(float).tolist() for t, name in enumerate(types or ["train"])
        },
        passage=f"member 0 of {first!r}: one simulated passage (its speed and ambient state drawn like the others)",
        time_s=t[::step].tolist(),
        top_force_n=arr["mb_top_force_n"][j, :n_valid:step].astype(float).tolist(),
        bottom_force_n=arr["mb_bottom_force_n"][j, :n_valid:step].astype(float).tolist(),
        top_moment_nm=arr["mb_top_moment_nm"][j, :n_valid:step].astype(float).tolist(),
        bottom_moment_nm=arr["mb_bottom_moment_nm"][j, :n_valid:step].astype(float).tolist(),
        fem_time_s=fem_t[::fstep].tolist(),
        fem_force_n=passage_row(arr, "fem_force_n", j)[::fstep].astype(float).tolist(),
        cycles={
            "ranges": arr["cycle_ranges"][lo:hi].tolist(),
            "means": arr["cycle_means"][lo:hi].tolist(),
            "counts": arr["cycle_counts"][lo:hi].tolist(),
        },
        damage_per_passage=float(damage[0, 0, j].max()),
        critical_end=str(arr["critical_end"][j]),
    )


PlotName = Literal["contact-force", "dropper-force", "dropper-sideways", "life"]


@router.get(
    "/{job_id}/plots/{name}.png",
    operation_id="getPlot",
    summary="PNG plots: contact-force, dropper-force, dropper-sideways, life",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}}},
)
def get_plot(
    job_id: str,
    name: PlotName,
    store: StoreDep,
    request: Request,
    dropper: Annotated[
        str | None,
        Query(description="Dropper id for the dropper plots (default: the critical one)"),
    ] = None,
) -> Response:
    job = _done(store, job_id)
    if dropper is not None and not name.startswith("dropper"):
        raise jobs.Located(422, ("query", "dropper"), f"the {name} plot is not of one dropper: leave dropper out")
    folder = store.result_dir(job_id)
    table = load_table(folder)
    if dropper is None and job.summary and job.summary.get("critical_droppers"):
        dropper = job.summary["critical_droppers"][0]["id"]
    ids = [row["id"] for row in table]
    if name.startswith("dropper") and dropper is None:
        raise HTTPException(
            404,
            detail=f"assessment {job_id} has no critical dropper to plot by default (none of its ranked droppers "
            "does damage, or all lie in run-in/out spans): give ?dropper=<id>",
        )
    if name.startswith("dropper") and dropper not in ids:
        raise jobs.Located(404, ("query", "dropper"), f"no dropper {dropper!r} in assessment {job_id}")
    headers = jobs.cache_headers(job, f"{name}:{dropper}")
    if jobs.client_has(request, headers["ETag"]):
        return Response(status_code=304, headers=headers)
    png = plots.render(name, load_arrays(folder), table, ids.index(dropper) if dropper in ids else 0, job.summary)
    return Response(content=png, media_type="image/png", headers=headers)
