"""/v1/simulations: the catenary-pantograph simulation alone, as jobs: EN 50318 statistics per
pantograph and section, histories as JSON, CSV and NPZ, the contact-force plot."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Body, HTTPException, Query, Request, Response

from .. import exports, plots
from ..convert import Simulation, check_statics, simulation_from_request
from ..deps import RunnerDep, SettingsDep, StoreDep
from ..middleware import JsonRoute
from ..pipeline import ARRAYS, load_arrays
from ..schemas import (
    EXAMPLE_SIMULATION,
    EXAMPLE_SIMULATION_CONVENTIONS,
    EXAMPLE_SIMULATION_TWO,
    HistoryName,
    LineSpec,
    SimulationHistories,
    SimulationPage,
    SimulationRequest,
    SimulationStatus,
)
from ..security import CallerDep, ReadGuard
from ..settings import Settings
from ..simulations import stored_histories
from ..store import JobRecord, JobStore
from . import jobs
from .assessments import check_line_limits, check_passage_limits

router = APIRouter(prefix="/v1/simulations", tags=["simulations"], route_class=JsonRoute, dependencies=[ReadGuard])
KIND = "simulation"

EXAMPLES = {
    "en50318-300": {
        "summary": "EN 50318:2002 reference line at 300 km/h, spans 5-6, with histories",
        "description": "The reference catenary and pantograph; the statistics over the reference section and "
        "every history kept.",
        "value": EXAMPLE_SIMULATION,
    },
    "two-pantographs": {
        "summary": "Two pantographs 200 m apart at 280 km/h, two sections",
        "description": "The trailing pantograph runs in the waves of the leading one; statistics of both over "
        "two overlapping sections, no histories kept but the contact force.",
        "value": EXAMPLE_SIMULATION_TWO,
    },
    "catalogue-wires-and-conventions": {
        "summary": "Catalogue wires (AC-120, Bz II 120), a Butterworth filter, a coupled static start with run-in",
        "description": "The reference geometry with EN 50149 / bronze catalogue wires at the tensions given, two "
        "pantographs 60 m apart both on the wire at the start, 240 m before spans 5-6 (the trailing one on the "
        "anchor span), the statistics after a 4th-order zero-phase Butterworth at 20 Hz; docs/catenary.md.",
        "value": EXAMPLE_SIMULATION_CONVENTIONS,
    },
}


def check_limits(sim: Simulation, settings: Settings, spec: LineSpec | None = None) -> None:
    """422 for a simulation beyond the service's size limits (spans, droppers, elements,
    simulated time, time steps); ``spec``: the request's line."""
    check_line_limits(sim.line, sim.settings.element_length_m, settings, spec)
    run_from, run_to = sim.settings.run_window_m(sim.line)
    check_passage_limits(
        sim.line, sim.train, sim.train.speed_m_s, sim.settings.time_step_s, ("train",), settings, run_to - run_from
    )


def status_of(job: JobRecord) -> SimulationStatus:
    base = f"/v1/simulations/{job.id}"
    links = {"self": base}
    if job.status == "succeeded":
        links.update(
            histories=f"{base}/histories",
            arrays=f"{base}/arrays.npz",
            contact_force_plot=f"{base}/plots/contact-force.png",
        )
        stored = (job.summary or {}).get("histories", [])
        for plot in PLOT_NEEDS:
            if plot in stored:
                links[f"{plot.replace('-', '_')}_plot"] = f"{base}/plots/{plot}.png"
        for name in (job.summary or {}).get("histories", []):
            links[f"{name.replace('-', '_')}_csv"] = f"{base}/histories/{name}.csv"
    return SimulationStatus(**jobs.status_fields(job), summary=job.summary, links=links)


@router.post(
    "",
    status_code=202,
    operation_id="createSimulation",
    summary="Submit a catenary-pantograph simulation (202 with the job; the same request again gives the same job)",
    response_model=SimulationStatus,
    responses={422: {"description": "Invalid or physically impossible spec, or beyond a size limit"}, 429: {}},
)
def create_simulation(
    req: Annotated[SimulationRequest, Body(openapi_examples=EXAMPLES)],
    response: Response,
    store: StoreDep,
    runner: RunnerDep,
    settings: SettingsDep,
    caller: CallerDep,
) -> SimulationStatus:
    known = jobs.known(store, response, req, KIND, router.prefix)
    if known is not None:  # the same request again: its job, without the statics solved again
        return status_of(known)
    jobs.refuse_when_full(store, settings)
    sim = simulation_from_request(req)
    check_limits(sim, settings, req.line)
    check_statics(sim.line, sim.settings.element_length_m, req.line)  # statics: physically possible?
    return status_of(jobs.submit(store, runner, settings, response, req, KIND, router.prefix, caller.name))


@router.get(
    "",
    operation_id="listSimulations",
    summary="Simulations, newest first, by pages (filter by status)",
    response_model=SimulationPage,
    responses={400: {"description": "A cursor this service did not give"}},
)
def list_simulations(
    store: StoreDep, status: jobs.StatusFilter = None, limit: jobs.Limit = 50, cursor: jobs.Cursor = None
) -> SimulationPage:
    return SimulationPage(**jobs.listing(store, KIND, status, limit, cursor, router.prefix, status_of))


def _done(store: JobStore, job_id: str) -> JobRecord:
    return jobs.finished(store, job_id, KIND)


@router.get(
    "/{job_id}",
    operation_id="getSimulation",
    summary="Status, progress and the EN 50318 statistics per pantograph and section",
    response_model=SimulationStatus,
)
def get_simulation(job_id: str, store: StoreDep, request: Request, response: Response) -> Any:
    return jobs.status_or_not_modified(request, response, jobs.find(store, job_id, KIND), status_of)


