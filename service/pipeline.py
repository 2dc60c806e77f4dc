"""The assessment job: :func:`models.assessment.assess` on the job's executor, and what is stored.

The domain (traffic mix, ensemble, statistics) is :mod:`models.assessment` and
:mod:`fatigue.ensemble`; here its result becomes JSON and files. A job's result folder holds
``arrays.npz`` (the representative passage's histories, float32 where they are long, and every
member's damage), ``droppers.json`` (the dropper table) and the summary (returned, kept in the
job database).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from models.assessment import (
    RUN_IN_SPANS,
    RUN_OUT_SPANS,
    STEADY_SPANS,
    Assessment,
    AssessmentResult,
    analysis_section_m,
    assess,
    edge_spans,
)
from models.line import Wire

from .convert import assessment_from_request
from .schemas import AssessmentRequest

Report = Callable[[str, float], None]

ARRAYS = "arrays.npz"
TABLE = "droppers.json"
ENDS = ("top", "bottom")


@dataclass
class Outcome:
    arrays: dict[str, npt.NDArray[Any]]
    table: list[dict[str, Any]]
    summary: dict[str, Any]


def finite_or_none(x: float) -> float | None:
    """JSON has no infinity: an infinite life is reported as null."""
    return float(x) if math.isfinite(x) else None


def dropper_rows(r: AssessmentResult) -> list[dict[str, Any]]:
    a, lv = r.assessment, r.lives
    n_year = a.passages_per_year
    total = float(n_year.sum())
    names = [t.name for t in a.traffic]
    members = [m for row in r.members for m in row]
    max_force = np.max([m.max_force_n for m in members], axis=0)
    min_force = np.min([m.min_force_n for m in members], axis=0)
    fem_max = np.max([m.fem_max_force_n for m in members], axis=0)
    fem_min = np.min([m.fem_min_force_n for m in members], axis=0)
    # per passage of the traffic: each type's members' mean, weighted by its passages (as damage_per_passage)
    slack = sum(n * np.mean([m.slack_time_s for m in row], axis=0) for n, row in zip(n_year, r.members, strict=True))
    slack = slack / total
    rows = []
    for j, did in enumerate(r.ids):
        life = lv.life_years[j]
        row: dict[str, Any] = {
            "id": did,
            "span": int(r.span[j]),
            "position_m": float(r.position_m[j]),
            "edge": r.edge[j] or None,
            "length_m": float(r.length_m[j]),
            "static_force_n": float(r.static_force_n[j]),
            "critical_end": ENDS[int(lv.critical_end[j])],
            "damage_per_year": float(lv.damage_per_year[j]),
            "damage_per_year_se": float(lv.damage_per_year_se[j]),
            "damage_per_passage": float(lv.damage_per_year[j]) / total,
            "damage_per_passage_se": float(lv.damage_per_year_se[j]) / total,
            "damage_per_passage_by_type": {n: float(lv.damage_per_passage[t, j]) for t, n in enumerate(names)},
            "life_years": finite_or_none(life),
            "life_years_ci95": [finite_or_none(lv.life_years_ci95[j, 0]), finite_or_none(lv.life_years_ci95[j, 1])],
            "life_years_p10": finite_or_none(lv.life_years_p10[j]),
            "life_years_p90": finite_or_none(lv.life_years_p90[j]),
            "life_passages": finite_or_none(life * total),
            "prob_top5": float(lv.prob_top[j]),
            "min_force_n": float(min_force[j]),
            "max_force_n": float(max_force[j]),
            "fem_min_force_n": float(fem_min[j]),
            "fem_max_force_n": float(fem_max[j]),
            "slack_time_s": float(slack[j]),
            "remaining": None,
        }
        if r.remaining is not None:
            rem = r.remaining
            row["remaining"] = {
                "consumed_damage": float(rem.consumed_damage[j]),
                "remaining_life_years": finite_or_none(rem.remaining_years[j]),
                "due_year": None if rem.due_year is None else finite_or_none(rem.due_year[j]),
            }
        rows.append(row)
    return rows


CRITICAL_FIELDS = (
    "id",
    "span",
    "position_m",
    "edge",
    "damage_per_year",
    "damage_per_year_se",
    "damage_per_passage",
    "damage_per_passage_se",
    "life_years",
    "life_years_ci95",
    "life_years_p10",
    "life_years_p90",
    "life_passages",
    "prob_top5",
    "remaining",
)


def outcome(r: AssessmentResult) -> Outcome:
    """The job's stored result: summary, dropper table and arrays."""
    a = r.assessment
    rows = dropper_rows(r)
    critical = [{k: rows[j][k] for k in CRITICAL_FIELDS} for j in r.critical[:5]]
    replace_first = None
    if r.remaining is not None:
        # due some time: damage to come, or the given consumed damage already at D (due now)
        eligible = np.flatnonzero(r.eligible & np.isfinite(r.remaining.remaining_years))
        order = eligible[np.argsort(r.remaining.remaining_years[eligible], kind="stable")]
        replace_first = [{k: rows[j][k] for k in CRITICAL_FIELDS} for j in order[:5]]
    run_in, run_out = edge_spans(a)
    contact = r.contact_statistics()
    curve = a.fatigue.curve
    summary = {
        "critical_droppers": critical,
        "replace_first": replace_first,
        "contact_force": contact,
        "ensemble": {
            "members": a.ensemble.members,
            "seed": a.ensemble.seed,
            "ambient_sideways_mm": 1e3 * a.ensemble.ambient_sideways_m,
            "train_types": [
                {
                    "name": t.name,
                    "trains_per_day": t.trains_per_day,
                    "timetable_speed_kmh": 3.6 * t.train.speed_m_s,
                    "speed_sigma_kmh": 3.6 * t.speed_scatter_m_s,
                    "static_force_sigma_pct": 100.0 * t.static_force_sigma,
                    "member_speeds_kmh": [round(3.6 * m.speed_m_s, 4) for m in r.members[i]],
                    "member_static_forces_n": [[round(float(f), 4) for f in m.static_force_n] for m in r.members[i]],
                }
                for i, t in enumerate(a.traffic)
            ],
        },
        "edges": {"run_in_spans": run_in, "run_out_spans": run_out},
        "analysis_section_m": [float(x) for x in analysis_section_m(a)],
        "histories_from": {
            "train_type": a.traffic[0].name,
            "member": 0,
            "speed_kmh": round(3.6 * r.members[0][0].speed_m_s, 4),
        },
        "warnings": _warnings(a, rows, contact),
        "curve": {
            "name": curve.name,
            "illustrative": curve.illustrative,
            "amplitude_unit": curve.amplitude_unit,
            "miner": curve.miner,
            "mean_stress": a.fatigue.mean_stress.method,
        },
        "n_droppers": len(rows),
    }
    arrays: dict[str, npt.NDArray[Any]] = dict(r.members[0][0].histories or {})
    arrays["member_damage"] = r.member_damage()
    arrays["member_speed_m_s"] = np.array([[m.speed_m_s for m in row] for row in r.members])
    arrays["member_life_years"] = r.lives.member_life_years
    return Outcome(arrays=arrays, table=rows, summary=summary)


