"""Speed studies: every dropper's life as a function of speed (and of line variants).

A study is one job whose cases (line variant x speed) are independent assessments, each an
ensemble of passages (options.ensemble) like an assessment's. Every member of every case is one
task (catenary, droppers, fatigue: :func:`models.assessment.run_member`) on an
:class:`Executor`: the embedded default is a local process pool; with
``DROPPERLIFE_DASK_SCHEDULER`` set they fan out over a Dask distributed cluster and the results
come back into the job store. Both give the same numbers: every member is deterministic.
"""

from __future__ import annotations

import copy
import functools
import math
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from fatigue.ensemble import paired_change
from models._process import stop_pool, wait_result
from models.assessment import AssessmentResult, member_pool, run_member, summarise
from models.line import SteadyArm

from .convert import LINE_PRESETS, assessment_from_request
from .pipeline import (
    SE_WARNING_SHARE,
    bending_warning,
    dropper_rows,
    finite_or_none,
    largest_relative_se,
    short_line_warning,
    slack_warning,
    wave_speed_warning,
)
from .runner import ResourceUnavailable
from .schemas import UNIFORM_LAYOUT, AssessmentRequest, StudyRequest


def _quiet(stage: str, fraction: float) -> None:
    return None


def case_requests(req: StudyRequest) -> list[tuple[str, float, AssessmentRequest]]:
    """(variant name, speed, the assessment request) of every case, variants outermost."""
    variants = req.variants or []
    base = req.model_dump(mode="json", exclude={"speeds_kmh", "variants"})
    cases = []
    for variant in [None, *variants]:
        line = copy.deepcopy(base["line"])
        name = "base"
        if variant is not None:
            name = variant.name
            overrides = {
                k: v for k, v in variant.line.model_dump(mode="json", exclude={"preset"}).items() if v is not None
            }
            for wire in ("messenger", "contact"):
                if wire in overrides:
                    overrides[wire] = patched_wire(line, wire, overrides[wire])
            if variant.line.steady_arm is not None:  # the fields given change, the others stay the line's
                overrides["steady_arm"] = {
                    **base_steady_arm(line),
                    **variant.line.steady_arm.model_dump(mode="json", exclude_unset=True),
                }
            if "spans" in overrides:  # a variant's own layout replaces the base's, either way
                line.update(dict.fromkeys(UNIFORM_LAYOUT))
            elif any(k in overrides for k in UNIFORM_LAYOUT):
                line["spans"] = None
            line.update(overrides)
        for speed in req.speeds_kmh:
            body = {**base, "line": line, "train": {**base["train"], "speed_kmh": speed}}
            cases.append((name, float(speed), AssessmentRequest.model_validate(body)))
    return cases


def patched_wire(line: dict[str, Any], wire: str, patch: dict[str, Any]) -> dict[str, Any]:
    """The study line's ``wire`` (as dumped: given, or its preset's) with a variant's
    :class:`~service.schemas.WirePatch` applied: the fields given replace the line's, and a
    ``type`` drops the line's m' and EI for the catalogue's unless the patch gives them."""
    base = line.get(wire)
    if base is None and line.get("preset") is not None:
        w = getattr(LINE_PRESETS[line["preset"]], wire)
        base = {
            "tension_n": w.tension_n,
            "mass_per_length_kg_m": w.mass_per_length_kg_m,
            "bending_stiffness_nm2": w.bending_stiffness_nm2,
        }
    merged = {k: v for k, v in (base or {}).items() if v is not None}
    given = {k: v for k, v in patch.items() if v is not None}
    if "type" in given:
        merged = {k: v for k, v in merged.items() if k not in ("mass_per_length_kg_m", "bending_stiffness_nm2")}
    return {**merged, **given}


def base_steady_arm(line: dict[str, Any]) -> dict[str, Any]:
    """The study line's steady arm (as dumped: given, or its preset's, or the model's default)."""
    if line.get("steady_arm") is not None:
        return dict(line["steady_arm"])
    arm = LINE_PRESETS[line["preset"]].steady_arm if line.get("preset") is not None else SteadyArm()
    return {"mass_kg": arm.mass_kg, "vertical_stiffness_n_m": arm.vertical_stiffness_n_m}


# --- executors ---------------------------------------------------------------------------------


class Executor(Protocol):
    def submit(self, fn: Callable[..., Any], *args: Any) -> Any: ...
    def result(self, future: Any, waiting: Callable[[], None] = ...) -> Any: ...
    def close(self, abort: bool = False) -> None: ...


