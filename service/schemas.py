"""Request and response models of the HTTP API (pydantic v2), with units in every name.

Engineering units appear only here, at the edge (``speed_kmh``, ``area_mm2``); everything is
converted to SI once in :mod:`service.convert`.
"""

from __future__ import annotations

import unicodedata
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, StrictFloat

import models.en50318 as me
import models.line as ml
import models.pantograph as mp
from fatigue import PRESET_CURVES
from fatigue.assessment import MAX_TRAINS_PER_DAY
from models.assessment import MIN_PASSAGES_PER_YEAR

LINE_PRESETS = ("en50318-2002",)
PANTOGRAPH_PRESETS = ("en50318-2002", "illustrative-3-mass")
PANTOGRAPH_PRESET_MASSES = (2, 3)
"""Masses of each preset pantograph (a test keeps them equal to service.convert's presets)."""


def present(field: str, json_type: str) -> dict[str, Any]:
    """JSON Schema: ``field`` is given and not null."""
    return {"required": [field], "properties": {field: {"type": json_type}}}


def absent(field: str) -> dict[str, Any]:
    """JSON Schema: ``field`` is left out or null."""
    return {"anyOf": [{"not": {"required": [field]}}, {"properties": {field: {"type": "null"}}}]}


def integral_float_to_int(value: Any) -> Any:
    """2.0 -> 2: JSON Schema counts a number with a zero fraction as an integer (and so do many
    JSON encoders); anything else is left for the strict integer check (which refuses 2.5, "2"
    and true)."""
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


WholeInt = Annotated[int, BeforeValidator(integral_float_to_int)]


def _label(value: str) -> str:
    """A name shown in results: Unicode NFC, without surrounding spaces, with a visible character
    and no control characters (so two names that look the same are the same name)."""
    out = unicodedata.normalize("NFC", value).strip()
    if not out or any(unicodedata.category(ch) in ("Cc", "Cf", "Cs", "Co", "Cn") for ch in out):
        raise ValueError("must hold a visible character and no control characters (newline, tab, NUL, ...)")
    return out


Label = Annotated[str, AfterValidator(_label)]


def _distinct(values: list[float]) -> list[float]:
    """The same case twice would be computed twice and reported twice."""
    if len(set(values)) != len(values):
        raise ValueError("must be distinct (each speed once)")
    return values


"""A name given by the user (a train type's, a study variant's): :func:`_label`."""
"""An integer of a request: a JSON integer or a number with a zero fraction (2.0), nothing else."""