WAVE_SPEED_SHARE = 0.7
"""EN 50119's limit on the line speed: at most 70 % of the contact wire's wave speed sqrt(T / rho)."""


def wave_speed_warning(contact: Wire, speed_m_s: float, who: str) -> str | None:
    """A warning where ``speed_m_s`` is beyond :data:`WAVE_SPEED_SHARE` of the contact wire's
    wave speed: the Doppler effect then raises uplift and force scatter steeply (at the wave
    speed itself the wire's response has no bound, so the figures are not those of a line)."""
    c = contact.wave_speed_m_s
    if speed_m_s <= WAVE_SPEED_SHARE * c:
        return None
    return (
        f"{who}: {3.6 * speed_m_s:.0f} km/h is {100 * speed_m_s / c:.0f} % of the contact wire's wave speed "
        f"sqrt(T / rho) = {3.6 * c:.0f} km/h; EN 50119 keeps the line speed within {100 * WAVE_SPEED_SHARE:.0f} % "
        "of it, beyond which uplift and contact-force scatter grow steeply (at and past 100 % they have no bound)"
    )


def slack_warning(n_slack: int, n_rows: int, members: int) -> str:
    return (
        f"{n_slack} of {n_rows} droppers go slack; their loads on re-tightening come from the multibody "
        f"model and scatter from passage to passage with the phase of the sideways swing: every figure is the "
        f"mean over {members} simulated passages per train type (life_years_p10/p90: the spread of single passages; "
        "damage_per_year_se and life_years_ci95: the confidence of the mean)"
    )


def largest_relative_se(rows: list[dict[str, Any]]) -> tuple[str, float] | None:
    """The dropper whose expected damage is least precise, and its relative standard error."""
    precise = [row for row in rows if row["damage_per_year"] > 0]
    if not precise:
        return None
    worst = max(precise, key=lambda row: row["damage_per_year_se"] / row["damage_per_year"])
    return str(worst["id"]), float(worst["damage_per_year_se"] / worst["damage_per_year"])


SE_WARNING_SHARE = 0.1
"""A relative standard error of an expected damage above which a warning suggests more members."""


