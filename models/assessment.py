"""The dropper-fatigue assessment as a Python API: a traffic mix, ensembles of passages, lives
with their confidence, remaining life (docs/lives.md). No HTTP and no pydantic in here; the
service (:mod:`service.pipeline`) wraps :func:`assess`.

A line carries train types (:class:`TrainType`: pantographs, timetable speed, trains a day and
how their passages scatter). Each type is simulated as an ensemble of K passages
(:class:`Ensemble`), each a whole catenary + multibody-dropper + fatigue run (a *member*,
:func:`run_member`) whose inputs are drawn, from a seed, from the stated scatter:

* the speed, normal around the timetable speed (sigma ``speed_sigma_m_s``);
* each pantograph's static force, normal around its nominal value (relative sigma
  ``static_force_sigma``, default 0);
* every dropper's ambient sideways state in its first mode when its slack window opens
  (:func:`models.dropper_line.ambient_sideways_states`, RMS ``Ensemble.ambient_sideways_m``):
  wind and earlier trains leave droppers swinging by millimetres, and that state sets the
  phase of the sideways swing when the dropper snaps taut again.

A member's draws depend on the seed, the type's name and the member's number only, so the same
request gives the same numbers however the members are spread over processes or a Dask
cluster, a type's members are the same alone or in a mix, and cases of a study that differ in
speed share their random numbers. :mod:`fatigue.ensemble` turns the members' damages into
expected damage per year with its standard error, lives and their spread, the probability of
being among the most critical droppers, and remaining life.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import zlib
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from fatigue import MeanStressCorrection, Section, SNCurve, assess_history
from fatigue.assessment import MAX_TRAINS_PER_DAY, FatigueAssessment
from fatigue.ensemble import EnsembleLives, RemainingLife, ensemble_lives, remaining_life

from ._process import limit_blas_threads, stop_pool, submit_all, wait_result
from .dropper import ChainSettings, DropperResult
from .dropper_line import (
    AMBIENT_SIDEWAYS_M,
    LINE_SETTINGS,
    ambient_sideways_states,
    multibody_steps,
    simulate_line,
    spliced_history,
)
from .dynamics import (
    CatenaryResult,
    SimulationSettings,
    below_wave_speed,
    cached_model,
    simulate,
    window_lengths_m,
    window_takes,
)
from .en50318 import IDEAL_20_HZ, ContactForceFilter, evaluate
from .line import Line, is_real, require, require_at_most, require_finite, require_non_negative, require_positive
from .pantograph import Train
from .records import SteppedRows, moving_block, row_from_moving
from .simulation import spans_section_m

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
Report = Callable[[str, float], None]

DROPPER_GROUP = 32
"""Droppers a passage simulates and counts together (:func:`run_member`): their multibody
histories are dropped once counted (the representative passage keeps a float32 part of them for
its plots), so a passage never holds every dropper's at once. A dropper's result is the same in
any group, bit for bit (:func:`models.dropper_line.simulate_line`)."""

DEFAULT_SPEED_SIGMA_M_S = 2.0 / 3.6
"""Scatter of the actual speed around the timetable speed: sigma 2 km/h (at most 10 % of the
speed, :func:`default_speed_sigma_m_s`). An assumption (no published distribution was found;
speed supervision holds trains within a few km/h of the timetable speed); an input."""


def default_speed_sigma_m_s(speed_m_s: float) -> float:
    """The default speed scatter: 2 km/h, at most 10 % of the speed."""
    return min(DEFAULT_SPEED_SIGMA_M_S, 0.1 * speed_m_s)


MAX_DROPPER_SEGMENTS = 1000
"""Most segments of a dropper chain (120 already converges the end moments: docs/dropper.md)."""

DEFAULT_MEMBERS = 32
"""Passages per train type (docs/lives.md, Precision: on the reference line the standard error
of the five most critical droppers' expected damage is below 10 % from 32 members on: 7.4 % for
the most scattered of them, 7-1, against 10.4 % at 16)."""

MAX_MEMBERS = 256


def dropper_id(span: int, k: int) -> str:
    """Dropper k (1-based, along the span) of span ``span`` (1-based): ``"5-3"``."""
    return f"{span}-{k}"


# --------------------------------------------------------------------------------------------
# Inputs


@dataclass(frozen=True)
class TrainType:
    """A train type of the traffic: its pantographs (and their spacing), timetable speed, trains
    a day, and how its passages scatter (SI units)."""

    name: str
    train: Train
    """Pantographs with their nominal static forces and offsets; ``train.speed_m_s`` is the
    timetable speed."""
    trains_per_day: float
    speed_sigma_m_s: float | None = None
    """Default: :func:`default_speed_sigma_m_s`."""
    static_force_sigma: float = 0.0
    """Relative sigma of each pantograph's static force (its adjustment tolerance)."""

    def __post_init__(self) -> None:
        require(isinstance(self.name, str) and 0 < len(self.name) <= 60, "name", "must be 1 to 60 characters")
        require(isinstance(self.train, Train), "train", "must be a Train")
        require_positive(self.trains_per_day, "trains_per_day")
        require_at_most(self.trains_per_day, MAX_TRAINS_PER_DAY, "trains_per_day", "one train a second")
        given = self.speed_sigma_m_s
        require(
            given is None or is_real(given),
            "speed_sigma_m_s",
            f"must be None (the default scatter) or a speed [m/s], got {given!r}",
        )
        sigma = self.speed_scatter_m_s
        require_non_negative(sigma, "speed_sigma_m_s")
        require(
            sigma <= 0.2 * self.train.speed_m_s,
            "speed_sigma_m_s",
            f"must be at most 20 % of the timetable speed ({0.2 * 3.6 * self.train.speed_m_s:g} km/h), got "
            f"{sigma:g} m/s ({3.6 * sigma:g} km/h)",
        )
        require_non_negative(self.static_force_sigma, "static_force_sigma")
        require(self.static_force_sigma <= 0.3, "static_force_sigma", "must be at most 0.3 (30 %)")

    @property
    def speed_scatter_m_s(self) -> float:
        """The speed's standard deviation: the given one or :func:`default_speed_sigma_m_s`."""
        if self.speed_sigma_m_s is None:
            return default_speed_sigma_m_s(self.train.speed_m_s)
        return float(self.speed_sigma_m_s)


