"""The assessment pipeline: catenary -> multibody droppers -> fatigue (no HTTP in here).

Stages report progress through ``report(stage, fraction)``. The outcome is stored in the job's
result folder: ``arrays.npz`` (histories, float32 where they are long), ``droppers.json`` (the
dropper table) and the summary (returned, kept in the job database).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from fatigue import FatigueAssessment, assess_history
from models.dropper import DropperResult
from models.dropper_line import LINE_SETTINGS, simulate_line, spliced_history
from models.dynamics import CatenaryResult, simulate
from models.en50318 import evaluate

from .convert import Assessment, assessment_from_request, dropper_id
from .schemas import AssessmentRequest

Report = Callable[[str, float], None]
FloatArray = npt.NDArray[np.float64]

ARRAYS = "arrays.npz"
TABLE = "droppers.json"


@dataclass
class Outcome:
    arrays: dict[str, npt.NDArray[Any]]
    table: list[dict[str, Any]]
    summary: dict[str, Any]


def selected_droppers(a: Assessment, cat: CatenaryResult) -> npt.NDArray[np.int64]:
    """Indices (into the catenary's line droppers) of the droppers the request asks for."""
    n_per_span = len(a.line.dropper_positions_m)
    span = cat.dropper_span
    k = np.arange(span.size) % n_per_span + 1
    keep = np.ones(span.size, dtype=bool)
    if a.dropper_spans is not None:
        keep &= (span >= a.dropper_spans[0]) & (span <= a.dropper_spans[1])
    if a.dropper_ids is not None:
        wanted = set(a.dropper_ids)
        keep &= np.array([dropper_id(int(s), int(kk)) in wanted for s, kk in zip(span, k, strict=True)])
    return np.flatnonzero(keep).astype(np.int64)


def finite_or_none(x: float) -> float | None:
    """JSON has no infinity: an infinite life is reported as null."""
    return float(x) if math.isfinite(x) else None


def stage_catenary(a: Assessment, report: Report) -> CatenaryResult:
    report("catenary", 0.0)
    cat = simulate(a.line, a.train, a.settings, progress=lambda f: report("catenary", f))
    report("catenary", 1.0)
    return cat


def stage_droppers(
    a: Assessment, cat: CatenaryResult, indices: npt.NDArray[np.int64], report: Report, workers: int = 1
) -> DropperResult:
    """Multibody load histories of the selected droppers (indices into the catenary's)."""
    report("droppers", 0.0)
    settings = dataclasses.replace(LINE_SETTINGS, n_segments=a.dropper_segments)
    workers = max(1, min(workers, indices.size))
    mb = simulate_line(
        cat,
        droppers=indices,
        settings=settings,
        line=a.line,
        workers=workers,
        progress=lambda f: report("droppers", f),
    )
    report("droppers", 1.0)
    return mb


@dataclass
class FatigueTable:
    rows: list[dict[str, Any]]
    cycles: list[tuple[FloatArray, FloatArray, FloatArray]]
    critical_end: list[str]


def _end_assessments(
    a: Assessment, cat: CatenaryResult, mb: DropperResult, j: int, forces: dict[str, FloatArray]
) -> dict[str, FatigueAssessment]:
    """Fatigue at both end fittings of dropper j of the batch, on its whole-passage history:
    the multibody model in its window, the FEM spring (taut) outside (:func:`spliced_history`)."""
    fat = a.fatigue
    out = {}
    for end in ("top", "bottom"):
        moment = spliced_history(mb, cat, j, f"{end}_moment") if fat.use_moments else None
        out[end] = assess_history(
            forces[end],
            moment,
            curve=fat.curve,
            section=fat.section,
            mean_stress=fat.mean_stress,
            residue="repeat",
            safety_factor_load=fat.safety_factor_load,
            safety_factor_life=fat.safety_factor_life,
            traffic=a.traffic,
        )
    return out


def stage_fatigue(
    a: Assessment, cat: CatenaryResult, indices: npt.NDArray[np.int64], mb: DropperResult, report: Report
) -> FatigueTable:
    """Damage and life of every dropper of the batch, at its more damaged end fitting."""
    report("fatigue", 0.0)
    n_per_span = len(a.line.dropper_positions_m)
    dt = cat.time_step_s
    table = FatigueTable([], [], [])
    for j, idx in enumerate(indices):
        histories = {end: spliced_history(mb, cat, j, f"{end}_force") for end in ("top", "bottom")}
        ends = _end_assessments(a, cat, mb, j, histories)
        end = max(ends, key=lambda e: ends[e].damage_per_passage)
        res = ends[end]
        fem = cat.dropper_force_n[idx]
        forces = np.concatenate([histories["top"], histories["bottom"]])
        span = int(cat.dropper_span[idx])
        table.rows.append(
            {
                "id": dropper_id(span, int(idx) % n_per_span + 1),
                "span": span,
                "position_m": float(cat.dropper_x_m[idx]),
                "length_m": float(cat.dropper_length_m[idx]),
                "static_force_n": float(cat.dropper_static_force_n[idx]),
                "min_force_n": float(forces.min()),
                "max_force_n": float(forces.max()),
                "fem_min_force_n": float(fem.min()),
                "fem_max_force_n": float(fem.max()),
                "slack_time_s": float(np.count_nonzero(fem <= 0.0) * dt),
                "damage_per_passage": float(res.damage_per_passage),
                "life_passages": finite_or_none(res.passages_to_failure),
                "life_years": None if res.years_to_failure is None else finite_or_none(res.years_to_failure),
            }
        )
        table.cycles.append((res.cycles.ranges, res.cycles.means, res.cycles.counts))
        table.critical_end.append(end)
        report("fatigue", (j + 1) / max(1, indices.size))
    report("fatigue", 1.0)
    return table


def contact_statistics(a: Assessment, cat: CatenaryResult) -> list[dict[str, Any]]:
    """EN 50318-style statistics of every pantograph over the analysis spans."""
    span_m = a.line.span_length_m
    section = ((a.analysis_spans[0] - 1) * span_m, a.analysis_spans[1] * span_m)
    out = []
    for p in range(cat.contact_force_n.shape[0]):
        st = evaluate(cat, section, pantograph=p)
        out.append({"pantograph": p, "section_m": list(section), **st.as_dict()})
    return out


def run_assessment(a: Assessment, report: Report, dropper_workers: int = 1) -> Outcome:
    cat = stage_catenary(a, report)
    indices = selected_droppers(a, cat)
    mb = stage_droppers(a, cat, indices, report, dropper_workers)
    table = stage_fatigue(a, cat, indices, mb, report)
    rows = table.rows
    contact = contact_statistics(a, cat)
    order = sorted(range(len(rows)), key=lambda i: -rows[i]["damage_per_passage"])
    critical = [
        {k: rows[i][k] for k in ("id", "span", "position_m", "damage_per_passage", "life_passages", "life_years")}
        for i in order[:5]
    ]
    curve = a.fatigue.curve
    summary = {
        "critical_droppers": critical,
        "contact_force": contact,
        "warnings": _warnings(a, cat, indices, rows, contact),
        "curve": {
            "name": curve.name,
            "illustrative": curve.illustrative,
            "amplitude_unit": curve.amplitude_unit,
            "miner": curve.miner,
            "mean_stress": a.fatigue.mean_stress.method,
        },
        "n_droppers": len(rows),
    }
    offsets = np.cumsum([0] + [c[0].size for c in table.cycles]).astype(np.int64)
    arrays: dict[str, npt.NDArray[Any]] = {
        "time_s": cat.time_s,
        "pantograph_position_m": cat.pantograph_position_m,
        "contact_force_n": cat.contact_force_n.astype(np.float32),
        "support_x_m": cat.support_x_m,
        "support_uplift_m": cat.support_uplift_m.astype(np.float32),
        "dropper_index": indices,
        "fem_force_n": cat.dropper_force_n[indices].astype(np.float32),
        "mb_time_s": mb.time_s,
        "mb_samples": mb.n_samples,
        "mb_top_force_n": mb.top_force_n.astype(np.float32),
        "mb_bottom_force_n": mb.bottom_force_n.astype(np.float32),
        "mb_top_moment_nm": mb.top_moment_nm.astype(np.float32),
        "mb_bottom_moment_nm": mb.bottom_moment_nm.astype(np.float32),
        "lateral_time_s": mb.lateral_time_s,
        "lateral_m": mb.lateral_m.astype(np.float32),
        "node_arc_m": mb.node_arc_m,
        "cycle_ranges": np.concatenate([c[0] for c in table.cycles]) if table.cycles else np.zeros(0),
        "cycle_means": np.concatenate([c[1] for c in table.cycles]) if table.cycles else np.zeros(0),
        "cycle_counts": np.concatenate([c[2] for c in table.cycles]) if table.cycles else np.zeros(0),
        "cycle_offsets": offsets,
        "critical_end": np.asarray(table.critical_end, dtype="U6"),
    }
    return Outcome(arrays=arrays, table=rows, summary=summary)


def _warnings(
    a: Assessment,
    cat: CatenaryResult,
    indices: npt.NDArray[np.int64],
    table: list[dict[str, Any]],
    contact: list[dict[str, Any]],
) -> list[str]:
    out = []
    slack = [row for row in table if row["slack_time_s"] > 0]
    if slack:
        longest = max(slack, key=lambda r: r["slack_time_s"])
        out.append(
            f"{len(slack)} of {len(table)} droppers go slack in the passage (longest: {longest['id']}, "
            f"{longest['slack_time_s']:.3f} s); their loads on re-tightening come from the multibody model, "
            "and a single passage's damage of such a dropper depends on the phase of its sideways swing when "
            "it snaps tight (a 1 % change of the dropper's bending stiffness moves some by 30-50 %): read "
            "per-dropper values as one draw of that spread (docs/dropper.md, Convergence)"
        )
    for c in contact:
        if c["contact_loss_pct"] > 0:
            out.append(
                f"pantograph {c['pantograph']}: contact loss {c['contact_loss_pct']:.2f} % of the time in the "
                "analysis section"
            )
    if a.fatigue.use_moments and a.dropper_segments < 120:
        out.append(
            f"bending stress from the end moments with {a.dropper_segments} segments per dropper: the moment "
            "peaks converge, their cycles do not yet (in the paper's rig the moments' sum of range^5 grows by "
            "73 % from 30 to 60 segments and 27 % from 60 to 120), so bending damage is underestimated; "
            "options.dropper_segments = 120 gets within about 10 %"
        )
    if cat.static_presag_error_m > 1e-3:
        out.append(f"static contact wire {1000 * cat.static_presag_error_m:.1f} mm off the requested pre-sag")
    if a.fatigue.curve.illustrative:
        out.append(
            f"S-N curve {a.fatigue.curve.name!r} is illustrative (no public dropper S-N curve exists): lives are "
            "orders of magnitude, not design values"
        )
    return out


# --- the job ----------------------------------------------------------------------------------


def save(outcome: Outcome, folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / "arrays.tmp.npz"
    np.savez(tmp, **outcome.arrays)  # type: ignore[arg-type]
    tmp.replace(folder / ARRAYS)
    (folder / TABLE).write_text(json.dumps(outcome.table))


def load_arrays(folder: Path) -> dict[str, npt.NDArray[Any]]:
    with np.load(folder / ARRAYS) as data:
        return {k: data[k] for k in data.files}


def load_table(folder: Path) -> list[dict[str, Any]]:
    table: list[dict[str, Any]] = json.loads((folder / TABLE).read_text())
    return table


def run_assessment_job(store: Any, record: Any, progress: Any) -> dict[str, Any]:
    """Worker entry for kind 'assessment': run, store the arrays, return the summary."""
    from .settings import get_settings

    req = AssessmentRequest.model_validate_json(record.request_json)
    assessment = assessment_from_request(req)
    outcome = run_assessment(assessment, progress.report, get_settings().dropper_processes)
    save(outcome, store.result_dir(record.id))
    return outcome.summary