def _nothing() -> None:
    return None


class LocalExecutor:
    """The embedded default: a local pool of processes (``workers`` of them)."""

    def __init__(self, workers: int) -> None:
        self.pool = member_pool(workers)

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future[Any]:
        resolved = [a.result() if isinstance(a, Future) else a for a in args]
        return self.pool.submit(fn, *resolved)

    def result(self, future: Future[Any], waiting: Callable[[], None] = _nothing) -> Any:
        """The task's result; ``waiting()`` every half second meanwhile (it may raise), and
        :class:`models._process.MemberDied` if a member process died."""
        return wait_result(future, waiting, self.pool)

    def close(self, abort: bool = False) -> None:
        """``abort``: the job failed or was stopped: running members are not waited for, their
        processes are ended within about 2 s."""
        if abort:
            stop_pool(self.pool)
        else:
            self.pool.shutdown(wait=True, cancel_futures=True)


class DaskUnavailable(ResourceUnavailable):
    """The Dask scheduler cannot be reached, or no worker is connected to it."""


def _probe_scheduler(address: str, timeout_s: float) -> None:
    """Fail at once, with the reason, when nothing listens at a TCP scheduler address (Dask's
    own connect retries until its timeout)."""
    import socket
    from urllib.parse import urlsplit

    url = urlsplit(address if "://" in address else f"tcp://{address}")
    if url.scheme not in ("tcp", "tls") or url.hostname is None or url.port is None:
        return
    try:
        socket.create_connection((url.hostname, url.port), timeout=timeout_s).close()
    except OSError as exc:
        raise DaskUnavailable(
            f"the Dask scheduler at {address} is unreachable ({exc}; setting DROPPERLIFE_DASK_SCHEDULER)"
        ) from exc