@dataclass(frozen=True)
class Ensemble:
    """K passages per train type, their seed, and the ambient sideways state they sample."""

    members: int = DEFAULT_MEMBERS
    seed: int = 0
    ambient_sideways_m: float = AMBIENT_SIDEWAYS_M

    def __post_init__(self) -> None:
        require(
            isinstance(self.members, int) and not isinstance(self.members, bool) and 2 <= self.members <= MAX_MEMBERS,
            "members",
            f"must be an integer in [2, {MAX_MEMBERS}], got {self.members!r}",
        )
        require(
            isinstance(self.seed, int) and not isinstance(self.seed, bool) and 0 <= self.seed < 2**63,
            "seed",
            f"must be an integer in [0, 2^63), got {self.seed!r}",
        )
        require_non_negative(self.ambient_sideways_m, "ambient_sideways_m")
        require(self.ambient_sideways_m <= 0.02, "ambient_sideways_m", "must be at most 0.02 m")


@dataclass(frozen=True)
class FatigueSetup:
    """The S-N curve and how the loads are turned into damage."""

    curve: SNCurve
    mean_stress: MeanStressCorrection = field(default_factory=MeanStressCorrection)
    section: Section | None = None
    """Required with a stress-based curve (amplitude in MPa)."""
    use_moments: bool = False
    """Stress curve: add the bending stress of the end moments (both fibres)."""
    safety_factor_load: float = 1.0
    safety_factor_life: float = 1.0

    def __post_init__(self) -> None:
        require(
            isinstance(self.curve, SNCurve), "curve", f"must be an SNCurve (fatigue.preset_curve), got {self.curve!r}"
        )
        stress = self.curve.amplitude_unit == "MPa"
        require(not stress or self.section is not None, "section", "required with a stress-based curve")
        require(
            stress or self.section is None,
            "section",
            f"curve {self.curve.name!r} is load-based: it takes no section",
        )
        require(not self.use_moments or stress, "use_moments", "bending stress needs a stress-based curve")
        require(
            not self.use_moments or self.section is None or self.section.bending_pa_per_nm > 0.0,
            "use_moments",
            "the section has no bending factor (bending_pa_per_nm = 0): the moments would be ignored",
        )
        require_finite(self.safety_factor_load, "safety_factor_load")
        require(self.safety_factor_load >= 1.0, "safety_factor_load", "must be >= 1")
        require_finite(self.safety_factor_life, "safety_factor_life")
        require(self.safety_factor_life >= 1.0, "safety_factor_life", "must be >= 1")


@dataclass(frozen=True)
class InService:
    """How long the droppers have served under this traffic (for the remaining life).

    ``consumed_damage``: (dropper id, Miner damage) pairs measured or known otherwise; the
    other droppers' consumed damage is ``years`` times their expected damage per year.
    ``reference_year``: the calendar year of now, to date when each dropper is due."""

    years: float = 0.0
    consumed_damage: tuple[tuple[str, float], ...] = ()
    reference_year: float | None = None

    def __post_init__(self) -> None:
        require_non_negative(self.years, "years")
        require(
            isinstance(self.consumed_damage, tuple | list),
            "consumed_damage",
            f"must be a tuple of (dropper id, damage) pairs, got {type(self.consumed_damage).__name__}",
        )
        pairs: list[tuple[str, float]] = []
        for i, pair in enumerate(self.consumed_damage):
            ok = isinstance(pair, tuple | list) and len(pair) == 2 and isinstance(pair[0], str)
            require(ok, f"consumed_damage[{i}]", f"must be a (dropper id, damage) pair, got {pair!r}")
            value = pair[1]
            require(
                is_real(value),
                f"consumed_damage[{i}]",
                f"the damage must be a number, got {value!r}",
            )
            require(
                pair[0] not in [p[0] for p in pairs],
                f"consumed_damage[{i}]",
                f"dropper {pair[0]!r} is given twice (which damage would count?)",
            )
            pairs.append((pair[0], float(value)))
        object.__setattr__(self, "consumed_damage", tuple(pairs))
        for i, (_, v) in enumerate(self.consumed_damage):
            require(math.isfinite(v) and v >= 0, f"consumed_damage[{i}]", f"must be finite and >= 0, got {v!r}")
        if self.reference_year is not None:
            require_finite(self.reference_year, "reference_year")


MIN_PASSAGES_PER_YEAR = 1e-6
"""Least traffic an assessment accepts (lives are reported in years: 1/yr -> 1e6 yr per passage)."""


