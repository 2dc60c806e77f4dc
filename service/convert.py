"""Request schemas to domain objects, in SI units; every domain ValueError gets a field path.

The domain libraries raise ``ValueError("<field>: <reason>")``; here those become
:class:`SpecError` with the JSON path of the offending field, which the app answers as 422.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

import numpy as np

from fatigue import MeanStressCorrection, Section, SNCurve, Traffic, preset_curve
from models.assessment import (
    Assessment,
    Ensemble,
    FatigueSetup,
    InService,
    TrainType,
    default_speed_sigma_m_s,
    line_dropper_ids,
    select_droppers,
)
from models.catenary import build_model
from models.dynamics import SimulationSettings, below_wave_speed, window_lengths_m
from models.en50318 import IDEAL_20_HZ, ContactForceFilter
from models.line import Line, Span, SteadyArm, StitchWire, Wire
from models.pantograph import Pantograph, Train
from models.presets import EN50318_LINE, EN50318_PANTOGRAPH, ILLUSTRATIVE_3MASS_PANTOGRAPH
from models.simulation import check_sections, spans_section_m
from models.wires import wire_type

from .schemas import (
    UNIFORM_LAYOUT,
    AssessmentRequest,
    ContactForceFilterSpec,
    FatigueSpec,
    LineSpec,
    PantographSpec,
    SectionSpec,
    SimulationRequest,
    SimulationTrainSpec,
    TrainSpec,
)

__all__ = [
    "Assessment",
    "FatigueSetup",
    "LimitError",
    "Simulation",
    "SpecError",
    "assessment_from_request",
    "at",
    "check_statics",
    "fatigue_from_spec",
    "line_from_spec",
    "simulation_from_request",
    "traffic_from_spec",
    "train_from_spec",
]

Loc = tuple[str | int, ...]
T = TypeVar("T")

LINE_PRESETS: dict[str, Line] = {"en50318-2002": EN50318_LINE}
PANTOGRAPH_PRESETS: dict[str, Pantograph] = {
    "en50318-2002": EN50318_PANTOGRAPH,
    "illustrative-3-mass": ILLUSTRATIVE_3MASS_PANTOGRAPH,
}


class SpecError(ValueError):
    """A request that is well-formed but physically impossible; answered as HTTP 422."""

    def __init__(self, loc: Loc, msg: str, kind: str = "value_error") -> None:
        super().__init__(f"{'.'.join(map(str, loc))}: {msg}")
        self.loc = loc
        self.msg = msg
        self.kind = kind

    def detail(self) -> dict[str, Any]:
        return {"loc": ["body", *self.loc], "msg": self.msg, "type": self.kind}


class LimitError(SpecError):
    """A request beyond the service's size limits (also 422, naming the limit)."""

    def __init__(self, loc: Loc, msg: str) -> None:
        super().__init__(loc, msg, kind="limit_exceeded")


_FIELD = re.compile(r"^(?P<field>[A-Za-z_]\w*(?:\[\d+\]|\.[A-Za-z_]\w*)*): (?P<reason>.*)$", re.S)
_PART = re.compile(r"[A-Za-z_]\w*|\[\d+\]")


def split_message(message: str) -> tuple[Loc, str]:
    """``"traffic[1].trains_per_day: too few"`` -> (("traffic", 1, "trains_per_day"), "too few")."""
    m = _FIELD.match(message)
    if not m:
        return (), message
    loc = tuple(int(p[1:-1]) if p.startswith("[") else p for p in _PART.findall(m["field"]))
    return loc, m["reason"]


@contextmanager
def at(prefix: Loc, rename: Callable[[Loc], Loc] | None = None) -> Iterator[None]:
    """Turn a domain ValueError raised inside into a SpecError under ``prefix``."""
    try:
        yield
    except SpecError:
        raise
    except ValueError as exc:
        loc, reason = split_message(str(exc))
        if rename is not None:
            loc = rename(loc)
        raise SpecError((*prefix, *loc), reason) from exc


