"""Regressions of the reliability issue: degenerate traffic, rainflow ties, overflow, ignored inputs."""

from __future__ import annotations

import math

import pytest

from fatigue import Traffic, assess_history

LOAD = "illustrative-dropper-load-k5"


# --- item 1: the passages a year are a positive finite number ------------------------------------


@pytest.mark.parametrize(
    ("trains_per_day", "pantographs", "days"),
    [(1e-200, 1, 1e-200), (1e-300, 1, 1e-30), (1e307, 16, 366.0)],
)
def test_traffic_whose_passages_a_year_under_or_overflow_is_rejected(
    trains_per_day: float, pantographs: int, days: float
) -> None:
    with pytest.raises(ValueError, match=r"^trains_per_day: .*passages a year.*not a positive finite number"):
        Traffic(trains_per_day, pantographs, days)


def test_assessment_with_underflowing_traffic_raises_instead_of_dividing_by_zero() -> None:
    with pytest.raises(ValueError, match=r"^trains_per_day"):
        assess_history([0.0, 100.0, 0.0], curve=LOAD, traffic=Traffic(1e-200, 1, 1e-200))


def test_tiny_but_representable_traffic_still_gives_a_life() -> None:
    t = Traffic(1e-150, 1, 1e-150)  # 1e-300 passages a year: a float
    assert t.passages_per_year == pytest.approx(1e-300, rel=1e-12)
    res = assess_history([0.0, 200.0, 0.0], curve=LOAD, traffic=Traffic(1e-3, 1, 1.0))
    assert res.years_to_failure is not None and math.isfinite(res.years_to_failure)


def test_model_assessment_with_underflowing_traffic_is_rejected_when_made() -> None:
    from fatigue import preset_curve
    from models.assessment import Assessment, FatigueSetup, TrainType
    from models.pantograph import Train
    from models.presets import EN50318_LINE, EN50318_PANTOGRAPH

    types = (TrainType("t", Train.single(300 / 3.6, EN50318_PANTOGRAPH), trains_per_day=1e-200),)
    with pytest.raises(ValueError, match=r"^traffic\[0\]\.trains_per_day: .*passages a year"):
        Assessment(line=EN50318_LINE, traffic=types, fatigue=FatigueSetup(preset_curve(LOAD)), days_per_year=1e-200)