@dataclass(frozen=True)
class Assessment:
    """A whole assessment: the line, its traffic, the fatigue model, numerics and options."""

    line: Line
    traffic: tuple[TrainType, ...]
    fatigue: FatigueSetup
    days_per_year: float = 365.0
    settings: SimulationSettings = field(default_factory=SimulationSettings)
    dropper_segments: int = 30
    dropper_ids: tuple[str, ...] | None = None
    dropper_spans: tuple[int, int] | None = None
    analysis_spans: tuple[int, int] | None = None
    """Spans of the contact-force statistics (default: the middle two)."""
    ensemble: Ensemble = field(default_factory=Ensemble)
    run_in_spans: int | None = None
    """Spans at the start whose droppers see the model's start, not the line (default: the
    rule of :func:`edge_spans`)."""
    run_out_spans: int | None = None
    include_edges_in_critical: bool = False
    in_service: InService | None = None
    contact_force_filter: ContactForceFilter = IDEAL_20_HZ
    """Filter of the contact force before the contact statistics (they report the catenary run;
    the dropper loads are never filtered)."""
    stepping_window: bool = False
    """Step only the documented window around each passage's train
    (:func:`models.dynamics.window_lengths_m` at the passage's drawn speed; it overrides the
    settings' own window lengths), so that a long line costs a constant time per span. Checked
    against the full line on 40 spans at 300 km/h, 8 paired passages: every steady dropper's
    expected damage within 1 standard error of it but one (docs/catenary.md, *Stepping window*).
    Not on a line with stitch wires."""

    def __post_init__(self) -> None:
        self._check_types()
        object.__setattr__(self, "traffic", tuple(self.traffic))
        require(len(self.traffic) >= 1, "traffic", "needs at least one train type")
        names = [t.name for t in self.traffic]
        keys = [draw_key(name) for name in names]
        for i, name in enumerate(names):
            require(name not in names[:i], f"traffic[{i}].name", f"duplicate train type name {name!r}")
            require(
                keys[i] not in keys[:i],
                f"traffic[{i}].name",
                f"train type name {name!r} has the same draw key (CRC-32 {keys[i]}) as "
                f"{names[keys.index(keys[i])]!r}: their members would draw the same speeds and sideways states, "
                "which the standard error takes as independent; rename one",
            )
        require_positive(self.days_per_year, "days_per_year")
        require(self.days_per_year <= 366, "days_per_year", "must be <= 366")
        for i, t in enumerate(self.traffic):
            passages = t.trains_per_day * self.days_per_year
            require(
                math.isfinite(passages) and passages >= MIN_PASSAGES_PER_YEAR,
                f"traffic[{i}].trains_per_day",
                f"{t.trains_per_day:g} trains a day x {self.days_per_year:g} days = {passages:g} passages a year; "
                f"an assessment needs at least {MIN_PASSAGES_PER_YEAR:g} (one train in a million years)",
            )
        for k, count in enumerate(self.line.droppers_per_span):
            require(
                count >= 1,
                "line.dropper_positions_m" if self.line.spans is None else f"line.spans[{k}].dropper_positions_m",
                "an assessment needs at least one dropper in each span",
            )
        n = self.line.n_spans
        for name, value in (("run_in_spans", self.run_in_spans), ("run_out_spans", self.run_out_spans)):
            if value is not None:
                require(
                    isinstance(value, int) and not isinstance(value, bool) and 0 <= value < n,
                    name,
                    f"must be an integer in [0, {n}), got {value!r}",
                )
        run_in, run_out = edge_spans(self)
        require(run_in + run_out < n, "run_out_spans", f"run-in and run-out leave no span of the {n} spans")
        for i, t in enumerate(self.traffic):  # below the wave speed, every member too (drawn now, not later)
            below_wave_speed(self.line, t.train.speed_m_s, f"traffic[{i}].train.speed_m_s", f"train type {t.name!r}")
            for m in range(self.ensemble.members):
                below_wave_speed(
                    self.line,
                    member_draws(self, i, m).train.speed_m_s,
                    f"traffic[{i}].speed_sigma_m_s",
                    f"member {m} of train type {t.name!r} (its timetable speed and its drawn speed scatter)",
                )
        if self.stepping_window:
            require(
                self.line.stitch_wire is None,
                "stepping_window",
                "not available on a line with stitch wires (the window's edges cut the two main wires only)",
            )
            window_takes(self.line, "stepping_window")
        else:
            for name in ("window_behind_m", "window_ahead_m"):
                if getattr(self.settings, name) is None:
                    continue
                require(
                    self.line.stitch_wire is None,
                    f"settings.{name}",
                    "not available on a line with stitch wires (the window's edges cut the two main wires only)",
                )
                window_takes(self.line, f"settings.{name}")
        try:
            self.settings.run_window_m(self.line)  # run_from_m / run_to_m on the modelled wire
        except ValueError as exc:
            raise ValueError(f"settings.{exc}") from None
        self._check_selection()
        if self.in_service is not None and self.in_service.consumed_damage:
            all_ids = line_dropper_ids(self.line)
            assessed = {all_ids[i] for i in selected_droppers(self)}
            for key, _ in self.in_service.consumed_damage:
                require(key in assessed, "in_service.consumed_damage", f"no dropper {key!r} among those assessed")

    def _check_types(self) -> None:
        """Each field of the type it must have (a ValueError naming it, before anything runs)."""
        for name, kind in (
            ("line", Line),
            ("fatigue", FatigueSetup),
            ("settings", SimulationSettings),
            ("ensemble", Ensemble),
            ("contact_force_filter", ContactForceFilter),
        ):
            value = getattr(self, name)
            require(isinstance(value, kind), name, f"must be a {kind.__name__}, got {value!r}")
        require(
            isinstance(self.traffic, tuple | list) and all(isinstance(t, TrainType) for t in self.traffic),
            "traffic",
            f"must be a tuple of TrainType, got {self.traffic!r}",
        )
        require(
            self.in_service is None or isinstance(self.in_service, InService),
            "in_service",
            f"must be None or an InService, got {self.in_service!r}",
        )
        for name in ("include_edges_in_critical", "stepping_window"):
            require(isinstance(getattr(self, name), bool), name, f"must be True or False, got {getattr(self, name)!r}")
        segments = self.dropper_segments
        require(
            isinstance(segments, int) and not isinstance(segments, bool) and 2 <= segments <= MAX_DROPPER_SEGMENTS,
            "dropper_segments",
            f"must be an integer in [2, {MAX_DROPPER_SEGMENTS}], got {segments!r}",
        )

    def _check_selection(self) -> None:
        """The droppers and spans asked for exist, and select at least one dropper."""
        n = self.line.n_spans
        for name in ("dropper_spans", "analysis_spans"):
            value = getattr(self, name)
            if value is not None:
                whole = isinstance(value, tuple | list) and len(value) == 2
                whole = whole and all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in value)
                require(
                    whole and 1 <= value[0] <= value[1] <= n,
                    name,
                    f"must be two whole span numbers (first, last) with 1 <= first <= last <= {n}, got {value!r}",
                )
        if self.dropper_ids is not None:
            require(
                isinstance(self.dropper_ids, tuple | list) and len(self.dropper_ids) >= 1,
                "dropper_ids",
                f"must be None or a non-empty tuple of ids such as '5-3', got {self.dropper_ids!r}",
            )
            known = set(line_dropper_ids(self.line))
            for i, d in enumerate(self.dropper_ids):
                require(d in known, f"dropper_ids[{i}]", f"unknown dropper id {d!r} (ids are 'span-k', e.g. '5-3')")
                require(
                    d not in self.dropper_ids[:i],
                    f"dropper_ids[{i}]",
                    f"dropper {d!r} is asked for twice (the result holds each dropper once)",
                )
        require(
            selected_droppers(self).size > 0,
            "dropper_ids",
            "selects no dropper: none of the ids lies in dropper_spans",
        )

    @property
    def passages_per_year(self) -> FloatArray:
        """n_t: passages of each type a year."""
        return np.array([t.trains_per_day * self.days_per_year for t in self.traffic])