def check_statics(line: Line, element_length_m: float, spec: LineSpec | None = None) -> None:
    """The line's static state (dropper lengths, slack set), solved at submission: a line that
    has none is a 422 at ``line``, not a failed job. ``spec``: the request's line, so that a
    layout error of a line sent as ``spans`` points there (identical spans make a uniform Line,
    whose fields the request never named)."""

    def sent(loc: Loc) -> Loc:
        if spec is not None and spec.spans is not None and loc[:1] and loc[0] in UNIFORM_LAYOUT:
            return ("spans",)
        return loc

    with at(("line",), sent):
        try:
            model = build_model(line, element_length_m)
        except (RuntimeError, ArithmeticError, np.linalg.LinAlgError) as exc:
            raise SpecError(
                ("line",), f"no static state of this line could be found ({exc}); check its wires, heights and droppers"
            ) from exc
        if not np.all(np.isfinite(model.static.displacement_m)):
            raise SpecError(("line",), "the static state of this line is not finite; check its wires and heights")


# --- line -----------------------------------------------------------------------------------

_LINE_REQUIRED = (
    "n_spans",
    "span_length_m",
    "dropper_positions_m",
    "system_height_m",
    "messenger",
    "contact",
)


def wire_from_spec(spec: dict[str, Any], prefix: Loc) -> Wire:
    """A wire spec (as dumped) as the model's Wire: a catalogue type at the tension given, its m'
    and EI unless overridden (:mod:`models.wires`), or every field given."""
    given = {k: v for k, v in spec.items() if v is not None}
    name = given.pop("type", None)
    if name is None:
        for key in ("mass_per_length_kg_m", "bending_stiffness_nm2"):
            if key not in given:
                raise SpecError((*prefix, key), "required when no wire type is given")
        with at(prefix):
            return Wire(**given)
    with at(prefix):
        return wire_type(name).wire(**given)


def line_from_spec(spec: LineSpec) -> Line:
    given = {k: v for k, v in spec.model_dump(exclude={"preset"}).items() if v is not None}
    if "spans" in given:
        for name in UNIFORM_LAYOUT:
            if name in given:
                raise SpecError(("line", name), "give either spans or the uniform layout fields, not both")
    if spec.preset is None:
        required = _LINE_REQUIRED if "spans" not in given else _LINE_REQUIRED_WITH_SPANS
        missing = [k for k in required if k not in given]
        if missing:
            raise SpecError(("line", missing[0]), "required when no preset is given")
    fields: dict[str, Any] = {}
    for key, value in given.items():
        if key in ("messenger", "contact"):
            fields[key] = wire_from_spec(value, ("line", key))
        elif key == "steady_arm":
            with at(("line", key), lambda loc: loc[1:] if loc[:1] == ("steady_arm",) else loc):
                fields[key] = SteadyArm(**value)
        elif key == "mw_support_stiffness_n_m":
            fields[key] = None if value == "rigid" else value
        elif key == "dropper_positions_m":
            fields[key] = tuple(value)
        elif key == "spans":
            fields[key] = tuple(_span_from_spec(v, i) for i, v in enumerate(value))
        elif key == "stitch_wire":
            with at(("line",)):
                fields[key] = StitchWire(**{**value, "dropper_positions_m": tuple(value["dropper_positions_m"])})
        else:
            fields[key] = value
    with at(("line",)):
        if spec.preset is not None:
            return dataclasses.replace(LINE_PRESETS[spec.preset], **fields)
        if "spans" in fields:
            return Line.from_spans(fields.pop("spans"), **fields)
        return Line(**fields)


_LINE_REQUIRED_WITH_SPANS = ("spans", "system_height_m", "messenger", "contact")


def _span_from_spec(value: dict[str, Any], i: int) -> Span:
    with at(("line", "spans", i)):
        return Span(value["length_m"], tuple(value["dropper_positions_m"]), value["contact_wire_presag_m"])


# --- train ----------------------------------------------------------------------------------


def pantograph_from_spec(spec: PantographSpec, i: int, train: Loc = ("train",)) -> Pantograph:
    prefix: Loc = (*train, "pantographs", i)
    if isinstance(spec.model, str):
        base = PANTOGRAPH_PRESETS[spec.model]
        with at(prefix):
            return dataclasses.replace(
                base,
                static_force_n=spec.static_force_n or base.static_force_n,
                aero_a_n=spec.aero_a_n,
                aero_b_n_s2_m2=spec.aero_b_n_s2_m2,
                **_pantograph_conventions(spec),
            )
    with at((*prefix, "model")):
        return Pantograph(
            masses_kg=tuple(spec.model.masses_kg),
            stiffnesses_n_m=tuple(spec.model.stiffnesses_n_m),
            dampings_n_s_m=tuple(spec.model.dampings_n_s_m),
            static_force_n=spec.static_force_n or 120.0,
            aero_a_n=spec.aero_a_n,
            aero_b_n_s2_m2=spec.aero_b_n_s2_m2,
            name="custom",
            **_pantograph_conventions(spec),
        )


