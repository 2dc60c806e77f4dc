"""Regressions of the reliability issue: degenerate traffic, rainflow ties, overflow, ignored inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
import rainflow

from fatigue import RainflowCounter, SNCurve, Traffic, assess_history, count_cycles, miner_damage, preset_curve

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
    from models.assessment import Assessment, FatigueSetup, TrainType
    from models.pantograph import Train
    from models.presets import EN50318_LINE, EN50318_PANTOGRAPH

    types = (TrainType("t", Train.single(300 / 3.6, EN50318_PANTOGRAPH), trains_per_day=1e-200),)
    with pytest.raises(ValueError, match=r"^traffic\[0\]\.trains_per_day: .*passages a year"):
        Assessment(line=EN50318_LINE, traffic=types, fatigue=FatigueSetup(preset_curve(LOAD)), days_per_year=1e-200)


# --- item 10: residue "drop" keeps every closed cycle when ranges tie (four-point rule) ------------

ELEMENTARY = SNCurve("t-n", 100.0, 1e6, 5.0, miner="elementary", amplitude_unit="N")


def _peaks(n: int, amplitude: float = 200.0, mean: float = 100.0) -> np.ndarray:
    """A sine sampled exactly at its peaks: mean +/- amplitude, alternating, n samples."""
    return mean + amplitude * np.where(np.arange(n) % 2 == 0, 1.0, -1.0)


def test_drop_closes_a_cycle_that_ties_with_the_range_containing_the_start() -> None:
    # By hand (four-point rule, as pyLife and fatpack): 0-1-0-1 closes (1, 0), residue [0, 1].
    c = count_cycles([0.0, 1.0, 0.0, 1.0], "drop")
    assert (c.ranges.tolist(), c.means.tolist(), c.counts.tolist()) == ([1.0], [0.5], [1.0])
    counter = RainflowCounter()
    for v in (0.0, 1.0, 0.0, 1.0):
        counter.feed([v])
    assert counter.cycles("drop").ranges.tolist() == [1.0]


@pytest.mark.parametrize("n", [4, 5, 400, 401])
def test_sine_at_its_peaks_drop_against_half_by_hand_and_rainflow(n: int) -> None:
    x = _peaks(n)
    per_cycle = (200.0 / 100.0) ** 5 / 1e6  # amplitude 200 N on N = 1e6 (Sa / 100 N)^-5
    closed = (n - 2) // 2  # every second range closes; one or two half ranges are left
    d_drop = miner_damage(count_cycles(x, "drop"), ELEMENTARY)
    assert d_drop == pytest.approx(closed * per_cycle, rel=1e-12)
    # "half" against the rainflow package: n - 1 half ranges of 400 N whatever the rule
    ref_counts = sum(count for rng_, count in rainflow.count_cycles(x) if rng_ == 400.0)
    assert ref_counts == (n - 1) / 2
    d_half = miner_damage(count_cycles(x, "half"), ELEMENTARY)
    assert d_half == pytest.approx(ref_counts * per_cycle, rel=1e-12)
    assert d_half - d_drop == pytest.approx((n - 1 - 2 * closed) / 2 * per_cycle, rel=1e-9)


def test_sine_at_its_peaks_figures_with_the_illustrative_load_curve() -> None:
    x = _peaks(400)  # 100 N +/- 200 N, 200 periods
    curve = preset_curve(LOAD)  # N = 2e6 (Sa / 100 N)^-5 above the knee
    d_drop = miner_damage(count_cycles(x, "drop"), curve)
    d_half = miner_damage(count_cycles(x, "half"), curve)
    assert d_drop == pytest.approx(199 * 32 / 2e6, rel=1e-12)  # 3.184e-3 (was 0)
    assert d_half == pytest.approx(199.5 * 32 / 2e6, rel=1e-12)  # 3.192e-3


def test_drop_grows_by_the_repeat_damage_per_added_copy_of_a_history_with_ties() -> None:
    # Independent of the tie rule's implementation: in k copies of a history end to end, each
    # further copy adds the cycles of one periodic passage, all closed; "repeat" is checked against
    # plain ASTM (the rainflow package) in test_fatigue_counting.
    rng = np.random.default_rng(12)
    for _ in range(150):
        h = 20.0 * rng.integers(-3, 4, int(rng.integers(3, 60))).astype(float)
        d_rep = miner_damage(count_cycles(h, "repeat"), ELEMENTARY)
        for k in (3, 4, 6):
            d_k = miner_damage(count_cycles(np.tile(h, k), "drop"), ELEMENTARY)
            d_k1 = miner_damage(count_cycles(np.tile(h, k - 1), "drop"), ELEMENTARY)
            assert d_k - d_k1 == pytest.approx(d_rep, rel=1e-9, abs=1e-300)


def test_half_damage_is_unchanged_by_the_tie_rule() -> None:
    # With residue "half" the ASTM start-point rule and the four-point rule give the same damage:
    # a tie's two half cycles are one closed cycle. "half" stays the rainflow package's count.
    rng = np.random.default_rng(13)
    for _ in range(200):
        x = rng.integers(-3, 4, int(rng.integers(3, 80))).astype(float)
        ref = sum(n * ELEMENTARY.damage_per_cycle(r / 2.0).item() for r, n in rainflow.count_cycles(x))
        assert miner_damage(count_cycles(x, "half"), ELEMENTARY) == pytest.approx(ref, rel=1e-12, abs=1e-300)