def edge_spans(a: Assessment) -> tuple[int, int]:
    """Run-in and run-out spans (docs/lives.md, Along the line): the given ones, or the rule
    measured on the EN 50318 line extended to 30 spans (250 and 300 km/h): the loads build up
    over the first ``RUN_IN_SPANS`` spans after the model's start (8 spans at 250 km/h, 11 at 300
    km/h) and the last ``RUN_OUT_SPANS`` see its end (3 at both). On a line too short
    for both, the run-in is shortened first (its droppers carry less than steady loads, the
    run-out's more), so that one span stays between them."""
    n = a.line.n_spans
    run_in = RUN_IN_SPANS if a.run_in_spans is None else a.run_in_spans
    run_out = RUN_OUT_SPANS if a.run_out_spans is None else a.run_out_spans
    while run_in + run_out >= n:
        if a.run_in_spans is None and run_in > 0:
            run_in -= 1
        elif a.run_out_spans is None and run_out > 0:
            run_out -= 1
        else:
            break
    return run_in, run_out


RUN_IN_SPANS = 11
"""Default run-in spans: the build-up measured at 300 km/h (docs/lives.md, Along the line)."""
RUN_OUT_SPANS = 3
"""Default run-out spans: the end effect measured at 250 and 300 km/h (docs/lives.md)."""

STEADY_SPANS = RUN_IN_SPANS + RUN_OUT_SPANS + 1
"""A line of fewer spans has no span with steady loads (the summary warns)."""


def line_dropper_ids(line: Line) -> tuple[str, ...]:
    """The ids of every dropper of the line, span-major (the order of the droppers' indices);
    the spans may hold different numbers (stitch droppers included, in position order)."""
    counts = line.droppers_per_span
    return tuple(dropper_id(s, k) for s, n in enumerate(counts, start=1) for k in range(1, n + 1))


def line_dropper_spans(line: Line) -> IntArray:
    """The span (1..n_spans) of every dropper of the line, span-major."""
    return np.repeat(np.arange(1, line.n_spans + 1), line.droppers_per_span).astype(np.int64)


def select_droppers(line: Line, ids: tuple[str, ...] | None, spans: tuple[int, int] | None) -> IntArray:
    """Indices (into the line's droppers, span-major) of the droppers with the given ids in the
    given spans (None: no restriction)."""
    all_ids = line_dropper_ids(line)
    span = line_dropper_spans(line)
    keep = np.ones(len(all_ids), dtype=bool)
    if spans is not None:
        keep &= (span >= spans[0]) & (span <= spans[1])
    if ids is not None:
        wanted = set(ids)
        keep &= np.array([i in wanted for i in all_ids])
    return np.flatnonzero(keep).astype(np.int64)


def selected_droppers(a: Assessment) -> IntArray:
    """Indices (into the line's droppers, span-major) of the droppers the assessment asks for."""
    return select_droppers(a.line, a.dropper_ids, a.dropper_spans)


def analysis_section_m(a: Assessment) -> tuple[float, float]:
    """The contact-force statistics' section: ``a.analysis_spans``, default the middle two
    (:func:`models.simulation.spans_section_m`)."""
    return spans_section_m(a.line, a.analysis_spans)


# --------------------------------------------------------------------------------------------
# One member


@dataclass(frozen=True)
class MemberDraws:
    """The inputs of member k of a train type."""

    train: Train
    ambient_m: FloatArray
    """(droppers of the line, 2) ambient sideways states."""
    controls: FloatArray
    """The standard normal draws of the speed and the static forces that were scattered (the
    control variates of :func:`fatigue.ensemble.mean_and_se`)."""