def _pantograph_conventions(spec: PantographSpec) -> dict[str, Any]:
    """The convention fields of a pantograph spec (docs/catenary.md)."""
    return {
        "aero_location": spec.aero_location,
        "aero_split": tuple(spec.aero_split or ()),
        "force_reference": spec.force_reference,
    }


def train_from_spec(spec: SimulationTrainSpec, prefix: Loc = ("train",)) -> Train:
    pantographs = tuple(pantograph_from_spec(p, i, prefix) for i, p in enumerate(spec.pantographs))

    def rename(loc: Loc) -> Loc:
        if loc and loc[0] == "pantograph_offsets_m":
            return ("pantographs", *loc[1:], "position_m")
        if loc and loc[0] == "speed_m_s":
            return ("speed_kmh",)
        return loc

    with at(prefix, rename):
        return Train(
            speed_m_s=spec.speed_kmh / 3.6,
            pantographs=pantographs,
            pantograph_offsets_m=tuple(p.position_m for p in spec.pantographs),
        )


# --- fatigue --------------------------------------------------------------------------------


def fatigue_from_spec(spec: FatigueSpec, prefix: Loc = ("fatigue",)) -> FatigueSetup:
    if isinstance(spec.curve, str):
        with at((*prefix, "curve"), lambda loc: ()):
            curve = preset_curve(spec.curve)
    else:
        c = spec.curve
        with at((*prefix, "curve")):
            curve = SNCurve(
                name=c.name,
                knee_amplitude=c.knee_amplitude,
                knee_cycles=c.knee_cycles,
                k1=c.k1,
                miner="custom" if c.k2 is not None else "haibach",
                k2=c.k2,
                amplitude_unit=c.amplitude_unit,
                scatter_tn=c.scatter_tn,
                failure_probability=c.failure_probability,
                illustrative=False,
                provenance="given by the user",
                cutoff_cycles=c.cutoff_cycles,
            )
    if spec.miner is not None:
        with at((*prefix, "miner"), lambda loc: ()):
            curve = curve.with_miner(spec.miner)
    ms = spec.mean_stress
    with at((*prefix, "mean_stress")):
        mean_stress = MeanStressCorrection(method=ms.method, ultimate=ms.ultimate, walker_gamma=ms.walker_gamma)
    section: Section | None = None
    use_moments = False
    if curve.amplitude_unit == "N" and spec.section is not None:
        raise SpecError(
            (*prefix, "section"),
            f"curve {curve.name!r} is load-based (amplitude_unit 'N'): it takes no section, which would be "
            "ignored; leave section out or use a stress-based curve (amplitude_unit 'MPa')",
        )
    if curve.amplitude_unit == "MPa":
        sec = spec.section or SectionSpec()
        names: dict[Loc, Loc] = {("area_m2",): ("area_mm2",), ("wire_diameter_m",): ("strand_wire_diameter_mm",)}
        with at((*prefix, "section"), lambda loc: names.get(loc, loc)):
            if sec.bending == "stranded-wire":
                strand: dict[str, float] = {}
                if sec.ei_eff_nm2 is not None:
                    strand["ei_eff_nm2"] = sec.ei_eff_nm2
                if sec.strand_wire_diameter_mm is not None:
                    strand["wire_diameter_m"] = sec.strand_wire_diameter_mm * 1e-3
                section = Section.stranded_wire(
                    area_m2=sec.area_mm2 * 1e-6, stress_concentration=sec.stress_concentration, **strand
                )
                use_moments = True
            else:
                for name in ("ei_eff_nm2", "strand_wire_diameter_mm"):
                    if getattr(sec, name) is not None:
                        raise SpecError(
                            (*prefix, "section", name),
                            "only used with bending 'stranded-wire'; with bending 'none' it would be ignored",
                        )
                section = Section(area_m2=sec.area_mm2 * 1e-6, stress_concentration=sec.stress_concentration)
    with at(prefix):
        return FatigueSetup(
            curve=curve,
            mean_stress=mean_stress,
            section=section,
            use_moments=use_moments,
            safety_factor_load=spec.safety_factor_load,
            safety_factor_life=spec.safety_factor_life,
        )