class DaskExecutor:
    """Tasks on a Dask distributed cluster; futures passed as arguments stay on the cluster.

    ``timeout_s`` (setting ``DROPPERLIFE_DASK_TIMEOUT_S``): how long to wait for the scheduler
    to answer and for a worker to be connected to it, at the start and whenever, while tasks
    run, the cluster has no worker; past it the job fails with :class:`DaskUnavailable`."""

    def __init__(self, address: str, timeout_s: float = 10.0) -> None:
        from distributed import Client

        self.address, self.timeout_s = address, timeout_s
        _probe_scheduler(address, timeout_s)
        try:
            self.client = Client(address, timeout=f"{timeout_s}s", set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise DaskUnavailable(
                f"the Dask scheduler at {address} did not answer within {timeout_s:g} s "
                f"({type(exc).__name__}: {exc}; settings DROPPERLIFE_DASK_SCHEDULER, DROPPERLIFE_DASK_TIMEOUT_S)"
            ) from exc
        self.futures: list[Any] = []
        self._no_workers_since: float | None = None
        try:
            self._require_workers()
        except BaseException:
            self.client.close()
            raise

    def _no_workers(self) -> DaskUnavailable:
        return DaskUnavailable(
            f"no Dask workers connected to {self.address} within {self.timeout_s:g} s "
            "(setting DROPPERLIFE_DASK_TIMEOUT_S)"
        )

    def _require_workers(self) -> None:
        try:
            self.client.wait_for_workers(1, timeout=self.timeout_s)
        except TimeoutError as exc:
            raise self._no_workers() from exc

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        future = self.client.submit(fn, *args, pure=False)
        self.futures.append(future)
        return future

    def result(self, future: Any, waiting: Callable[[], None] = _nothing) -> Any:
        """The task's result; ``waiting()`` every half second meanwhile (it may raise), and
        :class:`DaskUnavailable` once the cluster has had no worker for ``timeout_s``."""

        def check() -> None:
            waiting()
            import time

            now = time.monotonic()
            if self.client.scheduler_info(n_workers=1).get("workers"):
                self._no_workers_since = None
            elif self._no_workers_since is None:
                self._no_workers_since = now
            elif now - self._no_workers_since > self.timeout_s:
                raise self._no_workers()

        return wait_result(future, check)

    def close(self, abort: bool = False) -> None:
        """``abort``: the job's tasks are cancelled on the cluster (a task already running on a
        Dask worker runs to its end there: Dask cannot interrupt it)."""
        try:
            if abort and self.futures:
                self.client.cancel(self.futures)
        finally:
            self.client.close()


def make_executor(dask_scheduler: str | None, workers: int, dask_timeout_s: float = 10.0) -> Executor:
    return DaskExecutor(dask_scheduler, dask_timeout_s) if dask_scheduler else LocalExecutor(workers)


# --- the study -----------------------------------------------------------------------------------


@dataclass
class StudyOutcome:
    cases: list[dict[str, Any]]
    dropper_ids: list[str]
    positions_m: list[float]
    results: list[AssessmentResult]

    @property
    def variant_positions_m(self) -> dict[str, list[float]]:
        """Each variant's dropper positions [m] (a variant may move them: other span lengths)."""
        return {c["variant"]: [float(x) for x in r.position_m] for c, r in zip(self.cases, self.results, strict=True)}

    @property
    def life_years(self) -> npt.NDArray[np.float64]:
        """(n_cases, n_droppers) expected lives; inf = no damage."""
        return np.array([r.lives.life_years for r in self.results])


def run_study(req: StudyRequest, executor: Executor, report: Callable[[str, float], None] = _quiet) -> StudyOutcome:
    """Every case (variant x speed) is an ensemble of passages like an assessment's: its members
    are independent tasks on the executor, all submitted at once. Every case's members share
    their random draws (the seed, the type's name and the member number set them, not the speed
    or the variant), so a change between cases is known to the error of the members' differences
    (:func:`paired_changes`)."""
    cases = case_requests(req)
    assessments = [assessment_from_request(c[2]) for c in cases]
    report("members", 0.0)
    futures = [[executor.submit(run_member, a, 0, k, False) for k in range(a.ensemble.members)] for a in assessments]
    total = sum(len(f) for f in futures)
    done = 0
    results = []
    out_cases = []
    for (name, speed, _), a, row in zip(cases, assessments, futures, strict=True):
        members = []
        for f in row:
            members.append(executor.result(f, functools.partial(report, "members", done / total)))
            done += 1
            report("members", done / total)
        r = summarise(a, [members])
        results.append(r)
        out_cases.append({"variant": name, "speed_kmh": speed, "contact_force": r.contact_statistics()})
    first = results[0]
    return StudyOutcome(out_cases, list(first.ids), [float(x) for x in first.position_m], results)


def study_summary(outcome: StudyOutcome) -> dict[str, Any]:
    cases = []
    first = outcome.results[0].assessment
    warnings: list[str] = []
    edge_cases: list[str] = []  # cases whose critical dropper lies in an edge span
    for c, r in zip(outcome.cases, outcome.results, strict=True):
        crit = r.critical  # the eligible droppers that do damage, most damaged first
        where = f"{c['variant']} at {c['speed_kmh']:g} km/h"
        j: int | None = int(crit[0]) if crit.size else None
        if j is None and np.any(r.lives.damage_per_year > 0):
            j = int(np.argmax(r.lives.damage_per_year))
            edge_cases.append(where)
        life = math.inf if j is None else float(r.lives.life_years[j])
        fast = wave_speed_warning(r.assessment.line.contact, r.assessment.traffic[0].train.speed_m_s, where)
        if fast is not None:
            warnings.append(fast)
        cases.append(
            {
                "variant": c["variant"],
                "speed_kmh": c["speed_kmh"],
                "critical_dropper": None if j is None else outcome.dropper_ids[j],
                "min_life_years": None if not math.isfinite(life) else life,
                "contact_force": c["contact_force"],
            }
        )
    if edge_cases:
        which = (
            "every dropper assessed lies in a run-in or run-out span"
            if not np.any(outcome.results[0].eligible)
            else f"no dropper outside the run-in and run-out spans does damage in {len(edge_cases)} of "
            f"{len(cases)} case(s) ({', '.join(edge_cases[:3])}{', ...' if len(edge_cases) > 3 else ''})"
        )
        warnings.append(
            f"{which}: the critical_dropper is then the most damaged of the edge droppers, which see the model's "
            "start or end rather than the line (model at least 11 spans before and 3 after the droppers to be "
            "assessed: docs/lives.md)"
        )
    elif any(outcome.results[0].edge) and not first.include_edges_in_critical:
        warnings.append(
            "droppers in the run-in and run-out spans (edge) see the model's start or end rather than the line and "
            "are left out of each case's critical_dropper (options.include_edges_in_critical)"
        )
    warnings.extend(case_warnings(outcome))
    curve = first.fatigue.curve
    if curve.illustrative:
        warnings.append(
            f"S-N curve {curve.name!r} is illustrative (no public dropper S-N curve exists): lives are orders of "
            "magnitude, not design values"
        )

    def table(values: npt.NDArray[np.float64]) -> list[list[float | None]]:
        return [[finite_or_none(v) for v in row] for row in values]

    return {
        "cases": cases,
        "dropper_ids": outcome.dropper_ids,
        "positions_m": outcome.positions_m,
        "edge": [e or None for e in outcome.results[0].edge],
        "members": outcome.results[0].assessment.ensemble.members,
        "life_years": table(outcome.life_years),
        "life_years_p10": table(np.array([r.lives.life_years_p10 for r in outcome.results])),
        "life_years_p90": table(np.array([r.lives.life_years_p90 for r in outcome.results])),
        "damage_per_year": [[float(v) for v in r.lives.damage_per_year] for r in outcome.results],
        "damage_per_year_se": [[float(v) for v in r.lives.damage_per_year_se] for r in outcome.results],
        "damage_per_year_dof": table(np.array([r.lives.damage_per_year_dof for r in outcome.results])),
        "life_years_ci95": [table(r.lives.life_years_ci95) for r in outcome.results],
        "prob_top5": [[float(v) for v in r.lives.prob_top] for r in outcome.results],
        **paired_changes(outcome),
        "variant_positions_m": outcome.variant_positions_m,
        "curve": {"name": curve.name, "illustrative": curve.illustrative, "amplitude_unit": curve.amplitude_unit},
        "include_edges_in_critical": first.include_edges_in_critical,
        "warnings": warnings,
    }


def change_reference(cases: list[dict[str, Any]], i: int) -> int | None:
    """The case case ``i``'s change is taken from: a variant's, the base line at the same speed;
    the base line's, its first speed (None for that one)."""
    variant, speed = cases[i]["variant"], cases[i]["speed_kmh"]
    base = [j for j, c in enumerate(cases) if c["variant"] == "base"]
    ref = next(j for j in base if cases[j]["speed_kmh"] == speed) if variant != "base" else base[0]
    return None if ref == i else ref


def paired_changes(outcome: StudyOutcome) -> dict[str, Any]:
    """Each case's change of every dropper's expected damage per year from its reference case
    (:func:`change_reference`), with the standard error of the members' differences: the cases
    share their members' random draws, so a change is known better than the two cases' own
    errors say (:func:`fatigue.ensemble.paired_change`)."""
    changes: list[list[float] | None] = []
    errors: list[list[float] | None] = []
    dofs: list[list[float] | None] = []
    refs: list[dict[str, Any] | None] = []
    for i, r in enumerate(outcome.results):
        j = change_reference(outcome.cases, i)
        refs.append(None if j is None else {k: outcome.cases[j][k] for k in ("variant", "speed_kmh")})
        if j is None:
            changes.append(None)
            errors.append(None)
            dofs.append(None)
            continue
        ref = outcome.results[j]
        pick = np.arange(r.lives.critical_end.size)
        # each case at its own critical end, as its damage_per_year: the change is their difference
        here = r.member_damage()[:, :, pick, r.lives.critical_end]
        there = ref.member_damage()[:, :, pick, ref.lives.critical_end]
        controls = [np.array([m.controls for m in row]) for row in r.members]
        change, se, dof = paired_change(here, there, r.assessment.passages_per_year, controls=controls)
        changes.append([float(v) for v in change])
        errors.append([float(v) for v in se])
        dofs.append([float(v) for v in dof])
    return {
        "change_from": refs,
        "damage_per_year_change": changes,
        "damage_per_year_change_se": errors,
        "damage_per_year_change_dof": dofs,
    }


def _listed(where: list[str], limit: int = 3) -> str:
    return ", ".join(where[:limit]) + (f" and {len(where) - limit} more" if len(where) > limit else "")


def case_warnings(outcome: StudyOutcome) -> list[str]:
    """What an assessment of each case would warn of, said once for the study: the short line
    and the bending segments (the same in every case), the slack droppers and the least precise
    expected damage (over the cases), and every case with contact loss."""
    out: list[str] = []
    first = outcome.results[0].assessment
    for once in (short_line_warning(first), bending_warning(first)):
        if once is not None:
            out.append(once)
    rows = [dropper_rows(r) for r in outcome.results]
    where = [f"{c['variant']} at {c['speed_kmh']:g} km/h" for c in outcome.cases]
    slack = [sum(row["slack_time_s"] > 0 for row in case) for case in rows]
    if any(slack):
        k = max(range(len(slack)), key=slack.__getitem__)
        out.append(
            f"in {sum(s > 0 for s in slack)} of {len(slack)} case(s) droppers go slack (most: {where[k]}, "
            + slack_warning(slack[k], len(rows[k]), first.ensemble.members)
            + ")"
        )
    worst = [(se, where[i]) for i, case in enumerate(rows) if (se := largest_relative_se(case)) is not None]
    if worst:
        (dropper, rel), case = max(worst, key=lambda w: w[0][1])
        if rel > SE_WARNING_SHARE:
            out.append(
                f"the least precise expected damage, {dropper} in {case}, has a standard error of {100 * rel:.0f} %: "
                "more members (options.ensemble.members) narrow it as 1 / sqrt(K)"
            )
    lost = [
        f"{where[i]} (pantograph {s['pantograph']}: {s['contact_loss_pct']:.2f} %)"
        for i, c in enumerate(outcome.cases)
        for s in c["contact_force"]
        if s["contact_loss_pct"] > 0
    ]
    if lost:
        out.append(
            f"contact loss in the analysis section (time share, mean over the members) in {len(lost)} case(s): "
            + _listed(lost)
        )
    return out


def study_plot(summary: dict[str, Any]) -> bytes:
    import io

    from matplotlib.figure import Figure  # its own figure, no pyplot state shared between threads

    fig = Figure(figsize=(9, 4))
    ax = fig.subplots()
    cases = summary["cases"]
    # null: an infinite life (no damage), counted as such in the median
    life = np.array([[np.inf if v is None else v for v in row] for row in summary["life_years"]], dtype=float)
    ranked = bool(summary.get("include_edges_in_critical", False))
    inside = np.array([ranked or e is None for e in summary["edge"]])  # as the cases rank them
    life = life[:, inside] if inside.any() else life
    variants = sorted({c["variant"] for c in cases}, key=[c["variant"] for c in cases].index)
    all_speeds = [c["speed_kmh"] for c in cases]
    finite = life[np.isfinite(life)]
    cap = float(finite.max()) * 3.0 if finite.size else 1.0  # where "no damage" is marked
    for i, variant in enumerate(variants):
        rows = sorted((k for k, c in enumerate(cases) if c["variant"] == variant), key=lambda k: cases[k]["speed_kmh"])
        speeds = np.array([cases[k]["speed_kmh"] for k in rows])
        shortest, median = life[rows].min(axis=1), np.median(life[rows], axis=1)
        ok = np.isfinite(shortest)
        color = f"C{i % 10}"
        ax.plot(speeds[ok], shortest[ok], "o-", color=color, label=f"{variant}: shortest expected life")
        ax.fill_between(
            speeds[ok],
            shortest[ok],
            np.minimum(median[ok], cap),
            color=color,
            alpha=0.15,
            label=f"{variant}: shortest to median dropper life",
        )
        if (~ok).any():
            ax.plot(speeds[~ok], np.full((~ok).sum(), cap), "^", color=color, mfc="none",
                    label=f"{variant}: no damage (infinite life)")  # fmt: skip
    ax.set_yscale("log")
    pad = max(5.0, 0.05 * (max(all_speeds) - min(all_speeds)))
    ax.set_xlim(min(all_speeds) - pad, max(all_speeds) + pad)
    ax.set_xlabel("train speed [km/h]")
    ax.set_ylabel("dropper fatigue life [years]")
    ax.set_title(f"Dropper life against speed ({summary['members']} passages per case; band: up to the median dropper)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return buf.getvalue()


def run_study_job(store: Any, record: Any, progress: Any) -> dict[str, Any]:
    """Worker entry for kind 'study'."""
    from .settings import get_settings

    settings = get_settings()
    req = StudyRequest.model_validate_json(record.request_json)
    executor = make_executor(settings.dask_scheduler, settings.member_processes, settings.dask_timeout_s)
    try:
        outcome = run_study(req, executor, progress.report)
    except BaseException:
        executor.close(abort=True)  # cancelled, past the time limit, a member failed
        raise
    executor.close()
    summary = study_summary(outcome)
    progress.report("members", 1.0)  # a job cancelled (or purged) by now writes no files
    folder: Path = store.result_dir(record.id)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "life.png").write_bytes(study_plot(summary))
    summary["executor"] = "dask" if settings.dask_scheduler else "local"
    return summary