class Strict(BaseModel):
    """Request models: unknown fields, numbers given as strings or booleans, and NaN or
    infinity (1e400 parses as infinity) are all 422s naming the field."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


# --- line -----------------------------------------------------------------------------------


WireTypeName = Literal[
    "AC-80",
    "AC-100",
    "AC-107",
    "AC-120",
    "AC-150",
    "BzII-50",
    "BzII-70",
    "BzII-95",
    "BzII-120",
    "Cu-50",
    "Cu-70",
    "Cu-120",
]
"""The names of models.wires.WIRE_TYPES (a test keeps them equal)."""


class WireSpec(Strict):
    """A wire: a catalogue ``type`` with its tension (its m' and EI, either overridable), or every
    field (``type`` left out: ``mass_per_length_kg_m`` and ``bending_stiffness_nm2`` required)."""

    model_config = ConfigDict(
        extra="forbid",
        strict=True,
        allow_inf_nan=False,
        json_schema_extra={
            "if": absent("type"),
            "then": {"allOf": [present("mass_per_length_kg_m", "number"), present("bending_stiffness_nm2", "number")]},
        },
    )

    type: WireTypeName | None = Field(
        None,
        description="A catalogue wire type (GET /v1/presets/wires: section, m', EI and their provenance): EN 50149 "
        "contact wires AC-80 .. AC-150, Bz II and Cu stranded messengers; its tension is still given here",
    )
    tension_n: float = Field(
        gt=0,
        le=ml.MAX_TENSION_N,
        description="Wire tension [N], always given (a type documents the tensions in use, it imposes none)",
    )
    mass_per_length_kg_m: float | None = Field(
        None,
        gt=0,
        le=ml.MAX_MASS_PER_LENGTH_KG_M,
        description="Mass per length [kg/m]; with a type: overrides the catalogue's",
    )
    bending_stiffness_nm2: float | None = Field(
        None,
        ge=0,
        le=ml.MAX_BENDING_STIFFNESS_NM2,
        description="Bending stiffness EI [N m^2]; with a type: overrides the catalogue's (an estimate)",
    )


class SteadyArmSpec(Strict):
    mass_kg: float = Field(
        1.0, ge=0, le=ml.MAX_POINT_MASS_KG, description="Point mass on the contact wire at each support [kg]"
    )
    vertical_stiffness_n_m: float = Field(
        0.0, ge=0, le=ml.MAX_SUPPORT_STIFFNESS_N_M, description="Vertical spring of the arm [N/m]; 0 = hinged"
    )


SupportStiffness = Annotated[float, Field(gt=0, le=ml.MAX_SUPPORT_STIFFNESS_N_M)]
DropperPosition = Annotated[float, Field(ge=ml.MIN_DROPPER_GAP_M, le=ml.MAX_SPAN_LENGTH_M)]

UNIFORM_LAYOUT = ("n_spans", "span_length_m", "dropper_positions_m", "contact_wire_presag_m")
"""The fields of a line of identical spans, which ``spans`` replaces (not both)."""


class SpanSpec(Strict):
    """One span of a line of spans that differ (docs/catenary.md, Line layouts)."""

    length_m: float = Field(gt=0, le=ml.MAX_SPAN_LENGTH_M, description="Span length [m]")
    dropper_positions_m: list[DropperPosition] = Field(
        default_factory=list,
        max_length=200,
        description="Dropper positions from the span's first support [m], increasing, at least "
        f"{ml.MIN_DROPPER_GAP_M:g} m from the supports and from each other (those of a stitch wire apart)",
    )
    contact_wire_presag_m: float = Field(
        0.0, ge=0, le=ml.MAX_SYSTEM_HEIGHT_M, description="Mid-span pre-sag of the contact wire [m]"
    )


class StitchWireSpec(Strict):
    """A stitch wire at every support (stitched catenary): a tensioned string clamped to the
    messenger half its length each side of the support, carrying its own droppers."""

    length_m: float = Field(gt=0, le=ml.MAX_SPAN_LENGTH_M, description="Stitch wire length [m] (e.g. 14-18)")
    tension_n: float = Field(
        ge=ml.MIN_STITCH_TENSION_N, le=ml.MAX_TENSION_N, description="Stitch wire tension [N] (e.g. 2800-3500)"
    )
    mass_per_length_kg_m: float = Field(
        0.31, gt=0, le=ml.MAX_MASS_PER_LENGTH_KG_M, description="Mass per length [kg/m] (Bz 35 mm^2: 0.31)"
    )
    dropper_positions_m: list[Annotated[float, Field(ge=-ml.MAX_SPAN_LENGTH_M / 2, le=ml.MAX_SPAN_LENGTH_M / 2)]] = (
        Field(
            default_factory=list,
            max_length=20,
            description="Stitch dropper positions from the support [m] (negative: before it), increasing, within "
            f"the stitch wire and at least {ml.MIN_DROPPER_GAP_M:g} m from its clamps, the support and each other",
        )
    )


def line_rules() -> dict[str, Any]:
    """JSON Schema rules of a LineSpec: ``spans`` replaces the uniform layout fields; without a
    preset the geometry and wires are required (service.convert)."""
    uniform = {
        "allOf": [
            present("n_spans", "integer"),
            present("span_length_m", "number"),
            present("dropper_positions_m", "array"),
        ]
    }
    no_preset = {"required": ["preset"], "properties": {"preset": {"type": "null"}}}
    given = [present("system_height_m", "number"), present("messenger", "object"), present("contact", "object")]
    return {
        "allOf": [
            {"if": present("spans", "array"), "then": {"allOf": [absent(name) for name in UNIFORM_LAYOUT]}},
            {"if": no_preset, "then": {"allOf": [*given, {"anyOf": [present("spans", "array"), uniform]}]}},
        ]
    }


class LineSpec(Strict):
    """A preset line, a preset with some fields overridden, or a full line (``preset: null``).

    ``spans`` gives spans that differ and replaces ``n_spans``, ``span_length_m``,
    ``dropper_positions_m`` and ``contact_wire_presag_m`` (not together with any of them)."""

    model_config = ConfigDict(json_schema_extra=line_rules())

    preset: Literal["en50318-2002"] | None = Field(
        "en50318-2002",
        description="Start from this preset; null to give every field (n_spans, span_length_m, dropper_positions_m, "
        "or spans instead of those three, system_height_m, messenger and contact are then required; the others "
        "have the model's defaults)",
    )
    n_spans: Annotated[int, Field(ge=1, le=ml.MAX_SPANS), BeforeValidator(integral_float_to_int)] | None = Field(
        None,
        description="Number of spans of the line (the anchor spans not counted); at most the server's "
        "DROPPERLIFE_MAX_SPANS (60 by default)",
    )
    span_length_m: float | None = Field(None, gt=0, le=ml.MAX_SPAN_LENGTH_M, description="Span length [m]")
    dropper_positions_m: (
        list[Annotated[float, Field(ge=ml.MIN_DROPPER_GAP_M, le=ml.MAX_SPAN_LENGTH_M - ml.MIN_DROPPER_GAP_M)]] | None
    ) = Field(
        None,
        description="Dropper positions from the span's first support [m], increasing, at least "
        f"{ml.MIN_DROPPER_GAP_M:g} m from the supports and from each other",
        min_length=1,
        max_length=200,
    )
    system_height_m: float | None = Field(
        None, gt=0, le=ml.MAX_SYSTEM_HEIGHT_M, description="Messenger above contact wire at supports [m]"
    )
    contact_wire_presag_m: float | None = Field(
        None,
        ge=0,
        le=ml.MAX_SYSTEM_HEIGHT_M,
        description="Mid-span pre-sag of the contact wire [m], below system_height_m",
    )
    messenger: WireSpec | None = Field(None, description="The messenger wire (default: the preset's)")
    contact: WireSpec | None = Field(None, description="The contact wire (default: the preset's)")
    dropper_stiffness_n_m: float | None = Field(
        None, gt=0, le=ml.MAX_DROPPER_STIFFNESS_N_M, description="Axial stiffness of a dropper [N/m]"
    )
    dropper_clamp_mass_mw_kg: float | None = Field(
        None, ge=0, le=ml.MAX_POINT_MASS_KG, description="Dropper clamp on the messenger [kg]"
    )
    dropper_clamp_mass_cw_kg: float | None = Field(
        None, ge=0, le=ml.MAX_POINT_MASS_KG, description="Dropper clamp on the contact wire [kg]"
    )
    steady_arm: SteadyArmSpec | None = Field(
        None, description="The steady arm at every support (default: the preset's, or a 1 kg hinged arm)"
    )
    mw_support_stiffness_n_m: SupportStiffness | Literal["rigid"] | None = Field(
        None, description="Vertical stiffness of the messenger support [N/m], or 'rigid'"
    )
    anchor_spans: Annotated[int, Field(ge=0, le=5), BeforeValidator(integral_float_to_int)] | None = Field(
        None,
        description="Extra spans modelled beyond each end (at least 1 with end_condition 'absorbing'; with 0 "
        "the line's end supports are the wires' pinned ends)",
    )
    end_condition: Literal["pinned", "absorbing"] | None = Field(None, description="Wires past the anchor spans")
    rayleigh_alpha_1_s: float | None = Field(
        None, ge=0, le=ml.MAX_RAYLEIGH_ALPHA_1_S, description="Rayleigh mass coefficient [1/s] (above: overdamped)"
    )
    rayleigh_beta_s: float | None = Field(
        None, ge=0, le=ml.MAX_RAYLEIGH_BETA_S, description="Rayleigh stiffness coefficient [s] (above: overdamped)"
    )
    rayleigh_beta_on: Literal["wires", "wires_and_taut_droppers"] | None = Field(
        None,
        description="What the Rayleigh stiffness term damps: the wires only (the preset's, the model's default) or "
        "the wires and every dropper as if taut (beta k_d on each dropper, as codes forming C from the assembled "
        "stiffness do); docs/catenary.md",
    )
    spans: list[SpanSpec] | None = Field(
        None,
        min_length=1,
        max_length=ml.MAX_SPANS,
        description="Spans that differ, in order along the line (replaces n_spans, span_length_m, "
        "dropper_positions_m and contact_wire_presag_m); anchor spans copy the first and last",
    )
    stitch_wire: StitchWireSpec | None = Field(
        None, description="A stitch wire at every support (anchor spans included); null or absent: none"
    )


# --- train, traffic -------------------------------------------------------------------------


class CustomPantographSpec(Strict):
    masses_kg: list[Annotated[float, Field(gt=0, le=mp.MAX_MASS_KG)]] = Field(
        min_length=1,
        max_length=6,
        description="Lumped masses, head first [kg]; stiffnesses_n_m and dampings_n_s_m give one value per mass",
    )
    stiffnesses_n_m: list[Annotated[float, Field(ge=0, le=mp.MAX_STIFFNESS_N_M)]] = Field(
        min_length=1,
        max_length=6,
        description="Spring below each mass, the last to the roof [N/m]; as many as masses_kg",
    )
    dampings_n_s_m: list[Annotated[float, Field(ge=0, le=mp.MAX_DAMPING_N_S_M)]] = Field(
        min_length=1,
        max_length=6,
        description="Damper below each mass, the last to the roof [N s/m]; as many as masses_kg",
    )


def pantograph_rules() -> dict[str, Any]:
    """JSON Schema rules of a PantographSpec (models.pantograph): aero_split is given with
    aero_location 'split' and only then, with one share per mass of a preset (the model's default
    is the first preset)."""
    per_preset: list[dict[str, Any]] = []
    for name, n in zip(PANTOGRAPH_PRESETS, PANTOGRAPH_PRESET_MASSES, strict=True):
        chosen: dict[str, Any] = {"required": ["model"], "properties": {"model": {"const": name}}}
        if name == PANTOGRAPH_PRESETS[0]:
            chosen = {"anyOf": [{"not": {"required": ["model"]}}, chosen]}
        per_preset.append({"if": chosen, "then": {"properties": {"aero_split": {"minItems": n, "maxItems": n}}}})
    split = {"required": ["aero_location"], "properties": {"aero_location": {"const": "split"}}}
    return {"allOf": [{"if": split, "then": present("aero_split", "array"), "else": absent("aero_split")}, *per_preset]}


class PantographSpec(Strict):
    """One raised pantograph: a preset or custom mass chain, its uplift and where it runs in the train."""

    model_config = ConfigDict(json_schema_extra=pantograph_rules())

    model: Literal["en50318-2002", "illustrative-3-mass"] | CustomPantographSpec = Field(
        "en50318-2002", description="A preset name or a custom lumped-mass chain"
    )
    static_force_n: float | None = Field(
        None, gt=0, le=mp.MAX_UPLIFT_N, description="Static uplift force [N] (default: the model's)"
    )
    aero_a_n: float = Field(
        0.0, ge=-mp.MAX_UPLIFT_N, le=mp.MAX_UPLIFT_N, description="Aerodynamic uplift a in a + b v^2 [N]"
    )
    aero_b_n_s2_m2: float = Field(
        0.0,
        ge=-mp.MAX_UPLIFT_N / 100.0**2,
        le=mp.MAX_UPLIFT_N / 100.0**2,
        description="Aerodynamic uplift b in a + b v^2 [N s^2/m^2]; static + a + b v^2 must lie in "
        f"(0, {mp.MAX_UPLIFT_N:g}] N at the speed",
    )
    position_m: float = Field(
        0.0,
        ge=0,
        description="Distance behind the leading pantograph [m]: 0 for the first pantograph listed, then "
        "increasing by at least 1 m (pantographs listed front to back)",
    )
    aero_location: Literal["lowest_mass", "head", "split"] = Field(
        "lowest_mass",
        description="Where the aerodynamic force a + b v^2 acts: the lowest mass (the frame, EN 50318:2002 eq. 1; "
        "default), the head, or split by aero_split; docs/catenary.md",
    )
    aero_split: list[Annotated[float, Field(ge=0, le=1)]] | None = Field(
        None,
        min_length=1,
        max_length=6,
        description="With aero_location 'split' (and only then): the share of the aerodynamic force on each mass, "
        "head first, one per mass of the model, summing to 1",
    )
    force_reference: Literal["design_height", "start"] = Field(
        "design_height",
        description="Where the springs give the static force: with the head at the contact wire's design height "
        "(default; the static contact force at the start is then lower by the roof spring times the wire's "
        "static lift) or at the pantograph's start (the static contact force there is static + aero exactly)",
    )


MIN_SPEED_KMH = 1.0
"""Below it no passage of a line fits any simulated-time limit (and a denormal speed is 0 m/s)."""


class SimulationTrainSpec(Strict):
    """A train run at one speed: its speed and raised pantographs."""

    speed_kmh: float = Field(
        ge=MIN_SPEED_KMH,
        le=500,
        description="Timetable speed [km/h]. The passage, (the line's length + the last pantograph's position) / "
        "speed, must last at most the server's DROPPERLIFE_MAX_SIMULATED_S (120 s by default: at least 18 km/h on "
        "the 600 m reference line) in at most DROPPERLIFE_MAX_TIME_STEPS time steps (400,000); beyond, a 422 "
        "names the limit. It must be below the contact wire's wave speed sqrt(T / rho) (438 km/h on the "
        "reference line; 422 otherwise); beyond 70 % of it (EN 50119) the result carries a warning",
    )
    pantographs: list[PantographSpec] = Field(
        default_factory=lambda: [PantographSpec()],
        min_length=1,
        max_length=8,
        description="Raised pantographs",
    )


class TrainSpec(SimulationTrainSpec):
    """A train of the traffic: its speed and pantographs, and how its passages scatter."""

    speed_sigma_kmh: float | None = Field(
        None,
        ge=0,
        le=50,
        description="Standard deviation of the actual speed around the timetable speed [km/h], at most 20 % of "
        "it; default 2 km/h (at most 10 % of the speed): an assumption, no published distribution was found",
    )
    static_force_sigma_pct: float = Field(
        0.0, ge=0, le=30, description="Standard deviation of each pantograph's static force [% of its value]"
    )


MIN_TRAINS_PER_DAY = MIN_PASSAGES_PER_YEAR
"""With at least one day of operation a year, the least traffic an assessment takes."""


class TrainTypeSpec(Strict):
    name: Label = Field(
        min_length=1,
        max_length=60,
        description="Label of the train type in the results (unique; Unicode NFC, surrounding spaces removed)",
    )
    train: TrainSpec = Field(description="The type's train: its timetable speed and raised pantographs")
    trains_per_day: float = Field(
        ge=MIN_TRAINS_PER_DAY, le=MAX_TRAINS_PER_DAY, description="Trains of this type per day on the track [1/day]"
    )


class TrainTrafficSpec(Strict):
    """How often one train passes."""

    trains_per_day: float = Field(
        ge=MIN_TRAINS_PER_DAY, le=MAX_TRAINS_PER_DAY, description="Trains per day on the track [1/day]"
    )
    days_per_year: float = Field(365.0, ge=1, le=366, description="Days of operation per year")


class TrafficSpec(Strict):
    """Either ``trains_per_day`` (the one train given as ``train``) or a mix of train ``types``."""

    trains_per_day: float | None = Field(
        None,
        ge=MIN_TRAINS_PER_DAY,
        le=MAX_TRAINS_PER_DAY,
        description="Trains per day on the track [1/day] (with the request's `train`; not with types)",
    )
    types: list[TrainTypeSpec] | None = Field(
        None,
        min_length=1,
        max_length=8,
        description="A traffic mix: train types with their trains per day (without the request's `train`)",
    )
    days_per_year: float = Field(365.0, ge=1, le=366, description="Days of operation per year")


# --- fatigue --------------------------------------------------------------------------------


MAX_FORCE_N = 1.0e6
"""Plausibility bound of a measured load: a bronze dropper breaks near 5 kN; beyond 1 MN the unit is wrong."""
MAX_MOMENT_NM = 1.0e4
"""Plausibility bound of a measured end moment (a dropper's is below 1 N m)."""


class CustomCurveSpec(Strict):
    name: Label = Field("custom", min_length=1, max_length=80, description="Label of the curve in the results")
    amplitude_unit: Literal["N", "MPa"] = Field(description="The curve's amplitude: load [N] or stress [MPa]")
    knee_amplitude: float = Field(
        gt=0,
        description="Amplitude at the knee, in amplitude_unit: half the range (a code that gives ranges, as EN "
        "1993-1-9's Delta sigma_D, is halved here; the cycles' ranges are ranges)",
    )
    knee_cycles: float = Field(
        ge=1, le=1e12, description="Cycles at the knee (1 to 1e12: a knee beyond describes no usable curve)"
    )
    k1: float = Field(ge=1, le=100, description="Basquin slope above the knee")
    cutoff_cycles: float | None = Field(
        None,
        gt=1,
        le=1e15,
        description="Cut-off: amplitudes below the curve's amplitude at this many cycles do no damage (EN 1993-1-9: "
        "1e8); beyond knee_cycles, with a slope below the knee (not Miner 'original'); null: none",
    )
    k2: float | None = Field(
        None,
        ge=1,
        le=1000,
        description="Slope below the knee. Given, it is the curve's (Miner 'custom') and is kept: fatigue.miner "
        "must then be left out (422: the override would replace it). Omitted: Haibach, k2 = 2 k1 - 1, unless "
        "fatigue.miner says otherwise",
    )
    scatter_tn: float = Field(1.0, ge=1, le=1000, description="Scatter T_N = N_10% / N_90%")
    failure_probability: float = Field(0.5, gt=0, lt=1, description="Failure probability of the life")


class MeanStressSpec(Strict):
    """``ultimate`` is required by, and only allowed with, Goodman and Gerber; ``walker_gamma``
    likewise with Walker (stated as ``allOf`` if/then/else rules in the schema)."""

    model_config = ConfigDict(
        json_schema_extra={
            "allOf": [
                {
                    "if": {"required": ["method"], "properties": {"method": {"enum": ["goodman", "gerber"]}}},
                    "then": present("ultimate", "number"),
                    "else": absent("ultimate"),
                },
                {
                    "if": {"required": ["method"], "properties": {"method": {"const": "walker"}}},
                    "then": present("walker_gamma", "number"),
                    "else": absent("walker_gamma"),
                },
            ]
        }
    )

    method: Literal["none", "goodman", "gerber", "swt", "walker"] = Field(
        "none",
        description="Mean-stress correction: none, goodman or gerber (with ultimate), swt (Smith-Watson-Topper) "
        "or walker (with walker_gamma); docs/fatigue.md",
    )
    ultimate: float | None = Field(
        None, gt=0, description="Ultimate strength, curve's unit: required by goodman and gerber, else null"
    )
    walker_gamma: float | None = Field(None, gt=0, le=1, description="Walker exponent: required by walker, else null")


class SectionSpec(Strict):
    """Cross-section for stress-based curves (defaults: the Bz II 10 mm^2 dropper wire)."""

    area_mm2: float = Field(
        9.6, ge=0.01, le=10_000, description="Load-bearing area [mm^2] (0.01 mm^2, a 0.1 mm wire, to 100 cm^2)"
    )
    stress_concentration: float = Field(1.0, ge=1, description="Stress concentration factor at the fitting")
    bending: Literal["stranded-wire", "none"] = Field(
        "stranded-wire",
        description="Bending stress from the end moment (one strand wire at the strand's curvature M / EI_eff: "
        "sigma_b = E_w d_w M / (2 EI_eff), E_w 110 GPa assumed), or none",
    )
    ei_eff_nm2: float | None = Field(
        None,
        gt=0,
        le=1e3,
        description="With stranded-wire bending: the strand's effective bending stiffness [N m^2]; default "
        "(null) the Bz II 10 mm^2 dropper wire's 0.0227 N m^2, whatever area_mm2 is, so give it for another wire",
    )
    strand_wire_diameter_mm: float | None = Field(
        None,
        gt=0,
        le=10,
        description="With stranded-wire bending: the diameter of one strand wire [mm]; default (null) 0.5 mm, "
        "an assumption for the Bz II 10 mm^2 wire (49 wires)",
    )


def stress_curve() -> dict[str, Any]:
    """JSON Schema of a FatigueSpec whose curve is stress-based (a preset in MPa or a custom MPa curve)."""
    names = sorted(name for name, curve in PRESET_CURVES.items() if curve.amplitude_unit == "MPa")
    return {
        "required": ["curve"],
        "properties": {
            "curve": {
                "anyOf": [
                    {"enum": names},
                    {
                        "type": "object",
                        "required": ["amplitude_unit"],
                        "properties": {"amplitude_unit": {"const": "MPa"}},
                    },
                ]
            }
        },
    }


CurvePreset = Literal["illustrative-dropper-wire-stress-k5", "illustrative-dropper-load-k5"]
"""The names of fatigue.PRESET_CURVES (a test keeps them equal)."""


class FatigueSpec(Strict):
    """The S-N curve, its Miner variant and mean-stress correction, safety factors and (for a
    stress-based curve) the cross-section."""

    # a section turns load into stress: only with a stress-based curve
    model_config = ConfigDict(json_schema_extra={"if": present("section", "object"), "then": stress_curve()})

    curve: CurvePreset | CustomCurveSpec = Field(
        "illustrative-dropper-load-k5",
        description="S-N curve preset name (GET /v1/presets) or a custom curve",
    )
    miner: Literal["original", "elementary", "haibach"] | None = Field(
        None,
        description="Override the curve's Miner variant (slope below the knee); not with a custom curve that "
        "gives its own k2 (422)",
    )
    mean_stress: MeanStressSpec = Field(
        default_factory=MeanStressSpec, description="Mean-stress correction of the cycles (default: none)"
    )
    safety_factor_load: float = Field(1.0, ge=1, le=100, description="Factor on the load before damage")
    safety_factor_life: float = Field(1.0, ge=1, le=100, description="Factor dividing the life")
    section: SectionSpec | None = Field(
        None,
        description="Only for a stress-based curve (amplitude_unit 'MPa'; null: the defaults, the Bz II 10 mm^2 "
        "dropper wire with bending); given with a load-based curve, or with counted cycles, it answers 422 (it "
        "would be ignored)",
    )


# --- options --------------------------------------------------------------------------------


class DropperSelection(Strict):
    spans: tuple[WholeInt, WholeInt] | None = Field(None, strict=False, description="First and last span (inclusive)")
    ids: list[str] | None = Field(
        None,
        min_length=1,
        max_length=5000,
        description="Dropper ids such as '5-3' (with spans: those of them in the spans)",
    )


class EnsembleSpec(Strict):
    members: WholeInt = Field(32, ge=2, le=256, description="Passages simulated per train type (K); docs/lives.md")
    seed: WholeInt = Field(0, ge=0, le=2**63 - 1, description="Seed of the members' random draws")
    ambient_sideways_mm: float = Field(
        1.0,
        ge=0,
        le=20,
        description="RMS of each dropper's ambient sideways motion in its first mode before the train [mm] "
        "(an assumption: docs/lives.md)",
    )


MIN_TIME_STEP_S = 1e-4


class ContactForceFilterSpec(Strict):
    """The low-pass filter of the contact force before its statistics (``models.en50318.ContactForceFilter``).

    ``order`` and ``phase`` only with ``butterworth``, ``cutoff_hz`` not with ``none`` (422
    otherwise: they would be ignored; stated as if/then rules in the schema)."""

    model_config = ConfigDict(
        extra="forbid",
        strict=True,
        allow_inf_nan=False,
        json_schema_extra={
            "allOf": [
                {
                    "if": {"required": ["kind"], "properties": {"kind": {"const": "butterworth"}}},
                    "else": {"allOf": [absent("order"), absent("phase")]},
                },
                {"if": {"required": ["kind"], "properties": {"kind": {"const": "none"}}}, "then": absent("cutoff_hz")},
            ]
        },
    )

    kind: Literal["ideal", "butterworth", "none"] = Field(
        "ideal",
        description="'ideal' (default): every Fourier component above the cut-off zeroed, EN 50318:2002 as the "
        "seed paper applies it (the 2002 reference ranges were obtained so); 'butterworth': a Butterworth low-pass "
        "(scipy.signal.butter), as published results after 2002 mostly state and as a measuring system filters; "
        "'none': the raw force. Contact loss always counts the unfiltered force; docs/catenary.md",
    )
    cutoff_hz: float | None = Field(
        None,
        gt=0,
        le=0.5 / MIN_TIME_STEP_S,
        description="Cut-off [Hz], default 20 (EN 50318's band): the ideal filter's band edge, the -3 dB frequency "
        "of one Butterworth pass; a Butterworth's must be below the Nyquist frequency 1 / (2 time_step_s). Not "
        "with 'none'",
    )
    order: Annotated[int, Field(ge=1, le=me.MAX_BUTTERWORTH_ORDER), BeforeValidator(integral_float_to_int)] | None = (
        Field(
            None,
            description="Butterworth order of one pass, default 4 (the order the reference data quotes); only with "
            "'butterworth'",
        )
    )
    phase: Literal["zero", "causal"] | None = Field(
        None,
        description="Butterworth only: 'zero' (default) forward and backward (scipy.signal.sosfiltfilt, no phase "
        "shift: -6 dB at the cut-off, the usual choice in post-processing), 'causal' forward once "
        "(scipy.signal.sosfilt, the phase lag of a measuring system's analogue filter)",
    )


class OptionsSpec(Strict):
    droppers: Literal["all"] | DropperSelection = Field("all", description="Which droppers to assess")
    ensemble: EnsembleSpec = Field(default_factory=EnsembleSpec, description="Ensemble of passages")
    run_in_spans: Annotated[int, Field(ge=0), BeforeValidator(integral_float_to_int)] | None = Field(
        None,
        description="First spans whose droppers see the model's start (default: docs/lives.md rule); with "
        "run_out_spans fewer than the line's spans",
    )
    run_out_spans: Annotated[int, Field(ge=0), BeforeValidator(integral_float_to_int)] | None = Field(
        None, description="Last spans whose droppers see the model's end; with run_in_spans fewer than the line's spans"
    )
    include_edges_in_critical: bool = Field(
        False, description="Rank run-in and run-out droppers among the critical ones too"
    )
    time_step_s: float = Field(1.0e-3, ge=1e-4, le=5e-3, description="Catenary time step [s]")
    element_length_m: float = Field(0.5, ge=0.05, le=5.0, description="Catenary element length [m]")
    dropper_segments: WholeInt = Field(30, ge=4, le=120, description="Rigid segments per multibody dropper")
    analysis_spans: tuple[WholeInt, WholeInt] | None = Field(
        None,
        strict=False,  # a JSON array for the pair; its items stay strict integers
        description="Spans of the contact-force statistics, first and last (1 <= first <= last <= the line's spans; "
        "default: the middle two)",
    )
    pantograph_start: Literal["enter_at_run_from", "all_on_wire"] = Field(
        "enter_at_run_from",
        description="How the pantographs start: each coming onto the wire at the line's first support against the "
        "wire as it finds it (default), or all on the wire at the start in coupled static equilibrium (the "
        "leading one at the first support, the others behind it on the anchor spans); docs/catenary.md",
    )
    contact_force_filter: ContactForceFilterSpec = Field(
        default_factory=ContactForceFilterSpec,
        description="Filter of the contact force before the summary's contact statistics (not the dropper loads): "
        "the ideal 20 Hz low-pass (default, EN 50318:2002), a Butterworth or none; docs/catenary.md",
    )
    stepping_window: bool = Field(
        False,
        description="Step only the wire within 2 (c - v) T_b behind and ahead of each passage's train (c the wires' "
        "wave speed, T_b the time of 11 spans of travel: 617 m at 300 km/h, 1004 m at 250 km/h on the reference "
        "line; models.dynamics.window_lengths_m at the passage's drawn speed), so that a long line costs a constant "
        "time per span. Against the whole line (40 spans, 300 km/h, 8 paired passages) every steady dropper's "
        "expected damage moved by less than 1 standard error of it but one (median 0.00 %, summed -0.3 %); single "
        "passages of droppers near slack move more. Pays on lines longer than about 20 spans at 300 km/h; not with "
        "stitch wires, nor with a wire whose bending length sqrt(EI / T) exceeds 1 m. docs/catenary.md, 'Stepping "
        "window'",
    )


class InServiceSpec(Strict):
    years: float = Field(0.0, ge=0, le=200, description="Years the droppers have served under this traffic")
    consumed_damage: dict[str, Annotated[float, Field(ge=0)]] | None = Field(
        None,
        max_length=5000,
        description="Miner damage already consumed by some droppers (id -> damage), e.g. from records",
    )
    reference_year: float | None = Field(
        None, ge=1800, le=2300, description="The calendar year now, to date when each dropper is due"
    )


EXAMPLE_ASSESSMENT: dict[str, Any] = {
    "line": {"preset": "en50318-2002"},
    "traffic": {
        "types": [
            {
                "name": "single unit",
                "train": {"speed_kmh": 300, "pantographs": [{"model": "en50318-2002", "position_m": 0}]},
                "trains_per_day": 80,
            },
            {
                "name": "double unit",
                "train": {
                    "speed_kmh": 280,
                    "pantographs": [
                        {"model": "en50318-2002", "position_m": 0},
                        {"model": "en50318-2002", "position_m": 200},
                    ],
                },
                "trains_per_day": 40,
            },
        ],
        "days_per_year": 365,
    },
    "fatigue": {"curve": "illustrative-dropper-load-k5", "mean_stress": {"method": "none"}},
    "options": {"droppers": "all", "time_step_s": 0.001, "ensemble": {"members": 32, "seed": 1}},
    "in_service": {"years": 1.5, "reference_year": 2026},
}

EXAMPLE_ONE_TRAIN: dict[str, Any] = {
    "line": {"preset": "en50318-2002"},
    "train": {"speed_kmh": 300, "pantographs": [{"model": "en50318-2002", "position_m": 0}]},
    "traffic": {"trains_per_day": 120, "days_per_year": 365},
    "fatigue": {"curve": "illustrative-dropper-load-k5", "mean_stress": {"method": "none"}},
    "options": {"droppers": "all", "time_step_s": 0.001},
}


class AssessmentRequest(Strict):
    """A dropper-fatigue assessment of one line under its traffic: one train (``train`` with
    ``traffic.trains_per_day``) or a mix of train types (``traffic.types``)."""

    model_config = ConfigDict(
        extra="forbid",
        allow_inf_nan=False,
        json_schema_extra={
            "examples": [EXAMPLE_ASSESSMENT],
            "oneOf": [  # one train, or a mix
                {
                    "allOf": [
                        present("train", "object"),
                        {"properties": {"traffic": {"allOf": [present("trains_per_day", "number"), absent("types")]}}},
                    ]
                },
                {
                    "allOf": [
                        absent("train"),
                        {"properties": {"traffic": {"allOf": [present("types", "array"), absent("trains_per_day")]}}},
                    ]
                },
            ],
        },
    )

    line: LineSpec = Field(default_factory=LineSpec, description="The catenary (default: the EN 50318 preset)")
    train: TrainSpec | None = Field(None, description="The one train (with traffic.trains_per_day)")
    traffic: TrafficSpec = Field(description="Trains a day: one train's count, or a mix of train types")
    fatigue: FatigueSpec = Field(
        default_factory=FatigueSpec, description="S-N curve, mean-stress correction, safety factors"
    )
    options: OptionsSpec = Field(
        default_factory=OptionsSpec, description="Ensemble, droppers, spans, filter and numerical options"
    )
    in_service: InServiceSpec | None = Field(None, description="For the remaining life")


# --- responses ------------------------------------------------------------------------------


class ErrorItem(BaseModel):
    loc: list[str | int] = Field(
        description="Where: ['body', field or list index, ...], ['query', name], ['path', name], ['header', name], "
        "or [] (not about one part of the request)"
    )
    msg: str = Field(description="What is wrong and why, for a person to read")
    type: str = Field(description="Machine-readable kind (e.g. value_error, limit_exceeded, not_found, queue_full)")


class ErrorResponse(BaseModel):
    """Every error (4xx and 5xx) of the API has this shape."""

    detail: list[ErrorItem] = Field(description="One or more errors")


JobStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]
Stage = Literal["members", "catenary", "droppers", "fatigue"]


class DropperLife(BaseModel):
    """A dropper's expected damage and life over the ensemble, with their confidence."""

    id: str = Field(description="'span-k': dropper k (1-based) of span `span`")
    span: int = Field(description="Span of the dropper (1-based, along the line)")
    position_m: float = Field(description="Position along the line from its first support [m]")
    edge: Literal["run-in", "run-out"] | None = Field(
        description="In a run-in or run-out span (its loads show the model's start or end, not the line)"
    )
    damage_per_year: float = Field(description="Expected damage per year: the traffic-weighted mean over the members")
    damage_per_year_se: float = Field(description="Standard error of the expected damage per year")
    damage_per_passage: float = Field(
        description="Expected damage per train passage (per year / passages a year; one type: its mean)"
    )
    damage_per_passage_se: float = Field(description="Standard error of the expected damage per passage")
    life_years: float | None = Field(description="Life from the expected damage [years]; null = no damage")
    life_years_ci95: tuple[float | None, float | None] = Field(
        description="95 % interval of the life: the life at the expected damage plus and minus t standard "
        "errors, t Student's 97.5 % quantile at the error's degrees of freedom (K - 1 - controls; "
        "Welch-Satterthwaite for a mix) [years]; null above where that interval of the damage reaches 0 "
        "(unbounded: too few members to bound the life); docs/lives.md"
    )
    life_years_p10: float | None = Field(
        description="Single passages' P10 [years]: the life if every passage were like the 10 % worst ones (in a "
        "mix, each type's 10th percentile of its members' lives, combined as rates: docs/lives.md); null = infinite"
    )
    life_years_p90: float | None = Field(
        description="Single passages' P90 [years]: the life if every passage were like the 10 % best ones (in a mix, "
        "each type's 90th percentile combined as rates); null = infinite"
    )
    life_passages: float | None = Field(description="Train passages to failure at the expected damage")
    prob_top5: float = Field(
        description="Probability of being among the five most critical (bootstrap of members: the share of "
        "resamples in which its expected damage ranks among the five largest of the eligible droppers that do "
        "damage; droppers tied at the fifth place share it)"
    )


class RemainingLifeOut(BaseModel):
    consumed_damage: float = Field(description="Miner damage consumed so far")
    remaining_life_years: float | None = Field(description="Years until D = 1 / safety_factor_life; null = never")
    due_year: float | None = Field(description="Calendar year it is due (with in_service.reference_year)")


class CriticalDropper(DropperLife):
    remaining: RemainingLifeOut | None = Field(
        None, description="With in_service: the consumed damage and the remaining life"
    )


class ContactForceStatistics(BaseModel):
    """The EN 50318 statistics of one pantograph's contact force over one analysis section, as
    both the assessments' (a mean over the members) and the simulations' summaries give them."""

    pantograph: int = Field(description="Pantograph index, 0 = the leading one")
    section_m: tuple[float, float] = Field(description="Analysis section along the line, start and end [m]")
    std_n: float = Field(description="Standard deviation of the filtered contact force [N]")
    stat_max_n: float = Field(description="Statistical maximum, mean + 3 std [N]")
    stat_min_n: float = Field(description="Statistical minimum, mean - 3 std [N]")
    max_n: float = Field(description="Actual maximum of the filtered contact force [N]")
    min_n: float = Field(description="Actual minimum of the filtered contact force [N]")
    contact_loss_pct: float = Field(description="Time without contact in the section [% of its passage]")
    uplift_passage_max_mm: float | None = Field(
        None,
        description="Largest contact-wire uplift at the section's supports while this pantograph passes them "
        "(within half a span of each) [mm], the per-pantograph uplift of multi-pantograph evaluations; "
        "uplift_max_mm is over the whole run, whoever caused it. Null: no support in the section",
    )


class ContactStatisticsOut(ContactForceStatistics):
    train_type: str = Field(description="Train type (its name in the traffic)")
    mean_n: float = Field(
        description="Mean contact force [N] (EN 50318, filtered as options.contact_force_filter says: the ideal "
        "20 Hz low-pass by default); this and every statistic here are means over the members"
    )
    uplift_max_mm: float = Field(description="Largest uplift of the contact wire at a support in the section [mm]")
    std_over_members: dict[str, float] = Field(description="Standard deviation of each statistic over the members")


class EnsembleOut(BaseModel):
    members: WholeInt = Field(description="Passages simulated per train type")
    seed: WholeInt = Field(description="Seed of the members' random draws (the same seed gives the same members)")
    ambient_sideways_mm: float = Field(description="RMS of the droppers' ambient sideways motion before the train [mm]")
    train_types: list[dict[str, Any]] = Field(
        description="Per type: trains a day, timetable speed, the members' speeds and static forces"
    )


class AssessmentSummary(BaseModel):
    critical_droppers: list[CriticalDropper] = Field(
        description="The five with the largest expected damage per year (run-in/out spans left out by default; "
        "droppers that do no damage, of infinite life, are never listed, so there may be fewer)"
    )
    replace_first: list[CriticalDropper] | None = Field(
        None,
        description="With in_service: the five due first, with their dates (droppers that are ever due: "
        "those that do damage, and any whose consumed damage already reaches D)",
    )
    contact_force: list[ContactStatisticsOut] = Field(
        description="EN 50318 contact-force statistics per train type and pantograph"
    )
    ensemble: EnsembleOut = Field(
        description="The ensemble of simulated passages: members, seed, the draws of each type"
    )
    edges: dict[str, int] = Field(description="Run-in and run-out spans used")
    analysis_section_m: list[float] | None = Field(
        None,
        description="[start, end] of the analysis section along the line [m]: the steady spans over which the "
        "contact-force statistics are evaluated (shaded in the contact-force plot)",
    )
    histories_from: dict[str, Any] | None = Field(
        None,
        description="The one passage whose histories the exports and plots show: the first train type's member 0 "
        "(train_type, member, speed_kmh); lives and statistics are over every member",
    )
    warnings: list[str] = Field(description="What to keep in mind reading these figures")
    curve: dict[str, Any] = Field(
        description="The S-N curve and conventions used (name, unit, Miner variant, mean stress)"
    )
    n_droppers: int = Field(description="Droppers assessed")


class JobStatusBase(BaseModel):
    """What every job's status says (assessments, studies and simulations add their stage names
    and their summary or result)."""

    id: str = Field(description="Job id (the same request gives the same id)")
    status: JobStatus = Field(description="queued, running, succeeded, failed or cancelled")
    stage: str | None = Field(None, description="Stage running now")
    progress: float = Field(0.0, description="Progress of the current stage, 0..1")
    created_at: float = Field(description="Submission time [s since 1970-01-01 UTC]")
    started_at: float | None = Field(None, description="Start of the current or last run [s since 1970-01-01 UTC]")
    finished_at: float | None = Field(None, description="End of the run [s since 1970-01-01 UTC]")
    timings_s: dict[str, float] = Field(default_factory=dict, description="Wall time of each stage [s]")
    error: str | None = Field(None, description="With status failed: why, in a sentence")
    links: dict[str, str] = Field(
        default_factory=dict, description="URLs of this job and, when it succeeded, of its results"
    )


class AssessmentStatus(JobStatusBase):
    stage: Stage | None = Field(None, description="Stage running now: members, catenary, droppers or fatigue")
    summary: AssessmentSummary | None = Field(
        None, description="With status succeeded: the critical droppers, contact statistics and ensemble"
    )


class JobPageBase(BaseModel):
    """A page of a job listing: the cursor of the next one and its link."""

    next_cursor: str | None = Field(description="Cursor of the next page; null on the last page")
    links: dict[str, str | None] = Field(description="next: the next page's URL (null on the last page)")


class AssessmentPage(JobPageBase):
    """A page of assessments, newest first (without their summaries: GET the job for it)."""

    items: list[AssessmentStatus] = Field(description="Jobs of this page, newest first")


class DropperRow(DropperLife):
    length_m: float = Field(description="Unstretched length of the dropper [m]")
    static_force_n: float = Field(description="Force in the dropper at rest [N]")
    critical_end: Literal["top", "bottom"] = Field(description="End fitting with the larger expected damage")
    damage_per_passage_by_type: dict[str, float] = Field(description="Expected damage per passage of each type")
    min_force_n: float = Field(description="Multibody model, either end, lowest over the members")
    max_force_n: float = Field(description="Multibody model, either end, highest over the members")
    fem_min_force_n: float = Field(
        description="Finite-element model (the dropper as a slack-able spring), lowest over the members [N]"
    )
    fem_max_force_n: float = Field(description="Finite-element model, highest over the members [N]")
    slack_time_s: float = Field(
        description="Mean time the FEM dropper spends slack in a passage (of the traffic: the types weighted by "
        "their passages)"
    )
    remaining: RemainingLifeOut | None = Field(
        None, description="With in_service: the consumed damage and the remaining life"
    )


class DropperDetail(BaseModel):
    id: str = Field(description="'span-k': dropper k (1-based) of span `span`")
    span: int = Field(description="Span of the dropper (1-based)")
    position_m: float = Field(description="Position along the line from its first support [m]")
    life: DropperRow = Field(description="The ensemble's figures of this dropper (as in the table)")
    member_damage_per_passage: dict[str, list[float]] = Field(
        description="Each member's damage per passage at the ensemble's critical end (life.critical_end), per "
        "train type"
    )
    passage: str = Field(description="Which member the histories below are (one passage, not the expectation)")
    time_s: list[float] = Field(description="Time of the multibody histories [s]")
    top_force_n: list[float] = Field(description="Axial force at the messenger-wire fitting [N]")
    bottom_force_n: list[float] = Field(description="Axial force at the contact-wire fitting [N]")
    top_moment_nm: list[float] = Field(description="Bending moment at the messenger-wire fitting [N m]")
    bottom_moment_nm: list[float] = Field(description="Bending moment at the contact-wire fitting [N m]")
    fem_time_s: list[float] = Field(description="Time of the finite-element dropper force [s]")
    fem_force_n: list[float] = Field(description="Dropper force of the finite-element model [N]")
    cycles: dict[str, list[float]] = Field(
        description="Rainflow cycles of this passage at its more damaged end (critical_end below, which may differ "
        "from the ensemble's life.critical_end): ranges, means, counts"
    )
    damage_per_passage: float = Field(description="This passage's damage at its more damaged end (critical_end)")
    critical_end: str = Field(description="top or bottom: the fitting with the larger damage in this passage")


# --- /v1/fatigue ----------------------------------------------------------------------------


class CyclesSpec(Strict):
    """Counted cycles: ``ranges``, ``counts`` and (if given) ``means`` are parallel arrays of one length."""

    ranges: list[Annotated[float, Field(ge=0, le=2 * MAX_FORCE_N)]] = Field(
        description="Cycle ranges (max - min), in the curve's unit; as many as counts (and means)"
    )
    means: list[Annotated[float, Field(ge=-MAX_FORCE_N, le=MAX_FORCE_N)]] | None = Field(
        None,
        description="Cycle means, in the curve's unit; as many as ranges. Null: every mean 0, so it is required "
        "with a mean-stress correction (422 otherwise: the correction would change nothing)",
    )
    counts: list[Annotated[float, Field(ge=0)]] = Field(
        description="Cycles of each range (0.5 for a half cycle); as many as ranges"
    )


class FatigueRequest(Strict):
    """Measured loads: a force history (and end moment) or pre-counted cycles, plus a curve.

    Exactly one of ``force_n`` and ``cycles`` (``oneOf`` in the schema)."""

    model_config = ConfigDict(
        json_schema_extra={
            # counted cycles carry no moment and need no counting (residue)
            "oneOf": [
                {"allOf": [present("force_n", "array"), absent("cycles")]},
                {
                    "allOf": [
                        present("cycles", "object"),
                        absent("force_n"),
                        absent("moment_nm"),
                        absent("residue"),
                        {"properties": {"fatigue": absent("section")}},
                    ]
                },
            ],
            # a moment is turned into bending stress: a stress-based curve whose section has bending
            "dependentSchemas": {
                "moment_nm": {
                    "anyOf": [
                        {"properties": {"moment_nm": {"type": "null"}}},
                        {
                            "required": ["fatigue"],
                            "properties": {
                                "fatigue": {
                                    "allOf": [
                                        stress_curve(),
                                        {
                                            "properties": {
                                                "section": {"properties": {"bending": {"not": {"const": "none"}}}}
                                            }
                                        },
                                    ]
                                }
                            },
                        },
                    ]
                }
            },
            # passages_per_train counts passages a year: only with traffic
            "if": {"required": ["passages_per_train"]},
            "then": present("traffic", "object"),
        }
    )

    force_n: list[Annotated[float, Field(ge=-MAX_FORCE_N, le=MAX_FORCE_N)]] | None = Field(
        None, min_length=1, description="Force history of one passage [N]"
    )
    moment_nm: list[Annotated[float, Field(ge=-MAX_MOMENT_NM, le=MAX_MOMENT_NM)]] | None = Field(
        None,
        description="End-fitting moment history [N m], as many samples as force_n; only with a stress-based curve "
        "and fatigue.section.bending 'stranded-wire' (422 otherwise: it would be ignored)",
    )
    cycles: CyclesSpec | None = Field(None, description="Cycles counted already (instead of force_n)")
    residue: Literal["repeat", "half", "drop"] = Field(
        "repeat", description="Residue of the rainflow count of force_n (not with cycles, which are counted already)"
    )
    fatigue: FatigueSpec = Field(
        default_factory=FatigueSpec, description="S-N curve, mean-stress correction, section, safety factors"
    )
    traffic: TrainTrafficSpec | None = Field(None, description="Trains a day, for the life in years")
    passages_per_train: WholeInt = Field(
        1, ge=1, le=16, description="Histories like this one per train (only with traffic, to count passages a year)"
    )


class FatigueResponse(BaseModel):
    curve: dict[str, Any] = Field(
        description="The S-N curve used: name, amplitude_unit, the median knee (knee_amplitude, knee_cycles), k1, "
        "k2 the slope below the knee in use (null: none, Miner original's no damage below the knee), the cut-off "
        "(cutoff_cycles, cutoff_amplitude; null: none), scatter_tn and failure_probability with the knee's cycles "
        "at that probability (knee_cycles_at_probability, what the damage uses), illustrative, provenance"
    )
    illustrative: bool = Field(description="True when the curve is illustrative, not for design decisions")
    miner: str = Field(description="Miner variant below the knee: original, elementary, haibach or custom")
    mean_stress: str = Field(description="Mean-stress correction applied")
    residue: str = Field(description="How the rainflow residue was treated")
    critical_fibre: Literal["force", "axial", "axial+bending", "axial-bending", "given"] = Field(
        description="Where the damage was taken: force (a load-based curve), axial (stress from the force), "
        "axial+bending / axial-bending (the more damaged fibre with the end moment), given (counted cycles)"
    )
    damage_per_passage: float = Field(description="Miner damage of the history or cycles (one passage)")
    passages_to_failure: float | None = Field(
        description="Passages to D = 1 / safety_factor_life; null = infinite life"
    )
    years_to_failure: float | None = Field(
        description="With traffic: years to failure; null = infinite life or no traffic"
    )
    infinite_life: bool = Field(description="True when no cycle does damage")
    cycles: dict[str, list[float]] = Field(
        description="The cycles counted (ranges, means, counts), in the curve's unit"
    )
    notes: list[str] = Field(description="Remarks on the result (conventions, what was assumed)")


# --- /v1/studies ----------------------------------------------------------------------------


class StudyTrainSpec(Strict):
    pantographs: list[PantographSpec] = Field(
        default_factory=lambda: [PantographSpec()], min_length=1, max_length=8, description="Raised pantographs"
    )


class WirePatch(Strict):
    """A variant's change to one wire of the study's line: only the fields given change, the rest
    is the study line's wire (its preset's, or as the study gives it); a ``type`` brings its
    catalogue m' and EI unless they are given too."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)

    type: WireTypeName | None = Field(None, description="A catalogue wire type (GET /v1/presets/wires)")
    tension_n: float | None = Field(None, gt=0, le=ml.MAX_TENSION_N, description="Wire tension [N]")
    mass_per_length_kg_m: float | None = Field(
        None, gt=0, le=ml.MAX_MASS_PER_LENGTH_KG_M, description="Mass per length [kg/m]"
    )
    bending_stiffness_nm2: float | None = Field(
        None, ge=0, le=ml.MAX_BENDING_STIFFNESS_NM2, description="Bending stiffness EI [N m^2]"
    )


class LineVariantSpec(LineSpec):
    """A study variant's line: the fields that differ from the study's line (no preset); a
    wire gives only what changes (:class:`WirePatch`)."""

    model_config = ConfigDict(json_schema_extra=None)

    preset: Literal["en50318-2002"] | None = Field(
        None, description="Not taken (422 if given): a variant starts from the study's line"
    )
    messenger: WirePatch | None = Field(None, description="What changes of the messenger")  # type: ignore[assignment]
    contact: WirePatch | None = Field(None, description="What changes of the contact wire")  # type: ignore[assignment]


class StudyVariant(Strict):
    name: Label = Field(
        min_length=1,
        max_length=60,
        description="Label of the variant in the results: distinct, and not 'base' (the study's own line)",
        json_schema_extra={"not": {"const": "base"}},
    )
    line: LineVariantSpec = Field(
        description="Fields overriding the study's line (no preset: 422), e.g. a CW tension alone "
        "({'contact': {'tension_n': 25000}}: a wire's and the steady arm's other fields stay the line's; a "
        "stitch_wire is given whole); a variant's spans replace the line's uniform layout fields and its "
        "uniform layout fields replace the line's spans. The droppers (their ids) must stay the line's; "
        "their positions may move (other span lengths: variant_positions_m)"
    )


EXAMPLE_STUDY: dict[str, Any] = {
    "line": {"preset": "en50318-2002"},
    "train": {"pantographs": [{"model": "en50318-2002"}]},
    "speeds_kmh": [200, 230, 260, 290, 320],
    "variants": [
        {
            "name": "CW 25 kN",
            "line": {"contact": {"tension_n": 25000}},
        }
    ],
    "traffic": {"trains_per_day": 120},
}


class StudyRequest(Strict):
    """Every dropper's life as a function of speed, for one line (and optional line variants)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, json_schema_extra={"examples": [EXAMPLE_STUDY]})

    line: LineSpec = Field(default_factory=LineSpec, description="The base line (default: the EN 50318 preset)")
    train: StudyTrainSpec = Field(
        default_factory=StudyTrainSpec, description="The train run at each speed (its pantographs)"
    )
    speeds_kmh: Annotated[list[Annotated[float, Field(ge=MIN_SPEED_KMH, le=500)]], AfterValidator(_distinct)] = Field(
        min_length=1, max_length=16, description="Train speeds to study [km/h], each once"
    )
    variants: list[StudyVariant] | None = Field(None, max_length=8, description="Line variants besides the base")
    traffic: TrainTrafficSpec = Field(description="Trains a day of the one train type")
    fatigue: FatigueSpec = Field(
        default_factory=FatigueSpec, description="S-N curve, mean-stress correction, safety factors"
    )
    options: OptionsSpec = Field(
        default_factory=OptionsSpec, description="Ensemble, droppers, spans, filter and numerical options"
    )


class StudyCase(BaseModel):
    variant: str = Field(description="The line: 'base' or a variant's name")
    speed_kmh: float = Field(description="Timetable speed of the case [km/h]")
    critical_dropper: str | None = Field(
        description="The eligible dropper with the largest expected damage per year (run-in/out spans left out "
        "by default; where none of them does damage, the most damaged edge dropper, and warnings say so); null "
        "when no dropper does damage"
    )
    min_life_years: float | None = Field(description="Its expected life [years]; null: infinite (no damage)")
    contact_force: list[ContactStatisticsOut] = Field(
        description="EN 50318 contact-force statistics per pantograph (means over the case's members)"
    )


class StudyResult(BaseModel):
    """Every case (line variant x speed) is an ensemble of passages like an assessment's; the
    tables have one row per case (the order of ``cases``) and one column per dropper (the order of
    ``dropper_ids``)."""

    cases: list[StudyCase] = Field(description="Variants outermost, then speeds in the request's order")
    dropper_ids: list[str] = Field(description="The droppers assessed, 'span-k'")
    positions_m: list[float] = Field(description="Their positions along the study's (base) line [m]")
    variant_positions_m: dict[str, list[float]] | None = Field(
        None, description="Each variant's dropper positions [m] ('base' included): a variant may move them"
    )
    edge: list[str | None] = Field(description="'run-in' / 'run-out' for droppers in the edge spans, else null")
    members: WholeInt = Field(description="Passages simulated per case (K)")
    life_years: list[list[float | None]] = Field(
        description="Expected life of each dropper in each case [years]; null: infinite"
    )
    life_years_p10: list[list[float | None]] = Field(description="P10 of the single passages' lives [years]")
    life_years_p90: list[list[float | None]] = Field(description="P90 of the single passages' lives [years]")
    damage_per_year: list[list[float]] = Field(description="Expected Miner damage per year")
    damage_per_year_se: list[list[float]] = Field(description="Its standard error (docs/lives.md)")
    damage_per_year_dof: list[list[float | None]] = Field(
        default_factory=list, description="The standard error's degrees of freedom (the interval's t)"
    )
    life_years_ci95: list[list[tuple[float | None, float | None]]] = Field(
        default_factory=list,
        description="95 % interval of each case's expected life [years], as an assessment's (null above: unbounded)",
    )
    prob_top5: list[list[float]] = Field(
        default_factory=list, description="Each case's bootstrap share of being among its five most critical"
    )
    change_from: list[dict[str, Any] | None] = Field(
        default_factory=list,
        description="The case each case's change is taken from ({variant, speed_kmh}): a variant's, the base line "
        "at the same speed; the base line's, its first speed (null for that one)",
    )
    damage_per_year_change: list[list[float] | None] = Field(
        default_factory=list,
        description="Each dropper's change of expected damage per year from change_from's case: the difference of "
        "the two cases' damage_per_year (null: the reference itself)",
    )
    damage_per_year_change_se: list[list[float] | None] = Field(
        default_factory=list,
        description="Its standard error, from the members' differences: every case of a study shares its members' "
        "random draws, so this is usually below the two cases' errors combined (much below for near cases; about "
        "equal 50 km/h apart: docs/lives.md)",
    )
    damage_per_year_change_dof: list[list[float] | None] = Field(
        default_factory=list, description="That error's degrees of freedom"
    )
    curve: dict[str, Any] | None = Field(None, description="The S-N curve: name, illustrative, amplitude_unit")
    warnings: list[str] = Field(default_factory=list, description="What to keep in mind reading these figures")
    executor: str | None = Field(None, description="Where the passages ran: 'local' (process pool) or 'dask'")
    include_edges_in_critical: bool = Field(
        False, description="Whether edge droppers are ranked (critical_dropper, and the plot's shortest life)"
    )


class StudyStatus(JobStatusBase):
    stage: Stage | None = Field(None, description="Stage running now")
    result: StudyResult | None = Field(None, description="Cases (variant, speed, critical dropper, lives)")
    links: dict[str, str] = Field(
        default_factory=dict, description="URLs of this job and, when it succeeded, of its plot"
    )


class StudyPage(JobPageBase):
    """A page of studies, newest first (without their results: GET the job for them)."""

    items: list[StudyStatus] = Field(description="Jobs of this page, newest first")


# --- /v1/simulations ------------------------------------------------------------------------

HistoryName = Literal["contact-force", "support-uplift", "dropper-force", "clamp-motion"]
"""The histories of a simulation: contact force and position of every pantograph, contact-wire
uplift at every support, force of every dropper, heights of every dropper's clamps."""

MAX_SECTIONS = 20


class SimulationOptions(Strict):
    time_step_s: float = Field(1.0e-3, ge=MIN_TIME_STEP_S, le=5e-3, description="Catenary time step [s]")
    element_length_m: float = Field(0.5, ge=0.05, le=5.0, description="Catenary element length [m]")
    sections_m: (
        list[
            Annotated[
                tuple[Annotated[StrictFloat, Field(ge=0)], Annotated[StrictFloat, Field(ge=0)]], Field(strict=False)
            ]
        ]
        | None
    ) = Field(
        None,  # JSON arrays for the pairs; their items stay strict numbers
        min_length=1,
        max_length=MAX_SECTIONS,
        description="Analysis sections of the EN 50318 statistics, [start, end] pairs along the line [m] "
        "(0 <= start < end <= the line's length); not with analysis_spans. Default: the middle two spans",
    )
    analysis_spans: tuple[WholeInt, WholeInt] | None = Field(
        None,
        strict=False,
        description="One analysis section given as its first and last span (1-based, inclusive: 1 <= first <= last "
        "<= the line's spans); not with sections_m",
    )
    histories: bool = Field(
        False,
        description="Store every history (support uplift, dropper forces, clamp motions) for the histories "
        "endpoints and arrays.npz; without, only the contact force is kept",
    )
    max_points: WholeInt = Field(
        2000, ge=10, le=200_000, description="Default decimation of the JSON histories: points per series"
    )
    contact_force_filter: ContactForceFilterSpec = Field(
        default_factory=ContactForceFilterSpec,
        description="Filter of the contact force before the statistics: the ideal 20 Hz low-pass (default, "
        "EN 50318:2002), a Butterworth (order, cut-off, zero-phase or causal) or none; docs/catenary.md",
    )
    pantograph_start: Literal["enter_at_run_from", "all_on_wire"] = Field(
        "enter_at_run_from",
        description="How the pantographs start: each coming onto the wire where the run starts, against the wire "
        "as it finds it (default, the model's convention since EN 50318:2002's validation), or all on the wire at "
        "t = 0, each at its own position (the leading one where the run starts, the others behind it on the "
        "modelled wire), in coupled static equilibrium, as codes starting from a static solution do; "
        "docs/catenary.md",
    )
    run_in_m: float | None = Field(
        None,
        ge=0,
        description="Start the run this far before the first analysis section [m] (default: at the line's first "
        "support); the whole train must start on the modelled wire (anchor spans included). EN 50318 leaves the "
        "run-in to the user as long as the analysis section is clear of the start's transient",
    )
    run_out_m: float | None = Field(
        None,
        ge=0,
        description="Keep every pantograph in contact until this far past the last analysis section [m] "
        "(default: the line's last support); must end on the modelled wire",
    )
    stepping_window: bool = Field(
        False,
        description="Step only the wire within 2 (c - v) T_b behind the last pantograph and ahead of the leading "
        "one (c the wires' wave speed, T_b the time of 11 spans of travel: 617 m at 300 km/h, 1004 m at 250 km/h "
        "on the reference line; models.dynamics.window_lengths_m), its edges absorbing, so that a long line costs "
        "a constant time per span. Validated for the contact force (statistics within 0.1 % on 40 and 60 spans "
        "at 250 and 300 km/h, at most 15 N at a single step) but not for every dropper's force; not with stitch "
        "wires, nor with a wire whose bending length sqrt(EI / T) exceeds 1 m. summary.conventions.stepping_window_m "
        "states the lengths used. docs/catenary.md, 'Stepping window'",
    )


EXAMPLE_SIMULATION: dict[str, Any] = {
    "line": {"preset": "en50318-2002"},
    "train": {"speed_kmh": 300, "pantographs": [{"model": "en50318-2002", "position_m": 0}]},
    "options": {"time_step_s": 0.001, "analysis_spans": [5, 6], "histories": True},
}

EXAMPLE_SIMULATION_TWO: dict[str, Any] = {
    "line": {"preset": "en50318-2002"},
    "train": {
        "speed_kmh": 280,
        "pantographs": [{"model": "en50318-2002", "position_m": 0}, {"model": "en50318-2002", "position_m": 200}],
    },
    "options": {"sections_m": [[240, 360], [300, 420]]},
}


EXAMPLE_SIMULATION_CONVENTIONS: dict[str, Any] = {
    "line": {
        "preset": "en50318-2002",
        "contact": {"type": "AC-120", "tension_n": 20000},
        "messenger": {"type": "BzII-120", "tension_n": 16000},
    },
    "train": {
        "speed_kmh": 300,
        "pantographs": [{"model": "en50318-2002", "position_m": 0}, {"model": "en50318-2002", "position_m": 60}],
    },
    "options": {
        "analysis_spans": [5, 6],
        "contact_force_filter": {"kind": "butterworth", "order": 4, "cutoff_hz": 20, "phase": "zero"},
        "pantograph_start": "all_on_wire",
        "run_in_m": 240,
        "run_out_m": 60,
    },
}


class SimulationRequest(Strict):
    """The catenary-pantograph simulation alone: one train along one line, its EN 50318
    contact-force statistics and, on request, its histories."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, json_schema_extra={"examples": [EXAMPLE_SIMULATION]})

    line: LineSpec = Field(default_factory=LineSpec, description="The catenary (default: the EN 50318 preset)")
    train: SimulationTrainSpec = Field(description="The train: its speed and raised pantographs")
    options: SimulationOptions = Field(
        default_factory=SimulationOptions, description="Settings, sections, filter, start and histories to keep"
    )


class SectionStatisticsOut(ContactForceStatistics):
    mean_n: float = Field(
        description="Mean of the contact force, filtered as options.contact_force_filter says (default the 20 Hz "
        "ideal low-pass of EN 50318:2002) [N]"
    )
    uplift_max_mm: float | None = Field(
        description="Largest contact-wire uplift at a support in the section [mm]; null: no support in it"
    )


class SimulationSummary(BaseModel):
    statistics: list[SectionStatisticsOut] = Field(description="EN 50318 statistics per pantograph and section")
    sections_m: list[tuple[float, float]] = Field(description="The analysis sections [m]")
    speed_kmh: float = Field(description="Train speed [km/h]")
    pantograph_positions_m: list[float] = Field(description="Each pantograph's distance behind the leading one [m]")
    time_step_s: float = Field(description="Time step [s]")
    element_length_m: float = Field(description="Element length [m]")
    n_steps: int = Field(description="Time steps simulated (samples of every history)")
    simulated_s: float = Field(description="Simulated time [s]")
    n_supports: int = Field(description="Supports of the line (columns of support-uplift)")
    n_droppers: int = Field(description="Droppers of the line (columns of dropper-force)")
    histories: list[HistoryName] = Field(description="The histories stored (GET histories, arrays.npz)")
    wall_s: dict[str, float] = Field(description="Wall time of the simulation's stages (build, static, dynamics) [s]")
    executor: Literal["local", "dask"] = Field(description="Where the simulation ran: the job's worker or Dask")
    warnings: list[str] = Field(description="What to keep in mind reading these figures")
    conventions: dict[str, Any] | None = Field(
        None,
        description="The conventions of the run: contact_force_filter (kind, cutoff_hz, order, phase; null where "
        "the kind does not use it), "
        "pantograph_start, run_from_m and run_to_m (where the leading pantograph starts and every one leaves "
        "the wire [m]), stepping_window_m ([behind, ahead] of the stepped wire [m], or null: the whole line)",
    )


class SimulationStatus(JobStatusBase):
    stage: Literal["catenary", "storing"] | None = Field(
        None, description="Stage running now: catenary (the run and its statistics) or storing"
    )
    summary: SimulationSummary | None = Field(
        None, description="With status succeeded: the EN 50318 statistics per pantograph and section"
    )


class SimulationPage(JobPageBase):
    """A page of simulations, newest first (without their summaries: GET the job for it)."""

    items: list[SimulationStatus] = Field(description="Jobs of this page, newest first")


class SupportOut(BaseModel):
    name: str = Field(description="Column suffix of the support: support_k, k from 0 at the line's start")
    x_m: float = Field(description="Position along the line [m]")


class DropperOut(BaseModel):
    id: str = Field(description="'span-k': dropper k (1-based) of span `span`; the column suffix")
    span: int = Field(description="Span of the dropper (1-based)")
    x_m: float = Field(description="Position along the line [m]")


class SimulationHistories(BaseModel):
    """Histories as columns: the CSV's columns (units in their names), decimated."""

    step: int = Field(
        description="Every step-th stored sample is given (1: full resolution). What lies between is not: at the "
        "default 2000 points on the reference run a dropper's peak force reads up to 16 N low, at 500 points the "
        "contact force's 282 N peak 262 N; ask envelope=true for each bucket's extremes, or the CSV / NPZ"
    )
    time_s: list[float] = Field(description="Time [s] of each point (the start of its bucket of step samples)")
    histories: dict[str, dict[str, list[float | None]]] = Field(
        description="Per history name, its columns (name with unit -> values at time_s); a contact force is null "
        "while its pantograph is off the wire"
    )
    envelopes: dict[str, dict[str, dict[str, list[float | None]]]] | None = Field(
        None,
        description="With envelope=true: per history name and column, the least and greatest value ('min', "
        "'max') over each point's bucket of step samples (no peak lost); null where the whole bucket is",
    )
    supports: list[SupportOut] = Field(description="The supports (columns of support-uplift)")
    droppers: list[DropperOut] = Field(description="The droppers (columns of dropper-force and clamp-motion)")


# --- /health, /ready -------------------------------------------------------------------------


class HealthOut(BaseModel):
    """Liveness: the process answers, with its queue."""

    status: Literal["ok"] = Field(description="Always ok when the process answers")
    version: str = Field(description="The service's version")
    workers: int = Field(description="Job worker processes of this server")
    queued: int = Field(description="Jobs waiting for a worker")
    running: int = Field(description="Jobs running now")


class ReadyCheck(BaseModel):
    ok: bool = Field(description="Whether this part can do its work")
    reason: str | None = Field(None, description="Why not, when ok is false")
    workers: int | None = Field(None, description="The pool's workers, or the Dask workers connected")
    address: str | None = Field(None, description="The Dask scheduler's address")


class ReadyOut(BaseModel):
    """Readiness: each part a job needs, and whether it can do its work (200 ready, 503 not)."""

    status: Literal["ready", "not ready"] = Field(description="ready when every check is ok")
    store: ReadyCheck = Field(description="The job store: read and written")
    pool: ReadyCheck = Field(description="The job runner and its worker pool")
    dask: ReadyCheck | None = Field(None, description="With DROPPERLIFE_DASK_SCHEDULER: the scheduler and its workers")