def traffic_from_spec(
    trains_per_day: float,
    days_per_year: float,
    prefix: Loc = ("traffic",),
    passages_per_train: int = 1,
    days_loc: Loc | None = None,
) -> Traffic:
    """The library's Traffic (which checks that the passages a year are a positive finite
    number); errors under ``prefix``, ``days_per_year`` at ``days_loc`` (default under prefix)
    and ``pantographs_per_train`` at the request's ``passages_per_train``."""

    def rename(loc: Loc) -> Loc:
        if loc[:1] == ("pantographs_per_train",):
            return ("passages_per_train",)
        if loc[:1] == ("days_per_year",) and days_loc is not None:
            return days_loc
        return (*prefix, *loc)

    with at((), rename):
        return Traffic(
            trains_per_day=trains_per_day, pantographs_per_train=passages_per_train, days_per_year=days_per_year
        )


def train_types_from_request(req: AssessmentRequest) -> tuple[TrainType, ...]:
    """The request's traffic as train types: one (``train`` + ``traffic.trains_per_day``, named
    "train") or the mix ``traffic.types``."""
    traffic = req.traffic
    if traffic.types is not None:
        if req.train is not None:
            raise SpecError(("train",), "give either train (with traffic.trains_per_day) or traffic.types, not both")
        if traffic.trains_per_day is not None:
            raise SpecError(("traffic", "trains_per_day"), "with traffic.types, give trains_per_day per type")
        names = [t.name for t in traffic.types]
        out = []
        for i, spec in enumerate(traffic.types):
            if spec.name in names[:i]:
                raise SpecError(("traffic", "types", i, "name"), f"duplicate train type name {spec.name!r}")
            out.append(
                train_type(
                    spec.name,
                    spec.train,
                    spec.trains_per_day,
                    ("traffic", "types", i),
                    days_per_year=traffic.days_per_year,
                )
            )
        return tuple(out)
    if req.train is None:
        raise SpecError(("train",), "required with traffic.trains_per_day (or give a mix as traffic.types)")
    if traffic.trains_per_day is None:
        raise SpecError(("traffic", "trains_per_day"), "required with train (or give a mix as traffic.types)")
    return (
        train_type(
            "train",
            req.train,
            traffic.trains_per_day,
            ("traffic",),
            train_prefix=("train",),
            days_per_year=traffic.days_per_year,
        ),
    )


def train_type(
    name: str,
    spec: TrainSpec,
    trains_per_day: float,
    prefix: Loc,
    train_prefix: Loc | None = None,
    days_per_year: float = 365.0,
) -> TrainType:
    train_loc = train_prefix if train_prefix is not None else (*prefix, "train")
    train = train_from_spec(spec, train_loc)
    traffic_from_spec(trains_per_day, days_per_year, prefix, days_loc=("traffic", "days_per_year"))

    def rename(loc: Loc) -> Loc:
        if loc and loc[0] == "speed_sigma_m_s":
            return (*train_loc, "speed_sigma_kmh")
        if loc and loc[0] == "static_force_sigma":
            return (*train_loc, "static_force_sigma_pct")
        return (*prefix, *loc)

    with at((), rename):
        return TrainType(
            name=name,
            train=train,
            trains_per_day=trains_per_day,
            speed_sigma_m_s=default_speed_sigma_m_s(train.speed_m_s)
            if spec.speed_sigma_kmh is None
            else spec.speed_sigma_kmh / 3.6,
            static_force_sigma=spec.static_force_sigma_pct / 100.0,
        )


# --- the whole request ----------------------------------------------------------------------