def draw_key(name: str) -> int:
    """The key of a train type's draws: the CRC-32 of its name (UTF-8), so that a type's members
    do not depend on the other types or their order. Two names with the same key are refused
    (:class:`Assessment`): their members would be the same draws."""
    return zlib.crc32(name.encode("utf-8"))


def member_draws(a: Assessment, type_index: int, member: int) -> MemberDraws:
    """The draws of member ``member`` of train type ``type_index`` (module docstring): from a
    generator seeded by (seed, crc32 of the type's name, member), drawn in a fixed order (the
    speed, a static force per pantograph, a sideways state per dropper of the line)."""
    tt = a.traffic[type_index]
    key = (draw_key(tt.name), int(member))
    rng = np.random.default_rng(np.random.SeedSequence(entropy=a.ensemble.seed, spawn_key=key))
    z_speed = float(rng.standard_normal())
    speed = tt.train.speed_m_s + tt.speed_scatter_m_s * z_speed
    forces = rng.standard_normal(len(tt.train.pantographs))
    n_droppers = sum(a.line.droppers_per_span)
    ambient = ambient_sideways_states(rng, n_droppers, a.ensemble.ambient_sideways_m)
    pantographs = tuple(
        dataclasses.replace(p, static_force_n=p.static_force_n * max(1.0 + tt.static_force_sigma * float(f), 0.05))
        for p, f in zip(tt.train.pantographs, forces, strict=True)
    )
    train = dataclasses.replace(tt.train, speed_m_s=max(speed, 0.05 * tt.train.speed_m_s), pantographs=pantographs)
    controls = ([z_speed] if tt.speed_scatter_m_s > 0 else []) + (list(forces) if tt.static_force_sigma > 0 else [])
    return MemberDraws(train, ambient, np.array(controls, dtype=float))


@dataclass(frozen=True, eq=False)
class Member:
    """What one passage (member) gives, per selected dropper and per pantograph."""

    type_index: int
    member: int
    speed_m_s: float
    static_force_n: FloatArray
    controls: FloatArray
    """:attr:`MemberDraws.controls`."""
    damage: FloatArray
    """(droppers, 2) damage per passage at the top and the bottom fitting."""
    max_force_n: FloatArray
    min_force_n: FloatArray
    fem_max_force_n: FloatArray
    fem_min_force_n: FloatArray
    slack_time_s: FloatArray
    contact: list[dict[str, float]]
    """EN 50318 statistics of each pantograph over the analysis section."""
    histories: dict[str, npt.NDArray[Any]] | None = None
    """The passage's histories and cycles (the representative member only): see
    :func:`passage_arrays`."""


def run_member(
    a: Assessment, type_index: int, member: int, keep_histories: bool = False, report: Report | None = None
) -> Member:
    """One passage of train type ``type_index``: catenary, multibody droppers, fatigue."""
    quiet: Report = report or (lambda stage, fraction: None)
    draws = member_draws(a, type_index, member)
    quiet("catenary", 0.0)
    stepping = a.settings
    if a.stepping_window:
        behind, ahead = window_lengths_m(a.line, draws.train.speed_m_s)
        stepping = dataclasses.replace(stepping, window_behind_m=behind, window_ahead_m=ahead)
    cat = simulate(a.line, draws.train, stepping, progress=lambda f: quiet("catenary", f))
    idx = selected_droppers(a)
    settings: ChainSettings = dataclasses.replace(LINE_SETTINGS, n_segments=a.dropper_segments)
    fat = a.fatigue
    n = idx.size
    damage = np.zeros((n, 2))
    extremes = np.zeros((n, 4))
    cycles: list[tuple[FloatArray, FloatArray, FloatArray]] = []
    ends: list[str] = []
    slack = np.zeros(n)
    kept: list[dict[str, npt.NDArray[Any]]] = []
    for g0 in range(0, n, DROPPER_GROUP):
        sel = idx[g0 : g0 + DROPPER_GROUP]
        quiet("droppers", g0 / n)
        mb = simulate_line(
            cat,
            droppers=sel,
            settings=settings,
            clamps=a.line,
            sideways_m=draws.ambient_m[sel],
            progress=functools.partial(_group_progress, quiet, g0, sel.size, n),
        )
        quiet("fatigue", g0 / n)
        if keep_histories:
            kept.append(multibody_part(mb))
        for k, d in enumerate(sel):
            j = g0 + k
            per_end, extremes[j], slack[j] = dropper_fatigue(fat, cat, mb, k, int(d))
            damage[j] = [per_end[end].damage_per_passage for end in ("top", "bottom")]
            if keep_histories:
                end = max(per_end, key=lambda e: per_end[e].damage_per_passage)
                c = per_end[end].cycles
                cycles.append((c.ranges, c.means, c.counts))
                ends.append(end)
            quiet("fatigue", (j + 1) / n)
    section = analysis_section_m(a)
    contact = []
    for p in range(cat.contact_force_n.shape[0]):
        stats = evaluate(cat, section, pantograph=p, force_filter=a.contact_force_filter)
        # with the uplift over this pantograph's own passage, as a simulation reports it
        contact.append({"pantograph": p, **stats.as_dict(), "uplift_passage_max_mm": stats.uplift_passage_max_mm})
    return Member(
        type_index=type_index,
        member=member,
        speed_m_s=draws.train.speed_m_s,
        static_force_n=np.array([p.static_force_n for p in draws.train.pantographs]),
        controls=draws.controls,
        damage=damage,
        max_force_n=extremes[:, 0],
        min_force_n=extremes[:, 1],
        fem_max_force_n=extremes[:, 2],
        fem_min_force_n=extremes[:, 3],
        slack_time_s=slack,
        contact=contact,
        histories=passage_arrays(cat, join_parts(kept), idx, cycles, ends) if keep_histories else None,
    )


