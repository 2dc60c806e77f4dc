"""The simulation job: :func:`models.simulation.run_simulation` alone (no droppers, no fatigue).

The run happens in the job's worker (progress and cancellation between time steps), or, with
``DROPPERLIFE_DASK_SCHEDULER`` set, as one task on the Dask cluster: the task posts its progress
to a Dask ``Variable`` named after the job (every 2 % of the run), which the job reads while it
waits, and the job still stops on cancel or past its time limit. The
result folder holds ``arrays.npz``: always the time, every pantograph's position and contact
force and the supports' positions (float64); with ``options.histories`` also the supports'
uplift, every dropper's id, span, position and FEM force, and its clamps' heights and velocities
(float32). The summary (EN 50318 statistics per pantograph and section) is returned and kept in
the job database.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from models.assessment import line_dropper_ids
from models.simulation import SimulationResult, run_simulation

from .convert import Simulation, simulation_from_request
from .pipeline import ARRAYS, finite_or_none, wave_speed_warning
from .schemas import SimulationRequest


def stored_histories(arrays: dict[str, Any] | list[str]) -> list[str]:
    """The history names the stored arrays hold."""
    names = ["contact-force"]
    if "support_uplift_m" in arrays:
        names += ["support-uplift", "dropper-force", "clamp-motion"]
    return names


def arrays_of(sim: Simulation, result: SimulationResult, histories: bool) -> dict[str, npt.NDArray[Any]]:
    cat = result.catenary
    arrays: dict[str, npt.NDArray[Any]] = {
        "time_s": cat.time_s,
        "pantograph_position_m": cat.pantograph_position_m,
        "contact_force_n": cat.contact_force_n,
        "support_x_m": cat.support_x_m,
    }
    if histories:
        ids = line_dropper_ids(sim.line)
        assert len(ids) == cat.dropper_x_m.size
        arrays |= {
            "support_uplift_m": cat.support_uplift_m.astype(np.float32),
            "dropper_id": np.asarray(ids, dtype=str),
            "dropper_span": cat.dropper_span,
            "dropper_x_m": cat.dropper_x_m,
            "dropper_force_n": cat.dropper_force_n.astype(np.float32),
            "dropper_static_force_n": cat.dropper_static_force_n,
            "mw_height_m": cat.mw_height_m.astype(np.float32),
            "mw_velocity_m_s": cat.mw_velocity_m_s.astype(np.float32),
            "cw_height_m": cat.cw_height_m.astype(np.float32),
            "cw_velocity_m_s": cat.cw_velocity_m_s.astype(np.float32),
        }
    return arrays


def statistics_rows(result: SimulationResult) -> list[dict[str, Any]]:
    """The statistics table as JSON: an uplift with no support in the section is null."""
    rows: list[dict[str, Any]] = result.table()
    for row in rows:
        row["uplift_max_mm"] = finite_or_none(row["uplift_max_mm"])
        row["uplift_passage_max_mm"] = finite_or_none(row["uplift_passage_max_mm"])
    return rows


FILTER_EDGE_PERIODS = 3.0
"""How near the ends of a pantograph's contact record a section may come before the summary
warns, in periods of the filter's cut-off travelled at the train's speed (12.5 m at 300 km/h and
20 Hz). Measured on the reference run: a section at the record's end read a maximum 3.4 N off a
mirror-padded ideal filter's (218.7 against 222.1 N); spans 5-6, 240 m from both ends, 1.4 N."""


def summary_of(sim: Simulation, result: SimulationResult, histories: bool, executor: str) -> dict[str, Any]:
    cat = result.catenary
    rows = statistics_rows(result)
    fast = wave_speed_warning(sim.line.contact, sim.train.speed_m_s, "the train")
    warnings = [] if fast is None else [fast]
    edge_m = FILTER_EDGE_PERIODS * sim.train.speed_m_s / result.force_filter.cutoff_hz
    for row in rows:
        where = f"pantograph {row['pantograph']}, section {row['section_m'][0]:g}-{row['section_m'][1]:g} m"
        ran = cat.pantograph_position_m[row["pantograph"]][~np.isnan(cat.contact_force_n[row["pantograph"]])]
        lo, hi = row["section_m"]
        if result.force_filter.kind != "none" and ran.size and (lo - ran[0] < edge_m or ran[-1] - hi < edge_m):
            warnings.append(
                f"{where}: lies within {edge_m:.1f} m ({FILTER_EDGE_PERIODS:g} periods of the filter's cut-off) of "
                "where the pantograph's contact record starts or ends, so the filter's edge reaches into it (the "
                "ideal filter takes the record as periodic, wrapping its end into its start; a Butterworth starts "
                "up there): give the run room before and after it (options.run_in_m, options.run_out_m)"
            )
        if row["contact_loss_pct"] > 0:
            warnings.append(f"{where}: contact loss {row['contact_loss_pct']:.2f} % of the time in the section")
        if row["uplift_max_mm"] is None:
            warnings.append(f"{where}: no support lies in the section, so it has no uplift (null)")
    return {
        "statistics": rows,
        "sections_m": [list(s) for s in result.sections_m],
        "speed_kmh": 3.6 * sim.train.speed_m_s,
        "pantograph_positions_m": list(sim.train.pantograph_offsets_m),
        "time_step_s": sim.settings.time_step_s,
        "element_length_m": sim.settings.element_length_m,
        "n_steps": int(cat.time_s.size),
        "simulated_s": float(cat.time_s[-1]),
        "n_supports": int(cat.support_x_m.size),
        "n_droppers": int(cat.dropper_x_m.size),
        "histories": stored_histories(["support_uplift_m"] if histories else []),
        "wall_s": {k: round(v, 3) for k, v in cat.wall_s.items()},
        "executor": executor,
        "warnings": warnings,
        "conventions": conventions_of(sim, result),
    }