def assessment_from_request(req: AssessmentRequest) -> Assessment:
    line = line_from_spec(req.line)
    types = train_types_from_request(req)
    fat = fatigue_from_spec(req.fatigue)
    opts = req.options
    with at(("options",), lambda loc: loc if loc else ()):
        settings = SimulationSettings(
            time_step_s=opts.time_step_s,
            element_length_m=opts.element_length_m,
            pantograph_start=opts.pantograph_start,
        )
    if opts.element_length_m > min(line.span_lengths_m):
        raise SpecError(("options", "element_length_m"), "is longer than a span")
    if opts.pantograph_start == "all_on_wire":
        room = -line.model_extent_m[0]
        for t in types:
            if t.train.pantograph_offsets_m[-1] > room:
                raise SpecError(
                    ("options", "pantograph_start"),
                    f"'all_on_wire' needs every pantograph on the modelled wire at the start: train type "
                    f"{t.name!r} spans {t.train.pantograph_offsets_m[-1]:g} m behind the first support, the anchor "
                    f"spans {room:g} m (raise line.anchor_spans)",
                )
    analysis = opts.analysis_spans
    ids: tuple[str, ...] | None = None
    spans: tuple[int, int] | None = None
    if not isinstance(opts.droppers, str):  # checked by the Assessment (its spans, ids, selection)
        spans = opts.droppers.spans
        ids = None if opts.droppers.ids is None else tuple(opts.droppers.ids)
    ens = opts.ensemble
    with at(("options", "ensemble"), lambda loc: ("ambient_sideways_mm",) if loc == ("ambient_sideways_m",) else loc):
        ensemble = Ensemble(members=ens.members, seed=ens.seed, ambient_sideways_m=ens.ambient_sideways_mm * 1e-3)
    in_service = None
    if req.in_service is not None:
        spec = req.in_service
        consumed = tuple((spec.consumed_damage or {}).items())
        all_ids = line_dropper_ids(line)
        assessed = {all_ids[i] for i in select_droppers(line, ids, spans)}
        for key, _ in consumed:
            if key not in assessed:
                raise SpecError(
                    ("in_service", "consumed_damage", key),
                    f"no dropper {key!r} among those assessed (ids are 'span-k', e.g. '5-3', in options.droppers)",
                )
        with at(("in_service",), lambda loc: loc if loc and loc[0] != "consumed_damage" else ("consumed_damage",)):
            in_service = InService(years=spec.years, consumed_damage=consumed, reference_year=spec.reference_year)
    one_train = req.train is not None

    def assessment_loc(loc: Loc) -> Loc:
        out = _assessment_loc(loc)
        if one_train and out[:3] == ("traffic", "types", 0):  # the one train is the mix's only type
            rest = out[3:]
            return rest if rest[:1] == ("train",) else ("traffic", *rest)
        return out

    with at((), assessment_loc):
        a = Assessment(
            line=line,
            traffic=types,
            fatigue=fat,
            days_per_year=req.traffic.days_per_year,
            settings=settings,
            dropper_segments=opts.dropper_segments,
            dropper_ids=ids,
            dropper_spans=spans,
            analysis_spans=analysis,
            ensemble=ensemble,
            run_in_spans=opts.run_in_spans,
            run_out_spans=opts.run_out_spans,
            include_edges_in_critical=opts.include_edges_in_critical,
            in_service=in_service,
            contact_force_filter=force_filter_from_spec(opts.contact_force_filter, opts.time_step_s),
            stepping_window=opts.stepping_window,
        )
    return a


def _assessment_loc(loc: Loc) -> Loc:
    """Assessment fields -> request paths."""
    if loc and loc[0] in ("run_in_spans", "run_out_spans", "stepping_window", "analysis_spans", "dropper_segments"):
        return ("options", *loc)
    if loc[:1] == ("dropper_spans",):
        return ("options", "droppers", "spans", *loc[1:])
    if loc[:1] == ("dropper_ids",):  # an id by its index; bare: the selection as a whole
        return ("options", "droppers", *(("ids", *loc[1:]) if len(loc) > 1 else ()))
    if loc and loc[0] == "days_per_year":
        return ("traffic", "days_per_year")
    if loc and loc[0] == "traffic":
        rest = loc[1:]
        if rest[1:] == ("train", "speed_m_s"):  # the request's units
            rest = (*rest[:2], "speed_kmh")
        elif rest[1:] == ("speed_sigma_m_s",):
            rest = (rest[0], "train", "speed_sigma_kmh")
        return ("traffic", "types", *rest)
    return loc


# --- a simulation ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Simulation:
    """The arguments of :func:`models.simulation.run_simulation` for a request."""

    line: Line
    train: Train
    settings: SimulationSettings
    sections_m: tuple[tuple[float, float], ...]
    force_filter: ContactForceFilter = IDEAL_20_HZ