def _group_progress(report: Report, first: int, size: int, total: int, fraction: float) -> None:
    """The droppers' progress over the passage, from a group's of ``size`` from ``first`` on."""
    report("droppers", (first + fraction * size) / total)


FATIGUE_FIELDS = {
    "ultimate": "fatigue.mean_stress.ultimate",
    "walker_gamma": "fatigue.mean_stress.walker_gamma",
    "force_n": "fatigue.curve",  # a load whose damage leaves the float range: the curve's units
    "moment_nm": "fatigue.section",
    "safety_factor_load": "fatigue.safety_factor_load",
}
"""Where an error of :func:`fatigue.assess_history` on a dropper's loads points in an assessment."""


def dropper_fatigue(
    fat: FatigueSetup, cat: CatenaryResult, mb: DropperResult, k: int, d: int
) -> tuple[dict[str, FatigueAssessment], FloatArray, float]:
    """Dropper k of ``mb`` (dropper d of the line): the fatigue of each end ("top", "bottom") from
    its spliced load history, its (max, min, FEM max, FEM min) force [N] and its slack time in the
    FEM [s]."""
    first, stop = multibody_steps(mb, cat, k)
    fem_first, fem_stop = cat.dropper_force_n.moving_steps(d)
    steps = slice(min(first, fem_first), max(stop, fem_stop))
    per_end: dict[str, FatigueAssessment] = {}
    forces = []
    for end in ("top", "bottom"):
        history = spliced_history(mb, cat, k, f"{end}_force", steps)
        forces.append(history)
        moment = spliced_history(mb, cat, k, f"{end}_moment", steps) if fat.use_moments else None
        moving = moving_part(history, moment)
        try:
            per_end[end] = assess_history(
                history[moving],
                None if moment is None else moment[moving],
                curve=fat.curve,
                section=fat.section,
                mean_stress=fat.mean_stress,
                residue="repeat",
                safety_factor_load=fat.safety_factor_load,
                safety_factor_life=fat.safety_factor_life,
            )
        except ValueError as exc:  # named as the assessment's field, with the dropper it met
            field, _, reason = str(exc).partition(": ")
            span = int(cat.dropper_span[d])
            which = dropper_id(span, int(np.sum(cat.dropper_span[:d] == span)) + 1)
            raise ValueError(f"{FATIGUE_FIELDS.get(field, field)}: {reason} (dropper {which}, {end} clamp)") from exc
    both = np.concatenate(forces)
    # the FEM row's stored part and its two plateaus, not its n_steps samples (which would make
    # this linear in the line per dropper, the fatigue stage quadratic)
    fem, steps_of = cat.dropper_force_n.row_samples(d)
    held = fem[steps_of > 0]
    extremes = np.array([both.max(), both.min(), held.max(), held.min()])
    return per_end, extremes, float(np.sum(steps_of[fem <= 0.0]) * cat.time_step_s)


def moving_part(*histories: FloatArray | None) -> slice:
    """The samples of equal-length histories from the last of their common leading plateau to the
    first of their trailing one (the rest repeats those two samples: before the waves arrive,
    after a stepping window has left the dropper behind). Rainflow collapses a plateau to one
    point, so counting this part gives the cycles of the whole history exactly."""
    given = [h for h in histories if h is not None]
    n = given[0].size
    first, last = n - 1, 0
    for h in given:
        moves = np.flatnonzero(h != h[0])
        if moves.size:
            first = min(first, max(int(moves[0]) - 1, 0))
        ends = np.flatnonzero(h != h[-1])
        if ends.size:
            last = max(last, min(int(ends[-1]) + 1, n - 1))
    if last < first:  # constant throughout
        return slice(0, 1)
    return slice(first, last + 1)


def multibody_part(mb: DropperResult) -> dict[str, npt.NDArray[Any]]:
    """What a passage's histories keep of a group of multibody droppers (float32 where long)."""
    return {
        "mb_time_s": mb.time_s,
        "mb_samples": mb.n_samples,
        "mb_top_force_n": mb.top_force_n.astype(np.float32),
        "mb_bottom_force_n": mb.bottom_force_n.astype(np.float32),
        "mb_top_moment_nm": mb.top_moment_nm.astype(np.float32),
        "mb_bottom_moment_nm": mb.bottom_moment_nm.astype(np.float32),
        "lateral_time_s": mb.lateral_time_s,
        "lateral_m": mb.lateral_m.astype(np.float32),
        "node_arc_m": mb.node_arc_m,
    }


def join_parts(parts: list[dict[str, npt.NDArray[Any]]]) -> dict[str, npt.NDArray[Any]]:
    """The groups' :func:`multibody_part` one after the other (droppers first), arrays of two or
    more axes padded with NaN along axis 1 to the widest group's: each group's samples past its
    own (``mb_samples`` counts the valid ones, as within a group); ``node_arc_m``'s segments are
    the same in every group."""
    out = {}
    for key in parts[0]:
        arrays = [p[key] for p in parts]
        if arrays[0].ndim >= 2:
            width = max(a.shape[1] for a in arrays)
            arrays = [
                np.pad(a, [(0, 0), (0, width - a.shape[1])] + [(0, 0)] * (a.ndim - 2), constant_values=np.nan)
                for a in arrays
            ]
        out[key] = np.concatenate(arrays)
    return out