def conventions_of(sim: Simulation, result: SimulationResult) -> dict[str, Any]:
    """The filter and the start of the run, as the summary states them."""
    f = result.force_filter
    run_from, run_to = sim.settings.run_window_m(sim.line)
    return {
        "contact_force_filter": {  # what the kind uses; null where it would be ignored
            "kind": f.kind,
            "cutoff_hz": None if f.kind == "none" else f.cutoff_hz,
            "order": f.order if f.kind == "butterworth" else None,
            "phase": f.phase if f.kind == "butterworth" else None,
        },
        "pantograph_start": sim.settings.pantograph_start,
        "run_from_m": run_from,
        "run_to_m": run_to,
        "stepping_window_m": None
        if sim.settings.window_behind_m is None
        else [sim.settings.window_behind_m, sim.settings.window_ahead_m],
    }


def save_arrays(arrays: dict[str, npt.NDArray[Any]], folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / "arrays.tmp.npz"
    np.savez(tmp, **arrays)  # type: ignore[arg-type]
    tmp.replace(folder / ARRAYS)


PROGRESS_EVERY = 0.02
"""A Dask task posts its progress when it has moved by this fraction of the run (each post is a
round trip to the scheduler)."""


def simulation_task(progress_name: str, sim: Simulation) -> SimulationResult:
    """The run as a Dask task: :func:`run_simulation`, posting its progress to the Dask
    ``Variable`` ``progress_name`` (a post that fails is dropped: progress is advisory)."""
    from distributed import Variable

    variable = Variable(progress_name)
    posted = [0.0]

    def post(fraction: float) -> None:
        if fraction - posted[0] >= PROGRESS_EVERY or fraction >= 1.0:
            posted[0] = fraction
            try:
                variable.set(fraction)
            except Exception:  # advisory: a lost post is harmless
                pass

    return run_simulation(
        sim.line, sim.train, sim.settings, sim.sections_m, progress=post, force_filter=sim.force_filter
    )


def posted_progress(variable: Any) -> float:
    """The last progress a Dask task posted (0 before its first post)."""
    try:
        return float(variable.get(timeout=0.05))
    except Exception:  # not posted yet, or the scheduler busy: report 0
        return 0.0


def run_simulation_job(store: Any, record: Any, progress: Any) -> dict[str, Any]:
    """Worker entry for kind 'simulation': the run (here, or on Dask with
    DROPPERLIFE_DASK_SCHEDULER), then the arrays stored; returns the summary."""
    from .settings import get_settings
    from .studies import DaskExecutor

    settings = get_settings()
    req = SimulationRequest.model_validate_json(record.request_json)
    sim = simulation_from_request(req)
    progress.report("catenary", 0.0)
    if settings.dask_scheduler:
        from distributed import Variable

        executor = DaskExecutor(settings.dask_scheduler, settings.dask_timeout_s)
        name = f"dropperlife-progress-{record.id}-{record.attempt}"
        variable = Variable(name, client=executor.client)
        try:
            future = executor.submit(simulation_task, name, sim)
            result = executor.result(future, lambda: progress.report("catenary", posted_progress(variable)))
        except BaseException:
            executor.close(abort=True)  # cancelled, past the time limit, the cluster lost
            raise
        try:
            variable.delete()
        except Exception:  # the scheduler forgets it with the client anyway
            pass
        executor.close()
    else:
        result = run_simulation(
            sim.line,
            sim.train,
            sim.settings,
            sim.sections_m,
            progress=lambda f: progress.report("catenary", f),
            force_filter=sim.force_filter,
        )
    progress.report("storing", 0.0)  # a job cancelled (or purged) by now writes no files
    histories = req.options.histories
    save_arrays(arrays_of(sim, result, histories), store.result_dir(record.id))
    progress.report("storing", 1.0)
    return summary_of(sim, result, histories, "dask" if settings.dask_scheduler else "local")