@router.delete(
    "/{job_id}",
    operation_id="cancelSimulation",
    summary="Cancel a queued or running simulation; with purge=true remove a finished one and its files",
    response_model=SimulationStatus | None,
    responses=jobs.CANCEL_RESPONSES,
)
def cancel_simulation(job_id: str, store: StoreDep, caller: CallerDep, purge: jobs.Purge = False) -> Any:
    return jobs.cancel_or_purge(store, job_id, KIND, caller, purge, status_of)


def _require(job: JobRecord, arrays: dict[str, Any], name: str) -> None:
    if name not in stored_histories(list(arrays)):
        raise HTTPException(
            404,
            detail=f"simulation {job.id} kept no {name} history: submit it with options.histories = true",
        )


@router.get(
    "/{job_id}/histories",
    operation_id="getSimulationHistories",
    summary="Histories as JSON columns (units in their names), decimated to max_points per series",
    response_model=SimulationHistories,
)
def get_histories(
    job_id: str,
    store: StoreDep,
    request: Request,
    response: Response,
    name: Annotated[
        list[HistoryName] | None, Query(description="Histories to give (default: every one the job kept)")
    ] = None,
    max_points: Annotated[
        int | None,
        Query(ge=10, le=200_000, description="Points per series (default: the request's options.max_points)"),
    ] = None,
    envelope: Annotated[
        bool,
        Query(
            description="Also give each series' least and greatest value over each point's bucket of samples "
            "(`envelopes`): the points themselves are every step-th sample, and a peak between them is lost"
        ),
    ] = False,
) -> Any:
    job = _done(store, job_id)
    arrays = load_arrays(store.result_dir(job_id))
    names = list(dict.fromkeys(name)) if name else stored_histories(list(arrays))
    for n in names:  # before the 304: a history the job did not keep is never "not modified"
        _require(job, arrays, n)
    if (not_modified := jobs.cached(request, response, job)) is not None:
        return not_modified
    if max_points is None:
        max_points = SimulationRequest.model_validate_json(job.request_json).options.max_points
    n_samples = arrays["time_s"].size
    step = max(1, -(-n_samples // max_points))
    has_droppers = "dropper_id" in arrays
    return SimulationHistories(
        step=step,
        time_s=arrays["time_s"][::step].tolist(),
        histories={n: exports.history_json(arrays, n, step) for n in names},
        envelopes={n: exports.history_envelope_json(arrays, n, step) for n in names} if envelope else None,
        supports=[{"name": f"support_{k}", "x_m": float(x)} for k, x in enumerate(arrays["support_x_m"])],
        droppers=[
            {"id": str(d), "span": int(s), "x_m": float(x)}
            for d, s, x in zip(arrays["dropper_id"], arrays["dropper_span"], arrays["dropper_x_m"], strict=True)
        ]
        if has_droppers
        else [],
    )


@router.get(
    "/{job_id}/histories/{name}.csv",
    operation_id="exportSimulationHistory",
    summary="One history as CSV at full resolution: time_s and a column per pantograph, support or dropper",
    response_class=Response,
    responses=jobs.CSV_RESPONSE,
)
def export_history(job_id: str, name: HistoryName, store: StoreDep, request: Request) -> Response:
    job = _done(store, job_id)
    arrays = load_arrays(store.result_dir(job_id))
    _require(job, arrays, name)
    return jobs.download(exports.history_csv(arrays, name), jobs.CSV, job, f"{name}.csv", request)


@router.get(
    "/{job_id}/arrays.npz",
    operation_id="exportSimulationArrays",
    summary="Every stored array of the simulation as NumPy NPZ (with histories: clamp velocities too)",
    response_class=Response,
    responses={200: {"content": {"application/octet-stream": {}}}},
)
def export_arrays(job_id: str, store: StoreDep, request: Request) -> Response:
    job = _done(store, job_id)
    data = (store.result_dir(job_id) / ARRAYS).read_bytes()
    return jobs.download(data, "application/octet-stream", job, "arrays.npz", request)


SimulationPlot = Literal["contact-force", "support-uplift", "dropper-force"]
PLOT_NEEDS: dict[str, str] = {"support-uplift": "support_uplift_m", "dropper-force": "dropper_force_n"}
"""The stored array each plot (besides the contact force) draws; kept with options.histories."""


@router.get(
    "/{job_id}/plots/{name}.png",
    operation_id="getSimulationPlot",
    summary="A plot (PNG): contact-force (every pantograph along the line, the analysis sections shaded), "
    "support-uplift (the contact wire's uplift at every support against time) or dropper-force (every "
    "dropper's least, static and greatest force along the line); the last two need options.histories",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}}},
)
def get_plot(job_id: str, name: SimulationPlot, store: StoreDep, request: Request) -> Response:
    job = _done(store, job_id)
    stored = (job.summary or {}).get("histories", [])
    if name in PLOT_NEEDS and name not in stored:
        raise HTTPException(404, f"the {name} plot needs the histories: run the simulation with options.histories true")
    headers = jobs.cache_headers(job, name)
    if jobs.client_has(request, headers["ETag"]):
        return Response(status_code=304, headers=headers)
    arrays = load_arrays(store.result_dir(job_id))
    if name == "support-uplift":
        png = plots.support_uplift(arrays)
    elif name == "dropper-force":
        png = plots.dropper_force_envelope(arrays)
    else:
        png = plots.contact_force(arrays, (job.summary or {}).get("sections_m", ()))
    return Response(content=png, media_type="image/png", headers=headers)
