"""Miner damage per passage, life in passages and years, and the high-level entry points.

Palmgren-Miner linear damage: ``D = sum_i n_i / N(Sa_eq,i)`` with ``Sa_eq`` the mean-stress
corrected amplitude (:mod:`fatigue.mean_stress`) and ``N`` the S-N curve (:mod:`fatigue.sn`).

A **passage** is one load history exactly as given to :func:`assess_history` (or one set of
cycles given to :func:`assess_cycles`). ``Traffic.pantographs_per_train`` says how many such
histories one train produces: 1 when the history already covers a whole (multi-pantograph)
train, 2 for a double-headed unit when the history is that of a single pantograph. So::

    passages_per_year  = trains_per_day * pantographs_per_train * days_per_year
    passages_to_failure = 1 / (D_passage * safety_factor_life)
    years_to_failure    = passages_to_failure / passages_per_year

``safety_factor_load`` multiplies the load/stress history (ranges and means) before the mean-stress
correction and the damage; ``safety_factor_life`` divides the life. ``damage_per_passage``
includes the load factor, not the life factor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validation import InfFloat, as_float_1d, check_at_least, check_positive
from .counting import Cycles, CycleSource, Residue, check_magnitude, count_cycles
from .mean_stress import MeanStressCorrection, MeanStressMethod
from .presets import preset_curve
from .section import Section
from .sn import AmplitudeUnit, MinerVariant, SNCurve

__all__ = [
    "FatigueAssessment",
    "Fibre",
    "Traffic",
    "assess_cycles",
    "assess_history",
    "damage_per_cycle",
    "miner_damage",
]

#: Where the damage was evaluated: ``"force"`` (load-based curve), ``"axial"`` (stress curve, no
#: moment), the two outer fibres ``"axial+bending"``/``"axial-bending"``, or ``"given"`` cycles.
Fibre = Literal["force", "axial", "axial+bending", "axial-bending", "given"]


MAX_TRAINS_PER_DAY = 86_400.0
"""One train a second around the clock: no track carries more (the densest metros run one every
90 s); beyond it the figure is not trains a day (units or a typo)."""


@dataclass(frozen=True)
class Traffic:
    """Traffic that converts passages into years (see the module docstring for "passage")."""

    trains_per_day: float
    pantographs_per_train: int = 1
    days_per_year: float = 365.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "trains_per_day", check_positive("trains_per_day", self.trains_per_day))
        if self.trains_per_day > MAX_TRAINS_PER_DAY:
            raise ValueError(
                f"trains_per_day: must be <= {MAX_TRAINS_PER_DAY:g} (one train a second), got {self.trains_per_day!r}"
            )
        p = self.pantographs_per_train
        if isinstance(p, bool) or not isinstance(p, int | np.integer) or p < 1:
            raise ValueError(f"pantographs_per_train: must be an integer >= 1, got {p!r}")
        object.__setattr__(self, "pantographs_per_train", int(p))
        days = check_positive("days_per_year", self.days_per_year)
        if days > 366.0:
            raise ValueError(f"days_per_year: must be in (0, 366], got {days!r}")
        object.__setattr__(self, "days_per_year", days)
        n = self.passages_per_year
        if not (math.isfinite(n) and n > 0.0):
            raise ValueError(
                f"trains_per_day: {self.trains_per_day!r} trains a day x {self.pantographs_per_train} "
                f"histories a train x {days!r} days a year gives {n!r} passages a year, which is not a "
                "positive finite number (the product under- or overflows a float)"
            )

    @property
    def passages_per_year(self) -> float:
        """trains/day x passages (histories) per train x days/year (a positive finite float)."""
        return self.trains_per_day * self.pantographs_per_train * self.days_per_year


def _mean_stress(value: MeanStressCorrection | MeanStressMethod | None) -> MeanStressCorrection:
    if value is None:
        return MeanStressCorrection()
    if isinstance(value, MeanStressCorrection):
        return value
    if isinstance(value, str):
        return MeanStressCorrection(method=value)
    raise ValueError(f"mean_stress: expected a MeanStressCorrection or a method name, got {value!r}")


def _traffic(value: Traffic | None) -> Traffic | None:
    if value is not None and not isinstance(value, Traffic):
        raise ValueError(f"traffic: expected a Traffic or None, got {value!r}")
    return value


def _curve(value: SNCurve | str) -> SNCurve:
    if isinstance(value, SNCurve):
        return value
    if isinstance(value, str):
        return preset_curve(value)
    raise ValueError(f"curve: expected an SNCurve or a preset name, got {value!r}")


class _BeyondFloatRange(ValueError):
    """A load or damage beyond the float range: the one error a load factor is blamed for alone."""


def _overflow(field: str, what: str, curve: SNCurve, sf_load: float) -> ValueError:
    """The error for a load whose damage leaves the float range, in words a user can act on."""
    factor = f" times safety_factor_load {sf_load:g}" if sf_load != 1.0 else ""
    return _BeyondFloatRange(
        f"{field}: {what}{factor} overflows a float against the knee amplitude {curve.knee_amplitude:g} "
        f"{curve.amplitude_unit} of curve {curve.name!r}: check the units of the loads and of the curve"
    )


def _damage(cycles: Cycles, curve: SNCurve, ms: MeanStressCorrection, sf: float, field: str) -> NDArray[np.float64]:
    """Damage of each cycle, or ``ValueError`` naming ``field`` where it leaves the float range."""
    out = np.zeros(len(cycles))
    used = cycles.counts > 0.0
    if not used.any():
        return out
    with np.errstate(over="ignore", invalid="ignore"):
        sa = cycles.amplitudes[used] * sf
        sm = cycles.means[used] * sf
    if not (np.isfinite(sa).all() and np.isfinite(sm).all()):
        raise _overflow(field, "a cycle's amplitude or mean", curve, sf)
    with np.errstate(over="ignore", invalid="ignore"):
        sa_eq = ms.equivalent_amplitude(sa, sm)
    if not np.isfinite(sa_eq).all():
        raise _overflow(field, f"the {ms.method} equivalent amplitude of a cycle", curve, sf)
    with np.errstate(over="ignore"):
        d = cycles.counts[used] * curve.damage_per_cycle(sa_eq)
    if not np.isfinite(d).all():
        i = int(np.flatnonzero(~np.isfinite(d))[0])
        raise _overflow(field, f"the damage of a cycle of amplitude {sa[i] / sf:g} {curve.amplitude_unit}", curve, sf)
    # cycles the curve damages (at or above its cut-off amplitude: the knee for Miner original, 0
    # for a sloped curve without a cut-off) whose damage is below the smallest float while no
    # cycle's is above it: the passage's life would overflow, as in _life (one such cycle beside
    # damaging ones adds nothing a float can hold: Miner's sum is additive, and the passage's
    # damage and life are those of the others)
    damaging = (sa_eq > 0.0) & (sa_eq >= curve.cutoff_amplitude)
    lost = damaging & (d == 0.0)
    if lost.any() and not (d > 0.0).any():
        i = int(np.flatnonzero(lost)[0])
        raise _BeyondFloatRange(
            f"{field}: the damage of a cycle of amplitude {sa[i] / sf:g} {curve.amplitude_unit} is below the "
            f"smallest float against the knee amplitude {curve.knee_amplitude:g} {curve.amplitude_unit} of curve "
            f"{curve.name!r}, so its life overflows a float: check the units of the loads and of the curve"
        )
    out[used] = d
    return out


def damage_per_cycle(
    cycles: Cycles,
    curve: SNCurve,
    mean_stress: MeanStressCorrection | None = None,
    *,
    safety_factor_load: float = 1.0,
    field: str = "ranges",
) -> NDArray[np.float64]:
    """Miner damage of each counted cycle: ``n_i / N(Sa_eq,i)`` (cycles in the curve's unit).

    A cycle with count 0 does exactly no damage (its amplitude is not evaluated). A damage, or a
    factored load, beyond the float range raises ``ValueError`` naming ``field`` (the input the
    cycles come from), or ``safety_factor_load`` when the unfactored loads stay in range, instead
    of returning ``inf`` or NaN. Any other error the factored loads alone cause (a mean at or past
    the ultimate) keeps its own field and says that the factor takes the loads there.
    """
    sf = check_at_least("safety_factor_load", safety_factor_load, 1.0)
    ms = _mean_stress(mean_stress)
    try:
        return _damage(cycles, curve, ms, sf, field)
    except ValueError as exc:
        if sf == 1.0:
            raise
        _damage(cycles, curve, ms, 1.0, field)  # raises if the loads themselves are out of range
        if isinstance(exc, _BeyondFloatRange):
            raise ValueError(
                f"safety_factor_load: {sf:g} times the loads takes the damage of a cycle beyond the range of a "
                "float (the unfactored loads are within it): use a realistic factor"
            ) from None
        raise ValueError(f"{exc}, with the loads times safety_factor_load {sf:g} (unfactored they are not)") from None


def miner_damage(
    cycles: Cycles,
    curve: SNCurve,
    mean_stress: MeanStressCorrection | None = None,
    *,
    safety_factor_load: float = 1.0,
    field: str = "ranges",
) -> float:
    """Palmgren-Miner damage sum of the cycles (additive: blocks can be summed); a sum beyond the
    float range raises ``ValueError`` naming ``field``."""
    d = damage_per_cycle(cycles, curve, mean_stress, safety_factor_load=safety_factor_load, field=field)
    with np.errstate(over="ignore"):
        total = float(d.sum())
    if not math.isfinite(total):
        raise _overflow(field, "the damage sum of the cycles", curve, safety_factor_load)
    return total


@dataclass(frozen=True, eq=False)
class FatigueAssessment:
    """Result of a fatigue assessment; plain floats and arrays, dumpable with pydantic.

    ``cycles`` are those of the critical fibre as counted, in the curve's unit, before the load
    safety factor. ``passages_to_failure`` and ``years_to_failure`` are ``inf`` when the passage
    does no damage; ``infinite_life`` says so explicitly, because pydantic's JSON dump writes
    ``inf`` as ``null``, like the ``years_to_failure`` of an assessment without traffic. Read back
    (``pydantic.TypeAdapter(FatigueAssessment).validate_json``), a ``null`` life is ``inf`` again,
    and ``years_to_failure`` is None only without traffic.
    """

    curve: SNCurve
    curve_name: str
    illustrative: bool
    miner: MinerVariant
    amplitude_unit: AmplitudeUnit
    mean_stress: MeanStressCorrection
    residue: CycleSource
    critical_fibre: Fibre
    damage_by_fibre: dict[str, float]
    cycles: Cycles
    damage_per_passage: float
    passages_to_failure: InfFloat
    infinite_life: bool
    years_to_failure: float | None
    traffic: Traffic | None
    safety_factor_load: float
    safety_factor_life: float
    notes: tuple[str, ...]

    def __post_init__(self) -> None:
        if self.years_to_failure is None and self.traffic is not None:  # read back from JSON's null
            object.__setattr__(self, "years_to_failure", math.inf)


def _life(d: float, sf_life: float, traffic: Traffic | None, field: str) -> tuple[float, float | None]:
    """Passages and years to failure; ``inf`` only for no damage. A life beyond the float range
    raises ``ValueError`` (naming ``field``, or ``trains_per_day`` for the years)."""
    if d == 0.0:
        return math.inf, None if traffic is None else math.inf
    passages = 1.0 / d / sf_life
    if not math.isfinite(passages):
        raise ValueError(
            f"{field}: the damage per passage {d:g} is so small that its life in passages overflows a float "
            "(loads far below the curve's knee amplitude: check the units of the loads and of the curve)"
        )
    if traffic is None:
        return passages, None
    years = passages / traffic.passages_per_year
    if not math.isfinite(years):
        raise ValueError(
            f"trains_per_day: {passages:g} passages to failure at {traffic.passages_per_year:g} passages a year "
            "is a life in years beyond the range of a float"
        )
    return passages, years


def _assess(
    fibre_cycles: dict[Fibre, Cycles],
    curve: SNCurve,
    ms: MeanStressCorrection,
    sf_load: float,
    sf_life: float,
    traffic: Traffic | None,
    field: str,
) -> FatigueAssessment:
    damage: dict[str, float] = {}
    for fibre, cyc in fibre_cycles.items():
        damage[fibre] = miner_damage(cyc, curve, ms, safety_factor_load=sf_load, field=field)
    critical: Fibre = max(fibre_cycles, key=lambda f: damage[f])  # first one on a tie
    cycles = fibre_cycles[critical]
    d = damage[critical]
    passages, years = _life(d, sf_life, traffic, field)

    notes: list[str] = []
    if curve.illustrative:
        notes.append(
            f"S-N curve {curve.name!r} is ILLUSTRATIVE, not measured (no public dropper S-N "
            "curve exists): the life is an order of magnitude, not a design value."
        )
    if curve.miner == "original":
        used = cycles.counts > 0.0  # the damage above was finite on these, so is their amplitude
        sa_eq = ms.equivalent_amplitude(cycles.amplitudes[used] * sf_load, cycles.means[used] * sf_load)
        below = sa_eq < curve.knee_amplitude
        if ms.method in ("swt", "walker"):  # those with a maximum <= 0 have a note of their own
            below &= (cycles.means[used] + cycles.ranges[used] / 2.0) > 0.0
        if below.any():
            notes.append(
                f"Miner original: {float(cycles.counts[used][below].sum()):g} cycle(s) below the knee amplitude "
                "do no damage."
            )
    if ms.method in ("swt", "walker"):
        with np.errstate(over="ignore", invalid="ignore"):
            slack = (cycles.means + cycles.ranges / 2.0) <= 0.0
        if slack.any():
            notes.append(
                f"{ms.method}: {float(cycles.counts[slack].sum()):g} cycle(s) with a maximum <= 0 do no damage."
            )
    if d == 0.0:
        notes.append("No damage per passage: the life is infinite.")
    return FatigueAssessment(
        curve=curve,
        curve_name=curve.name,
        illustrative=curve.illustrative,
        miner=curve.miner,
        amplitude_unit=curve.amplitude_unit,
        mean_stress=ms,
        residue=cycles.residue,
        critical_fibre=critical,
        damage_by_fibre=damage,
        cycles=cycles,
        damage_per_passage=d,
        passages_to_failure=passages,
        infinite_life=d == 0.0,
        years_to_failure=years,
        traffic=traffic,
        safety_factor_load=sf_load,
        safety_factor_life=sf_life,
        notes=tuple(notes),
    )


def assess_history(
    force_n: ArrayLike,
    moment_nm: ArrayLike | None = None,
    *,
    curve: SNCurve | str,
    section: Section | None = None,
    mean_stress: MeanStressCorrection | MeanStressMethod | None = None,
    residue: Residue = "repeat",
    safety_factor_load: float = 1.0,
    safety_factor_life: float = 1.0,
    traffic: Traffic | None = None,
) -> FatigueAssessment:
    """Fatigue of one dropper from the force history of one passage (and the end moment).

    * Load-based curve (``amplitude_unit="N"``): the force history is counted directly;
      ``section`` and ``moment_nm`` must be None.
    * Stress-based curve (``"MPa"``): ``section`` is required; the force (and, if given, the
      moment, same length) are turned into local stress at the end fitting; with a moment both
      outer fibres are assessed and the more damaged one is reported. A moment needs a section
      with a bending factor (``bending_pa_per_nm > 0``).

    An input that would be ignored (a section or a moment with a load-based curve, a moment with
    a section without bending) raises ``ValueError`` naming it, like an invalid one.

    ``residue="repeat"`` (default) treats the history as one of many identical passages; use
    ``"half"`` for a single event. ``curve`` may be a preset name; ``mean_stress`` a method name.
    """
    c = _curve(curve)
    ms = _mean_stress(mean_stress)
    sf_load = check_at_least("safety_factor_load", safety_factor_load, 1.0)
    sf_life = check_at_least("safety_factor_life", safety_factor_life, 1.0)
    traffic = _traffic(traffic)
    force = as_float_1d("force_n", force_n)
    histories: dict[Fibre, NDArray[np.float64]]
    if c.amplitude_unit == "N":
        if section is not None:
            raise ValueError(
                f"section: curve {c.name!r} is load-based (amplitude_unit='N'); pass "
                "section=None or use a stress-based curve"
            )
        if moment_nm is not None:
            raise ValueError(
                f"moment_nm: curve {c.name!r} is load-based; a moment needs a stress-based curve and a section"
            )
        histories = {"force": force}
    else:
        if section is None:
            raise ValueError(f"section: required with the stress-based curve {c.name!r} (e.g. Section.stranded_wire())")
        if not isinstance(section, Section):
            raise ValueError(f"section: expected a Section, got {section!r}")
        if moment_nm is not None and section.bending_pa_per_nm == 0.0:
            raise ValueError(
                "moment_nm: the section has no bending factor (bending_pa_per_nm = 0), so the moment would be "
                "ignored; pass moment_nm=None or a section that carries bending (e.g. Section.stranded_wire())"
            )
        with np.errstate(over="ignore", invalid="ignore"):
            stresses = section.fibre_stresses_mpa(force, moment_nm)
            for field, part in (
                ("force_n", section.axial_stress_mpa(force)),
                ("moment_nm", None if moment_nm is None else section.bending_stress_mpa(np.asarray(moment_nm))),
                ("force_n", np.concatenate(list(stresses.values()))),
            ):
                if part is not None and not np.isfinite(part).all():
                    raise ValueError(
                        f"{field}: the stress at the fitting overflows a float (section {section.description or ''}"
                        f" of area {section.area_m2:g} m^2): check the units of the loads and of the section"
                    )
        histories = (
            {"axial": stresses["axial"]}
            if moment_nm is None
            else {
                "axial+bending": stresses["axial+bending"],
                "axial-bending": stresses["axial-bending"],
            }
        )
    for h in histories.values():  # a range or mean of two finite loads can still overflow
        check_magnitude("force_n", float(np.abs(h).max()))
    fibre_cycles = {f: count_cycles(h, residue) for f, h in histories.items()}
    return _assess(fibre_cycles, c, ms, sf_load, sf_life, traffic, "force_n")


def assess_cycles(
    ranges: ArrayLike,
    means: ArrayLike | None,
    counts: ArrayLike,
    *,
    curve: SNCurve | str,
    mean_stress: MeanStressCorrection | MeanStressMethod | None = None,
    safety_factor_load: float = 1.0,
    safety_factor_life: float = 1.0,
    traffic: Traffic | None = None,
) -> FatigueAssessment:
    """Fatigue from pre-counted cycles of one passage: ranges (not amplitudes), means and counts,
    in the curve's unit (MPa or N). ``means=None`` means zero means, so it is refused with a
    mean-stress correction (which would then change nothing)."""
    c = _curve(curve)
    ms = _mean_stress(mean_stress)
    if means is None and ms.method != "none":
        raise ValueError(
            f"means: required with the {ms.method!r} mean-stress correction: without them every cycle is read as "
            "fully reversed (mean 0) and the correction changes nothing"
        )
    sf_load = check_at_least("safety_factor_load", safety_factor_load, 1.0)
    sf_life = check_at_least("safety_factor_life", safety_factor_life, 1.0)
    traffic = _traffic(traffic)
    r = as_float_1d("ranges", ranges, allow_empty=True)
    m = np.zeros_like(r) if means is None else as_float_1d("means", means, allow_empty=True)
    n = as_float_1d("counts", counts, allow_empty=True)
    cycles = Cycles(r, m, n, "user")
    return _assess({"given": cycles}, c, ms, sf_load, sf_life, traffic, "ranges")