def passage_arrays(
    cat: CatenaryResult,
    mb: dict[str, npt.NDArray[Any]],
    idx: IntArray,
    cycles: list[tuple[FloatArray, FloatArray, FloatArray]],
    critical_end: list[str],
) -> dict[str, npt.NDArray[Any]]:
    """One passage's histories for plots and the dropper detail (float32 where long); ``mb`` the
    droppers' :func:`multibody_part` (:func:`join_parts` of the groups). The FEM force of each
    dropper and the uplift at each support are kept over their moving steps only
    (:data:`WINDOWED`, :func:`models.records.moving_block`; a whole row: :func:`passage_row`), so
    that the passage's arrays grow with the line, not with its square."""
    offsets = np.cumsum([0] + [c[0].size for c in cycles]).astype(np.int64)
    fem = windowed_arrays("fem_force_n", cat.dropper_force_n, idx)
    uplift = windowed_arrays("support_uplift_m", cat.support_uplift_m, np.arange(len(cat.support_uplift_m)))
    return {
        "time_s": cat.time_s,
        "pantograph_position_m": cat.pantograph_position_m,
        "contact_force_n": cat.contact_force_n.astype(np.float32),
        "support_x_m": cat.support_x_m,
        **uplift,
        "dropper_index": idx,
        **fem,
        **mb,
        "cycle_ranges": np.concatenate([c[0] for c in cycles]) if cycles else np.zeros(0),
        "cycle_means": np.concatenate([c[1] for c in cycles]) if cycles else np.zeros(0),
        "cycle_counts": np.concatenate([c[2] for c in cycles]) if cycles else np.zeros(0),
        "cycle_offsets": offsets,
        "critical_end": np.asarray(critical_end, dtype="U6"),
    }


WINDOWED = ("fem_force_n", "support_uplift_m")
"""The histories :func:`passage_arrays` keeps over each row's moving steps, as three arrays each:
``<name>_window`` (rows x widest, float32, NaN past a row's samples), ``<name>_first_step`` (the
step of a row's first sample) and ``<name>_samples`` (how many); before its first sample a row
holds that sample's value, after its last that one's."""


def windowed_arrays(name: str, rows: SteppedRows, idx: npt.ArrayLike) -> dict[str, npt.NDArray[Any]]:
    """Rows ``idx`` of ``rows`` as the three arrays of :data:`WINDOWED` named after ``name``."""
    first, count, samples = moving_block(rows, idx)
    return {f"{name}_window": samples, f"{name}_first_step": first, f"{name}_samples": count}


def passage_row(arrays: dict[str, npt.NDArray[Any]], name: str, j: int) -> npt.NDArray[Any]:
    """Row j of the history ``name`` (:data:`WINDOWED`) over every step of the passage, from
    :func:`passage_arrays`' arrays (or from the dense array of results stored before 2026-12-17)."""
    if name in arrays:
        return arrays[name][j]
    return row_from_moving(
        int(arrays[f"{name}_first_step"][j]),
        int(arrays[f"{name}_samples"][j]),
        arrays[f"{name}_window"][j],
        int(arrays["time_s"].size),
    )


# --------------------------------------------------------------------------------------------
# The ensemble


class Executor(Protocol):
    """Where members run: anything with ``submit(fn, *args)`` returning a future with
    ``result(timeout)`` (a ``concurrent.futures`` executor, a Dask client). One that also has
    ``result(future, waiting)`` is asked for each result that way (it calls ``waiting()`` while
    it waits, as :func:`models._process.wait_result` does)."""

    def submit(self, fn: Callable[..., Any], /, *args: Any) -> Any: ...


def eligible_for_ranking(a: Assessment, edge: tuple[str, ...]) -> npt.NDArray[np.bool_]:
    """Droppers that may be ranked among the critical ones, given each one's ``edge``."""
    return np.array([a.include_edges_in_critical or not e for e in edge], dtype=bool)


@dataclass(frozen=True, eq=False)
class AssessmentResult:
    """Everything an assessment finds (SI units; per dropper: axis 0 in the order of ``index``)."""

    assessment: Assessment
    index: IntArray
    """Selected droppers (indices into the line's, span-major)."""
    ids: tuple[str, ...]
    span: IntArray
    position_m: FloatArray
    """Along the line, from its first support."""
    length_m: FloatArray
    static_force_n: FloatArray
    edge: tuple[str, ...]
    """"run-in", "run-out" or "" for each dropper."""
    lives: EnsembleLives
    remaining: RemainingLife | None
    members: list[list[Member]]
    """members[t][k]."""

    @property
    def eligible(self) -> npt.NDArray[np.bool_]:
        """Which droppers may be ranked: not in the run-in or run-out spans, unless the
        assessment includes those."""
        return eligible_for_ranking(self.assessment, self.edge)

    @property
    def critical(self) -> IntArray:
        """Positions (into the selected droppers) of the eligible ones that do damage, ranked by
        expected damage per year (a dropper without damage, of infinite life, is never critical)."""
        order = np.argsort(-self.lives.damage_per_year, kind="stable")
        return order[self.eligible[order] & (self.lives.damage_per_year[order] > 0.0)]

    def member_damage(self) -> FloatArray:
        """(types, members, droppers, 2) damage per passage."""
        return np.array([[m.damage for m in row] for row in self.members])

    def contact_statistics(self) -> list[dict[str, Any]]:
        """Per train type and pantograph: each EN 50318 statistic's mean and standard deviation
        over the members."""
        out = []
        for t, row in enumerate(self.members):
            for p in range(len(row[0].contact)):
                stats = {k: np.array([m.contact[p][k] for m in row]) for k in row[0].contact[p] if k != "pantograph"}
                out.append(
                    {
                        "train_type": self.assessment.traffic[t].name,
                        "pantograph": p,
                        "section_m": list(analysis_section_m(self.assessment)),
                        **{k: float(v.mean()) for k, v in stats.items()},
                        "std_over_members": {k: float(v.std(ddof=1)) for k, v in stats.items()},
                    }
                )
        return out