def force_filter_from_spec(spec: ContactForceFilterSpec, time_step_s: float) -> ContactForceFilter:
    """The contact-force filter of a request; 422 under ``options.contact_force_filter`` for a field
    that would be ignored (order or phase but with a Butterworth, a cut-off with no filter) and
    for a Butterworth cut-off at or above the run's Nyquist frequency."""
    prefix: Loc = ("options", "contact_force_filter")
    if spec.kind != "butterworth":
        for name in ("order", "phase"):
            if getattr(spec, name) is not None:
                raise SpecError(
                    (*prefix, name), f"only with kind 'butterworth' (with {spec.kind!r} it would be ignored)"
                )
    if spec.kind == "none" and spec.cutoff_hz is not None:
        raise SpecError((*prefix, "cutoff_hz"), "not with kind 'none' (no filter: it would be ignored)")
    with at(prefix):
        out = ContactForceFilter(
            kind=spec.kind,
            cutoff_hz=IDEAL_20_HZ.cutoff_hz if spec.cutoff_hz is None else spec.cutoff_hz,
            order=IDEAL_20_HZ.order if spec.order is None else spec.order,
            phase=IDEAL_20_HZ.phase if spec.phase is None else spec.phase,
        )
    nyquist = 0.5 / time_step_s
    if out.kind == "butterworth" and out.cutoff_hz >= nyquist:
        raise SpecError(
            (*prefix, "cutoff_hz"),
            f"must be below the Nyquist frequency {nyquist:g} Hz of options.time_step_s, got {out.cutoff_hz:g}",
        )
    return out


def simulation_from_request(req: SimulationRequest) -> Simulation:
    """The line, train, settings, sections and contact-force filter of a simulation request (422s
    naming the field: a section off the line or backwards, spans beyond the line, both sections_m
    and spans, a filter field that would be ignored, a run that would start or end off the
    modelled wire)."""
    line = line_from_spec(req.line)
    train = train_from_spec(req.train)
    with at(("train",), lambda loc: ("speed_kmh",)):
        below_wave_speed(line, train.speed_m_s, "speed_m_s")
    opts = req.options
    with at(("options",), lambda loc: loc if loc else ()):
        SimulationSettings(time_step_s=opts.time_step_s, element_length_m=opts.element_length_m)
    if opts.element_length_m > min(line.span_lengths_m):
        raise SpecError(("options", "element_length_m"), "is longer than a span")
    if opts.sections_m is not None and opts.analysis_spans is not None:
        raise SpecError(("options", "analysis_spans"), "give either sections_m or analysis_spans, not both")
    if opts.analysis_spans is not None:
        with at(("options",), lambda loc: ("analysis_spans",)):
            sections: tuple[tuple[float, float], ...] = (spans_section_m(line, opts.analysis_spans),)
    else:
        given = opts.sections_m or [spans_section_m(line)]
        with at(("options",), lambda loc: ("sections_m", *loc[1:])):
            sections = check_sections(line, given)
    force_filter = force_filter_from_spec(opts.contact_force_filter, opts.time_step_s)
    first, last = min(s[0] for s in sections), max(s[1] for s in sections)

    def run_loc(loc: Loc) -> Loc:
        if loc[:1] == ("run_from_m",):
            return ("run_in_m",) if opts.run_in_m is not None else ("pantograph_start",)
        if loc[:1] == ("run_to_m",):
            return ("run_out_m",)
        return loc

    lo, hi = line.model_extent_m
    for name, room, side in (("run_in_m", first - lo, "before"), ("run_out_m", hi - last, "after")):
        value = getattr(opts, name)
        if value is not None and value > room:
            raise SpecError(
                ("options", name),
                f"must be at most {room:g} m: the modelled wire (anchor spans included) ends {room:g} m {side} the "
                f"analysis sections ({first:g}-{last:g} m), got {value:g} m",
            )
    window: tuple[float | None, float | None] = (None, None)
    if opts.stepping_window:
        if line.stitch_wire is not None:
            raise SpecError(("options", "stepping_window"), "not available on a line with stitch wires")
        try:
            window = window_lengths_m(line, train.speed_m_s)
        except ValueError as exc:
            raise SpecError(("options", "stepping_window"), str(exc).split(": ", 1)[-1]) from None
    with at(("options",), run_loc):
        settings = SimulationSettings(
            time_step_s=opts.time_step_s,
            element_length_m=opts.element_length_m,
            run_from_m=None if opts.run_in_m is None else first - opts.run_in_m,
            run_to_m=None if opts.run_out_m is None else last + opts.run_out_m,
            pantograph_start=opts.pantograph_start,
            window_behind_m=window[0],
            window_ahead_m=window[1],
        )
        settings.run_window_m(line)
        settings.start_positions_m(line, train)  # every pantograph on the modelled wire
    return Simulation(line=line, train=train, settings=settings, sections_m=sections, force_filter=force_filter)