def short_line_warning(a: Assessment) -> str | None:
    run_in, run_out = edge_spans(a)
    first, last = run_in + 1, a.line.n_spans - run_out
    ranked = f"span {first} is" if first == last else f"spans {first}-{last} are"
    if a.line.n_spans < STEADY_SPANS and (a.run_in_spans is None or a.run_out_spans is None):
        return (
            f"the line has {a.line.n_spans} spans: its loads do not reach the steady state of a long line (they "
            f"build up over about {RUN_IN_SPANS} spans at 300 km/h, and the last {RUN_OUT_SPANS} see the model's "
            f"end: docs/lives.md); only {ranked} ranked. Model at least {RUN_IN_SPANS} spans before and "
            f"{RUN_OUT_SPANS} after the droppers to be assessed"
        )
    return None


def bending_warning(a: Assessment) -> str | None:
    if a.fatigue.use_moments and a.dropper_segments < 120:
        return (
            f"bending stress from the end moments with {a.dropper_segments} segments per dropper: the moment "
            "peaks converge, their cycles do not yet (in the paper's rig the moments' sum of range^5 grows by "
            "73 % from 30 to 60 segments and 27 % from 60 to 120), so bending damage is underestimated; "
            "options.dropper_segments = 120 gets within about 10 %"
        )
    return None


def _warnings(a: Assessment, rows: list[dict[str, Any]], contact: list[dict[str, Any]]) -> list[str]:
    out = [
        w
        for tt in a.traffic
        if (w := wave_speed_warning(a.line.contact, tt.train.speed_m_s, f"train type {tt.name!r}")) is not None
    ]
    k = a.ensemble.members
    slack = [row for row in rows if row["slack_time_s"] > 0]
    if slack:
        out.append(slack_warning(len(slack), len(rows), k))
    worst = largest_relative_se(rows)
    if worst is not None and worst[1] > SE_WARNING_SHARE:
        out.append(
            f"the expected damage of {worst[0]} has a standard error of {100 * worst[1]:.0f} %: more members "
            "(options.ensemble.members) narrow it as 1 / sqrt(K)"
        )
    if (short := short_line_warning(a)) is not None:
        out.append(short)
    edges = sorted({row["edge"] for row in rows if row["edge"]})
    if edges and not a.include_edges_in_critical:
        out.append(
            "droppers in the run-in and run-out spans (edge in the table) see the model's start or end rather than "
            "the line and are left out of the critical list (options.include_edges_in_critical)"
        )
    for c in contact:
        if c["contact_loss_pct"] > 0:
            out.append(
                f"{c['train_type']}, pantograph {c['pantograph']}: contact loss {c['contact_loss_pct']:.2f} % of the "
                "time in the analysis section (mean over the members)"
            )
    if (bending := bending_warning(a)) is not None:
        out.append(bending)
    if a.fatigue.curve.illustrative:
        out.append(
            f"S-N curve {a.fatigue.curve.name!r} is illustrative (no public dropper S-N curve exists): lives are "
            "orders of magnitude, not design values"
        )
    return out


# --- the job ----------------------------------------------------------------------------------


def save(result: Outcome, folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / "arrays.tmp.npz"
    np.savez(tmp, **result.arrays)  # type: ignore[arg-type]
    tmp.replace(folder / ARRAYS)
    (folder / TABLE).write_text(json.dumps(result.table))


def load_arrays(folder: Path) -> dict[str, npt.NDArray[Any]]:
    with np.load(folder / ARRAYS) as data:
        return {k: data[k] for k in data.files}


def load_table(folder: Path) -> list[dict[str, Any]]:
    table: list[dict[str, Any]] = json.loads((folder / TABLE).read_text())
    return table


def run_assessment_job(store: Any, record: Any, progress: Any) -> dict[str, Any]:
    """Worker entry for kind 'assessment': the members on the job's executor (a local pool, or
    Dask with DROPPERLIFE_DASK_SCHEDULER), then the statistics; stores the arrays, returns the
    summary."""
    from .settings import get_settings
    from .studies import make_executor

    settings = get_settings()
    req = AssessmentRequest.model_validate_json(record.request_json)
    a = assessment_from_request(req)
    executor = make_executor(settings.dask_scheduler, settings.member_processes, settings.dask_timeout_s)
    try:
        result = assess(a, executor=executor, report=progress.report)
    except BaseException:
        executor.close(abort=True)  # cancelled, past the time limit, a member failed
        raise
    executor.close()
    out = outcome(result)
    progress.report("members", 1.0)  # a job cancelled (or purged) by now writes no files
    save(out, store.result_dir(record.id))
    return out.summary
