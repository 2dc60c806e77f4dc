"""Every validation rule raises ValueError whose message starts with the offending field."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from fatigue import (
    Cycles,
    MeanStressCorrection,
    RainflowCounter,
    Section,
    SNCurve,
    Traffic,
    assess_cycles,
    assess_history,
    count_cycles,
    preset_curve,
)

OK_CURVE: dict[str, Any] = {"name": "c", "knee_amplitude": 60.0, "knee_cycles": 2e6, "k1": 5.0}
LOAD = SNCurve("load", 100.0, 2e6, 5.0, amplitude_unit="N")
STRESS = SNCurve("stress", 60.0, 2e6, 5.0, amplitude_unit="MPa")
F = np.array([80.0, 120.0, 60.0, 100.0])


def _curve(**kw: Any) -> Callable[[], object]:
    return lambda: SNCurve(**{**OK_CURVE, **kw})


CASES: list[tuple[str, Callable[[], object]]] = [
    # S-N curve
    ("name", _curve(name="")),
    ("knee_amplitude", _curve(knee_amplitude=0.0)),
    ("knee_amplitude", _curve(knee_amplitude=-60.0)),
    ("knee_amplitude", _curve(knee_amplitude=float("nan"))),
    ("knee_cycles", _curve(knee_cycles=0.0)),
    ("knee_cycles", _curve(knee_cycles=float("inf"))),
    ("k1", _curve(k1=0.5)),
    ("k1", _curve(k1="5")),
    ("miner", _curve(miner="palmgren")),
    ("k2", _curve(miner="custom")),
    ("k2", _curve(miner="custom", k2=0.9)),
    ("k2", _curve(miner="haibach", k2=9.0)),
    ("amplitude_unit", _curve(amplitude_unit="kN")),
    ("scatter_tn", _curve(scatter_tn=0.9)),
    ("failure_probability", _curve(failure_probability=0.0)),
    ("failure_probability", _curve(failure_probability=1.0)),
    ("failure_probability", _curve(failure_probability=1.5)),
    ("illustrative", _curve(illustrative="yes")),
    ("curve", lambda: preset_curve("dropper-real")),
    ("curve", lambda: assess_history(F, curve=42)),  # type: ignore[arg-type]
    # mean stress
    ("method", lambda: MeanStressCorrection("morrow")),  # type: ignore[arg-type]
    ("ultimate", lambda: MeanStressCorrection("goodman")),
    ("ultimate", lambda: MeanStressCorrection("gerber", ultimate=-500.0)),
    ("ultimate", lambda: MeanStressCorrection("swt", ultimate=500.0)),
    ("walker_gamma", lambda: MeanStressCorrection("walker")),
    ("walker_gamma", lambda: MeanStressCorrection("walker", walker_gamma=1.5)),
    ("walker_gamma", lambda: MeanStressCorrection("walker", walker_gamma=0.0)),
    ("walker_gamma", lambda: MeanStressCorrection("none", walker_gamma=0.5)),
    (
        "ultimate",
        lambda: assess_history(F, curve=LOAD, mean_stress=MeanStressCorrection("goodman", ultimate=90.0)),
    ),  # a cycle mean >= Su
    ("mean_stress", lambda: assess_history(F, curve=LOAD, mean_stress=3)),  # type: ignore[arg-type]
    # traffic
    ("trains_per_day", lambda: Traffic(0)),
    ("trains_per_day", lambda: Traffic(-5)),
    ("trains_per_day", lambda: Traffic(float("nan"))),
    ("pantographs_per_train", lambda: Traffic(10, 0)),
    ("pantographs_per_train", lambda: Traffic(10, 1.5)),  # type: ignore[arg-type]
    ("pantographs_per_train", lambda: Traffic(10, True)),
    ("days_per_year", lambda: Traffic(10, 1, 0)),
    ("days_per_year", lambda: Traffic(10, 1, 400)),
    ("traffic", lambda: assess_history(F, curve=LOAD, traffic=100)),  # type: ignore[arg-type]
    # section
    ("area_m2", lambda: Section(area_m2=0.0)),
    ("stress_concentration", lambda: Section(area_m2=1e-5, stress_concentration=0.9)),
    ("bending_pa_per_nm", lambda: Section(area_m2=1e-5, bending_pa_per_nm=-1.0)),
    ("diameter_m", lambda: Section.solid_round(0.0)),
    ("ei_eff_nm2", lambda: Section.stranded_wire(ei_eff_nm2=0.0)),
    ("wire_diameter_m", lambda: Section.stranded_wire(wire_diameter_m=-1e-3)),
    ("wire_modulus_pa", lambda: Section.stranded_wire(wire_modulus_pa=0.0)),
    # histories
    ("force_n", lambda: assess_history([80.0, float("nan"), 90.0], curve=LOAD)),
    ("force_n", lambda: assess_history([80.0, float("inf")], curve=LOAD)),
    ("force_n", lambda: assess_history([], curve=LOAD)),
    ("force_n", lambda: assess_history(np.ones((3, 2)), curve=LOAD)),
    ("force_n", lambda: assess_history(["a", "b"], curve=LOAD)),
    ("moment_nm", lambda: assess_history(F, [0.0, 1.0], curve=STRESS, section=Section(1e-5))),
    (
        "moment_nm",
        lambda: assess_history(F, [0.0, np.nan, 0.0, 0.0], curve=STRESS, section=Section(1e-5)),
    ),
    ("moment_nm", lambda: assess_history(F, np.zeros(4), curve=LOAD)),
    ("section", lambda: assess_history(F, curve=LOAD, section=Section(1e-5))),
    ("section", lambda: assess_history(F, curve=STRESS)),
    ("residue", lambda: count_cycles(F, "open")),  # type: ignore[arg-type]
    ("residue", lambda: assess_history(F, curve=LOAD, residue="close")),  # type: ignore[arg-type]
    ("residue", lambda: RainflowCounter().cycles("x")),  # type: ignore[arg-type]
    ("history", lambda: count_cycles([1.0, np.nan])),
    ("chunk", lambda: RainflowCounter().feed([1.0, np.nan])),
    # safety factors
    ("safety_factor_load", lambda: assess_history(F, curve=LOAD, safety_factor_load=0.8)),
    ("safety_factor_load", lambda: assess_history(F, curve=LOAD, safety_factor_load=np.nan)),
    ("safety_factor_life", lambda: assess_history(F, curve=LOAD, safety_factor_life=0.0)),
    (
        "safety_factor_life",
        lambda: assess_cycles([1.0], [0.0], [1.0], curve=LOAD, safety_factor_life=-2.0),
    ),
    # pre-counted cycles
    ("counts", lambda: assess_cycles([10.0], [0.0], [-1.0], curve=LOAD)),
    ("counts", lambda: assess_cycles([10.0], [0.0], [np.nan], curve=LOAD)),
    ("ranges", lambda: assess_cycles([-10.0], [0.0], [1.0], curve=LOAD)),
    ("ranges", lambda: assess_cycles([10.0, 5.0], [0.0], [1.0, 1.0], curve=LOAD)),
    ("means", lambda: assess_cycles([10.0], [np.inf], [1.0], curve=LOAD)),
    ("means", lambda: assess_cycles([10.0], None, [1.0], curve=LOAD, mean_stress="swt")),  # it would do nothing
    ("residue", lambda: Cycles([1.0], [0.0], [1.0], "whatever")),  # type: ignore[arg-type]
    # sizes that ran until stopped or asked for 75 GiB
    ("bootstrap", lambda: _lives(bootstrap=10**9)),
    ("seed", lambda: _lives(seed="a")),
    ("range_bins", lambda: _matrix(10**5)),
]


def _lives(**kw: Any) -> object:
    from fatigue.ensemble import ensemble_lives

    return ensemble_lives(np.ones((1, 3, 2, 2)), [1.0], **kw)


def _matrix(bins: int) -> object:
    from fatigue.counting import range_mean_matrix

    return range_mean_matrix(count_cycles(F, "half"), bins, 10)


@pytest.mark.parametrize(("field", "make"), CASES, ids=[f"{f}-{i}" for i, (f, _) in enumerate(CASES)])
def test_invalid_input_raises_value_error_naming_the_field(field: str, make: Callable[[], object]) -> None:
    with pytest.raises(ValueError, match=rf"^{field}\b") as info:
        make()
    assert len(str(info.value)) > len(field) + 5  # says why, not just which


def test_valid_edge_values_are_accepted() -> None:
    SNCurve(**{**OK_CURVE, "k1": 1.0, "scatter_tn": 1.0, "failure_probability": 1e-6})
    SNCurve(**{**OK_CURVE, "miner": "custom", "k2": 1.0})
    MeanStressCorrection("walker", walker_gamma=1.0)
    Traffic(0.5, 1, 366)
    Section(area_m2=1e-6, stress_concentration=1.0, bending_pa_per_nm=0.0)
    assert len(count_cycles([3.0])) == 0