def member_pool(workers: int) -> ProcessPoolExecutor:
    """A local pool for members: spawned processes (a fork of a threaded parent is unsafe) on
    one BLAS thread each, which end with the process that made them."""
    return ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"), initializer=limit_blas_threads)


def assess(
    a: Assessment,
    executor: Executor | None = None,
    workers: int = 1,
    report: Report | None = None,
) -> AssessmentResult:
    """Run the whole assessment: every member of every train type, then the statistics.

    Members run on ``executor`` when given (a process pool, a Dask client), else on a local pool
    of ``workers`` processes, or here one after another (``workers=1``). The result is the same
    in every case, bit for bit. ``report(stage, fraction)`` gets ("members", share done), also
    every half second while members run, so an exception it raises (a cancelled job, a time
    limit) stops the assessment within that time; this function's own pool is then ended at once
    (the caller ends an ``executor`` it passed). A member process that dies raises
    :class:`models._process.MemberDied` with its exit code.
    The local pool's processes are spawned (a fork of a threaded parent is unsafe), so a script
    that calls this with ``workers > 1`` needs the usual ``if __name__ == "__main__":`` guard.
    """
    require(isinstance(workers, int) and workers >= 1, "workers", f"must be an integer >= 1, got {workers!r}")
    say: Report = report or (lambda stage, fraction: None)
    k = a.ensemble.members
    tasks = [(t, m) for t in range(len(a.traffic)) for m in range(k)]
    say("members", 0.0)
    results: dict[tuple[int, int], Member] = {}
    own_pool = None
    if executor is None and workers > 1:
        own_pool = executor = member_pool(workers)
    done = False
    try:
        if executor is None:
            for i, (t, m) in enumerate(tasks):
                results[(t, m)] = run_member(a, t, m, keep_histories=(t, m) == (0, 0))
                say("members", (i + 1) / len(tasks))
        else:
            calls = [(run_member, a, key[0], key[1], key == (0, 0)) for key in tasks]
            futures = list(zip(tasks, submit_all(executor, calls), strict=True))
            own_wait = getattr(executor, "result", None)
            for i, (key, fut) in enumerate(futures):
                waiting = functools.partial(say, "members", i / len(tasks))
                if own_wait is not None:  # the executor waits its own way (the service's)
                    results[key] = own_wait(fut, waiting)
                else:
                    results[key] = wait_result(fut, waiting, executor)
                say("members", (i + 1) / len(tasks))
        done = True
    finally:
        if own_pool is not None:
            if done:
                own_pool.shutdown(wait=True, cancel_futures=True)
            else:  # report raised or a member failed: the running members are not waited for
                stop_pool(own_pool)
    members = [[results[(t, m)] for m in range(k)] for t in range(len(a.traffic))]
    return summarise(a, members)


def summarise(a: Assessment, members: list[list[Member]]) -> AssessmentResult:
    """The statistics of given members (``members[t][k]``, every type with the same K)."""
    idx = selected_droppers(a)
    line = a.line
    span = line_dropper_spans(line)[idx]
    run_in, run_out = edge_spans(a)
    edge = tuple("run-in" if s <= run_in else "run-out" if s > line.n_spans - run_out else "" for s in span.tolist())
    eligible = eligible_for_ranking(a, edge)
    damage = np.array([[m.damage for m in row] for row in members])
    lives = ensemble_lives(
        damage,
        a.passages_per_year,
        controls=[np.array([m.controls for m in row]) for row in members],
        safety_factor_life=a.fatigue.safety_factor_life,
        eligible=eligible,
        seed=a.ensemble.seed,
    )
    all_ids = line_dropper_ids(line)
    ids = tuple(all_ids[i] for i in idx)
    remaining = None
    if a.in_service is not None:
        given = dict(a.in_service.consumed_damage)  # every id among those assessed (Assessment)
        consumed = np.array([given.get(i, math.nan) for i in ids])
        remaining = remaining_life(
            lives.damage_per_year,
            years_in_service=a.in_service.years,
            consumed_damage=consumed,
            safety_factor_life=a.fatigue.safety_factor_life,
            reference_year=a.in_service.reference_year,
        )
    model = cached_model(line, a.settings.element_length_m)  # the droppers' positions and lengths
    mesh = model.mesh
    in_line = np.flatnonzero(mesh.dropper_in_line)
    return AssessmentResult(
        assessment=a,
        index=idx,
        ids=ids,
        span=span,
        position_m=mesh.x_m[mesh.dropper_nodes[in_line]][idx],
        length_m=model.design.length_m[in_line][idx],
        static_force_n=model.static.dropper_force_n[in_line][idx],
        edge=edge,
        lives=lives,
        remaining=remaining,
        members=members,
    )


__all__ = [
    "DEFAULT_MEMBERS",
    "DEFAULT_SPEED_SIGMA_M_S",
    "Assessment",
    "AssessmentResult",
    "Ensemble",
    "FatigueSetup",
    "InService",
    "Member",
    "TrainType",
    "assess",
    "default_speed_sigma_m_s",
    "draw_key",
    "dropper_id",
    "edge_spans",
    "limit_blas_threads",
    "line_dropper_ids",
    "member_draws",
    "member_pool",
    "run_member",
    "select_droppers",
    "selected_droppers",
    "summarise",
]
