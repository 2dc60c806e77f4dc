"""S-N curves: Miner variants, constant-amplitude life, scatter and failure probability."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fatigue import SNCurve, assess_history, count_cycles, miner_damage
from fatigue.sn import MinerVariant

SERIES_A = [20.0 * v for v in (-2, 1, -3, 5, -1, 3, -4, 4, -2)]
KNEE = {"knee_amplitude": 100.0, "knee_cycles": 1e6, "k1": 5.0}


def _curve(miner: MinerVariant, **kw: object) -> SNCurve:
    k2 = 7.0 if miner == "custom" else None
    return SNCurve(f"test-{miner}", miner=miner, k2=k2, **{**KNEE, **kw})  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("miner", "expected"),
    [("original", 0.0), ("elementary", 6.7838e-07), ("haibach", 3.3337e-07)],
)
def test_miner_variants_on_worked_example(miner: MinerVariant, expected: float) -> None:
    d = miner_damage(count_cycles(SERIES_A, "half"), _curve(miner))
    if expected == 0.0:
        assert d == 0.0
    else:
        assert d == pytest.approx(expected, rel=1e-4)


def test_haibach_worked_example_by_hand() -> None:
    hand = (0.5 * 0.3**9 + 1.5 * 0.4**9 + 0.5 * 0.6**9 + 1.0 * 0.8**9 + 0.5 * 0.9**9) / 1e6
    assert miner_damage(count_cycles(SERIES_A), _curve("haibach")) == pytest.approx(hand, rel=1e-12)


def test_slope_below_knee() -> None:
    assert math.isinf(_curve("original").slope_below_knee)
    assert _curve("elementary").slope_below_knee == 5.0
    assert _curve("haibach").slope_below_knee == 9.0
    assert _curve("custom").slope_below_knee == 7.0


def _sine(amplitude: float, mean: float, periods: int, per_period: int = 64) -> np.ndarray:
    t = np.arange(periods * per_period + 1) / per_period
    return mean + amplitude * np.cos(2.0 * np.pi * t)  # starts and ends on a peak


@pytest.mark.parametrize("miner", ["original", "elementary", "haibach", "custom"])
@pytest.mark.parametrize("amplitude", [40.0, 100.0, 250.0])
@pytest.mark.parametrize("unit", ["MPa", "N"])
def test_constant_amplitude_sine_gives_the_curve_life(miner: MinerVariant, amplitude: float, unit: str) -> None:
    curve = _curve(miner, amplitude_unit=unit)
    periods = 50
    if unit == "N":
        res = assess_history(_sine(amplitude, 0.0, periods), curve=curve)
    else:  # unit section: 1 N -> 1 MPa
        from fatigue import Section

        res = assess_history(_sine(amplitude, 0.0, periods), curve=curve, section=Section(area_m2=1e-6))
    assert res.cycles.total_count == pytest.approx(periods, rel=1e-12)
    k = 5.0 if amplitude >= 100.0 else curve.slope_below_knee
    if math.isinf(k):  # Miner original below the knee
        assert res.damage_per_passage == 0.0
        assert math.isinf(res.passages_to_failure)
        return
    life_cycles = 1e6 * (amplitude / 100.0) ** -k  # by hand
    assert res.passages_to_failure * periods == pytest.approx(life_cycles, rel=1e-9)
    assert curve.cycles_to_failure(amplitude) == pytest.approx(life_cycles, rel=1e-12)


def test_scatter_life_at_10_percent_is_0_5623_of_median() -> None:
    median = _curve("elementary", scatter_tn=math.sqrt(10.0))
    p10 = median.at_probability(0.1)
    p90 = median.at_probability(0.9)
    assert median.life_factor == pytest.approx(1.0, rel=1e-15)
    assert p10.life_factor == pytest.approx(0.5623, abs=5e-5)
    assert p10.life_factor == pytest.approx(10**-0.25, rel=1e-12)
    # T_N is the ratio of the 90 % to the 10 % failure-probability lives.
    assert p90.cycles_to_failure(150.0) / p10.cycles_to_failure(150.0) == pytest.approx(math.sqrt(10.0), rel=1e-12)
    # the damage scales with 1 / life factor
    c = count_cycles(SERIES_A)
    assert miner_damage(c, p10) == pytest.approx(miner_damage(c, median) / 0.56234133, rel=1e-7)
    # no scatter: every probability gives the median
    assert _curve("elementary").at_probability(0.01).life_factor == 1.0


def test_knee_point_is_continuous_and_original_is_zero_below() -> None:
    for miner in ("elementary", "haibach", "custom"):
        c = _curve(miner)
        n = c.cycles_to_failure([100.0 * (1 - 1e-12), 100.0, 100.0 * (1 + 1e-12)])
        np.testing.assert_allclose(n, 1e6, rtol=1e-9)
    orig = _curve("original")
    np.testing.assert_array_equal(orig.damage_per_cycle([0.0, 50.0, 99.999]), 0.0)
    assert orig.cycles_to_failure(100.0) == pytest.approx(1e6, rel=1e-15)
    assert math.isinf(float(orig.cycles_to_failure(99.0)))


def test_with_miner_replaces_only_the_variant() -> None:
    c = _curve("haibach", scatter_tn=2.0, amplitude_unit="N")
    e = c.with_miner("custom", k2=6.0)
    assert (e.miner, e.k2, e.scatter_tn, e.amplitude_unit, e.name) == (
        "custom",
        6.0,
        2.0,
        "N",
        c.name,
    )


def test_a_eurocode_3_detail_category_with_its_cut_off_gives_the_codes_damage() -> None:
    """EN 1993-1-9, detail category 36 (ranges there): N = 2e6 (36 / ds)^3 down to
    ds_D = 36 (2/5)^(1/3) at 5e6, then N = 5e6 (ds_D / ds)^5 down to ds_L = ds_D (5e6/1e8)^(1/5)
    at 1e8, no damage below. A spectrum of 1e6 cycles of 40 MPa, 1e7 of 22 and 1e8 of 10 (below
    ds_L = 14.57 MPa): D = 1e6 / N(40) + 1e7 / N(22), by hand in ranges; the curve takes amplitudes."""
    from fatigue import assess_cycles

    ds_d = 36.0 * (2.0 / 5.0) ** (1.0 / 3.0)
    ds_l = ds_d * (5e6 / 1e8) ** (1.0 / 5.0)
    by_hand = 1e6 / (2e6 * (36.0 / 40.0) ** 3) + 1e7 / (5e6 * (ds_d / 22.0) ** 5)
    ec3 = SNCurve("EC3 36", knee_amplitude=ds_d / 2, knee_cycles=5e6, k1=3.0, miner="custom", k2=5.0, cutoff_cycles=1e8)
    assert ec3.cutoff_amplitude == pytest.approx(ds_l / 2, rel=1e-14)
    assert ds_l == pytest.approx(14.57, abs=0.01) and by_hand == pytest.approx(1.4709, abs=1e-4)
    d = assess_cycles([40.0, 22.0, 10.0], [0.0, 0.0, 0.0], [1e6, 1e7, 1e8], curve=ec3).damage_per_passage
    assert d == pytest.approx(by_hand, rel=1e-12)
    without = dataclasses.replace(ec3, cutoff_cycles=None)  # the 1e8 cycles of 10 MPa count then
    extra = 1e8 / (5e6 * (ds_d / 10.0) ** 5)
    assert assess_cycles([40.0, 22.0, 10.0], [0.0] * 3, [1e6, 1e7, 1e8], curve=without).damage_per_passage == (
        pytest.approx(by_hand + extra, rel=1e-12)
    )
    # just above the cut-off a cycle does the sloped damage, just below none
    sa_l = ec3.cutoff_amplitude
    assert ec3.damage_per_cycle([sa_l * (1 + 1e-9)])[0] == pytest.approx(1e-8, rel=1e-7)
    assert ec3.damage_per_cycle([sa_l * (1 - 1e-9)])[0] == 0.0


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"cutoff_cycles": 1e5}, "beyond the knee"),
        ({"cutoff_cycles": -1.0}, "cutoff_cycles"),
        ({"cutoff_cycles": 1e8, "miner": "original"}, "the knee is the limit"),
    ],
)
def test_a_cut_off_that_is_no_cut_off_is_refused(kwargs: dict[str, object], words: str) -> None:
    with pytest.raises(ValueError, match=rf"^cutoff_cycles: .*{words}|^cutoff_cycles"):
        SNCurve("c", **{**KNEE, **kwargs})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=words):
        SNCurve("c", **{**KNEE, **kwargs})  # type: ignore[arg-type]


def test_loads_all_below_the_cut_off_do_no_damage_and_are_no_error() -> None:
    """They were refused as a life beyond the float range (the check took every cycle below the
    knee of a sloped curve as damaging): a quiet dropper failed its whole assessment."""
    from fatigue import assess_cycles

    ec3 = SNCurve("EC3 36", knee_amplitude=13.26, knee_cycles=5e6, k1=3.0, miner="custom", k2=5.0, cutoff_cycles=1e8)
    res = assess_cycles([10.0], [0.0], [1e8], curve=ec3)
    assert res.damage_per_passage == 0.0 and res.infinite_life
    quiet = assess_history([80.0, 81.0, 80.0, 81.0, 80.0], curve=dataclasses.replace(ec3, amplitude_unit="N"))
    assert quiet.damage_per_passage == 0.0
    # a Miner override of its own k2 is refused for the slope, not for the cut-off it carries
    with pytest.raises(ValueError, match=r"^miner: curve 'EC3 36' gives its own slope"):
        ec3.with_miner("original")
