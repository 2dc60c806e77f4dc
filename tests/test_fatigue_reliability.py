"""Regressions of the reliability issue: degenerate traffic, rainflow ties, overflow, ignored inputs."""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np
import pytest
import rainflow

from fatigue import (
    MeanStressCorrection,
    RainflowCounter,
    Section,
    SNCurve,
    Traffic,
    assess_cycles,
    assess_history,
    count_cycles,
    miner_damage,
    preset_curve,
)
from fatigue.counting import HALF_LARGEST_FLOAT

LOAD = "illustrative-dropper-load-k5"


# --- item 1: the passages a year are a positive finite number ------------------------------------


@pytest.mark.parametrize(
    ("trains_per_day", "pantographs", "days"),
    [(1e-200, 1, 1e-200), (1e-300, 1, 1e-30)],
)
def test_traffic_whose_passages_a_year_underflow_is_rejected(
    trains_per_day: float, pantographs: int, days: float
) -> None:
    with pytest.raises(ValueError, match=r"^trains_per_day: .*passages a year.*not a positive finite number"):
        Traffic(trains_per_day, pantographs, days)


def test_more_than_a_train_a_second_is_rejected() -> None:
    """The product cannot overflow: at most 86,400 trains a day (one a second) x 16 x 366."""
    assert Traffic(86_400.0, 16, 366.0).passages_per_year == 86_400.0 * 16 * 366
    with pytest.raises(ValueError, match=r"^trains_per_day: must be <= 86400"):
        Traffic(1e307, 16, 366.0)


def test_assessment_with_underflowing_traffic_raises_instead_of_dividing_by_zero() -> None:
    with pytest.raises(ValueError, match=r"^trains_per_day"):
        assess_history([0.0, 100.0, 0.0], curve=LOAD, traffic=Traffic(1e-200, 1, 1e-200))


def test_tiny_but_representable_traffic_still_gives_a_life() -> None:
    t = Traffic(1e-150, 1, 1e-150)  # 1e-300 passages a year: a float
    assert t.passages_per_year == pytest.approx(1e-300, rel=1e-12)
    res = assess_history([0.0, 200.0, 0.0], curve=LOAD, traffic=t)  # that traffic, not another
    # one cycle (the residue repeated) of amplitude 100 N at the knee (2e6 cycles): D = 1 / 2e6,
    # a life of 2e6 passages, at 1e-300 passages a year
    assert res.years_to_failure is not None and math.isfinite(res.years_to_failure)
    assert res.years_to_failure == pytest.approx(2e6 / 1e-300, rel=1e-9)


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


# --- item 11: no inf or NaN where a number is due ---------------------------------------------------

Z90 = NormalDist().inv_cdf(0.9)


def _log10_knee(knee_cycles: float, tn: float, p: float) -> float:
    """log10 N_D,P = log10 N_D + log10 T_N z_P / (2 z_0.9), by hand."""
    return math.log10(knee_cycles) + math.log10(tn) * NormalDist().inv_cdf(p) / (2.0 * Z90)


def test_a_damage_beyond_the_float_range_names_the_history() -> None:
    with pytest.raises(ValueError, match=r"^force_n: the damage of a cycle of amplitude 5e\+299 N overflows.*units"):
        assess_history([0.0, 1e300, 0.0], curve=LOAD)
    with pytest.raises(ValueError, match=r"^force_n: the damage of a cycle of amplitude 5e\+299 N overflows"):
        assess_history([0.0, 1e300, 0.0], curve=LOAD, safety_factor_load=1e10)  # out of range unfactored
    stress = preset_curve("illustrative-dropper-wire-stress-k5")
    with pytest.raises(ValueError, match=r"^force_n: the stress at the fitting overflows"):
        assess_history([0.0, 1e308, 0.0], curve=stress, section=Section(area_m2=1e-6))
    with pytest.raises(ValueError, match=r"^ranges: .*overflows"):
        assess_cycles([1e300], None, [1.0], curve=LOAD)


@pytest.mark.parametrize("history", [[0.0, 1e308, -1e308, 0.0], [1e308, 1.7e308, 1e308]])
def test_a_history_whose_ranges_or_means_could_leave_the_float_range_names_it(history: list[float]) -> None:
    """Finite loads whose difference (a range) or half sum (a mean) would overflow: the error
    names the input the user gave and says to check the units, not a derived ``ranges`` or
    ``means``; the streaming counter refuses such a chunk and keeps what came before it."""
    with pytest.raises(ValueError, match=r"^force_n: holds a value of magnitude 1(\.7)?e\+308, beyond half.*units"):
        assess_history(history, curve=LOAD)
    with pytest.raises(ValueError, match=r"^history: holds a value"):
        count_cycles(history)
    counter = RainflowCounter()
    counter.feed([0.0, 5.0])
    with pytest.raises(ValueError, match=r"^chunk: holds a value"):
        counter.feed(history)
    assert counter.n_samples == 2
    assert counter.cycles().ranges.tolist() == [5.0]
    big = 0.999 * HALF_LARGEST_FLOAT  # at the limit: counted, ranges and means finite
    cycles = count_cycles([big, -big, big, big / 2])
    assert np.isfinite(cycles.ranges).all() and np.isfinite(cycles.means).all()
    assert cycles.ranges.max() == 2 * big


def test_a_zero_count_does_exactly_no_damage() -> None:
    res = assess_cycles([1e300], None, [0.0], curve=LOAD)
    assert res.damage_per_passage == 0.0 and res.infinite_life and math.isinf(res.passages_to_failure)
    one = assess_cycles([200.0], None, [1.0], curve=LOAD).damage_per_passage
    both = assess_cycles([1e300, 200.0], [5e307, 0.0], [0.0, 1.0], curve=LOAD, mean_stress="swt")
    assert both.damage_per_passage == pytest.approx(one, rel=1e-15)  # amplitude 100 N at the knee: 1/2e6
    assert one == pytest.approx(1 / 2e6, rel=1e-15)


def test_knee_cycles_at_a_probability_are_computed_in_log_space() -> None:
    # T_N^(z/2z90) underflows (1e-435) but N_D,P = 1e300 * 1e-435 = 1e-135 is a float: finite damage
    c = SNCurve("s", 100.0, 1e300, 5.0, amplitude_unit="N", scatter_tn=1e300, failure_probability=1e-4)
    log_nd = _log10_knee(1e300, 1e300, 1e-4)
    assert log_nd == pytest.approx(-135.2, abs=0.1)
    assert c.knee_cycles_at_probability == pytest.approx(10.0**log_nd, rel=1e-9)
    d = assess_history([0.0, 100.0, 0.0], curve=c).damage_per_passage  # one cycle of 50 N: Haibach k2 = 9
    assert d == pytest.approx(10.0 ** (9 * math.log10(0.5) - log_nd), rel=1e-9)  # 1.95e132
    # the factor overflows (1e435) but N_D,P = 1e-300 * 1e435 = 1e135 does not
    c = SNCurve("s", 100.0, 1e-300, 5.0, amplitude_unit="N", scatter_tn=1e300, failure_probability=0.9999)
    assert c.knee_cycles_at_probability == pytest.approx(10.0 ** _log10_knee(1e-300, 1e300, 0.9999), rel=1e-9)


def test_knee_cycles_beyond_the_float_range_name_the_scatter() -> None:
    with pytest.raises(ValueError, match=r"^scatter_tn: .*N_D,P = 10\^-738\.3 cycles, outside the range of a float"):
        SNCurve("s", 100.0, 2e6, 5.0, amplitude_unit="N", scatter_tn=1e300, failure_probability=1e-10)


def test_a_life_beyond_the_float_range_is_an_error_not_a_null() -> None:
    tiny = SNCurve("t", 100.0, 1e300, 5.0, miner="elementary", amplitude_unit="N")
    with pytest.raises(ValueError, match=r"^ranges: the damage per passage .* overflows a float"):
        assess_cycles([2e-2], None, [1.0], curve=tiny)  # D = 1e-20 / 1e300: a subnormal float
    res = assess_cycles([200.0], None, [1.0], curve=tiny)
    assert res.passages_to_failure == pytest.approx(1e300, rel=1e-12)
    with pytest.raises(ValueError, match=r"^trains_per_day: .*beyond the range of a float"):
        assess_cycles([200.0], None, [1.0], curve=tiny, traffic=Traffic(1e-10, 1, 1.0))
    # smaller still, the damage of a cycle underflows to 0: the same error, not an infinite life
    with pytest.raises(ValueError, match=r"^force_n: the damage of a cycle of amplitude 5e-34 N is below"):
        assess_history([0.0, 1e-33, 0.0], curve="illustrative-dropper-load-k5")  # Haibach: damages any load
    assert assess_history([0.0, 1e-30, 0.0], curve="illustrative-dropper-load-k5").damage_per_passage > 0
    # a load that truly does no damage (below the knee under Miner original) is still an infinite life
    original = SNCurve("o", 100.0, 2e6, 5.0, miner="original", amplitude_unit="N")
    assert assess_cycles([1e-33], None, [1.0], curve=original).infinite_life


def test_a_negligible_cycle_beside_damaging_ones_adds_nothing_and_is_no_error() -> None:
    """Miner's sum is additive: a cycle whose 1 / N underflows beside cycles that do damage leaves
    the passage's damage and life those of the others (only a passage whose every damaging cycle
    underflows has a life beyond the float range: the test above)."""
    alone = assess_cycles([200.0], None, [1.0], curve="illustrative-dropper-load-k5")
    with_tiny = assess_cycles([200.0, 1e-40], None, [1.0, 1.0], curve="illustrative-dropper-load-k5")
    assert with_tiny.damage_per_passage == alone.damage_per_passage == pytest.approx(5e-7, rel=1e-12)
    swt = assess_history([0.0, 200.0, 0.0, 1e-40, 0.0], curve="illustrative-dropper-load-k5", mean_stress="swt")
    assert swt.damage_per_passage == assess_history([0.0, 200.0, 0.0], curve=LOAD, mean_stress="swt").damage_per_passage


def test_a_cycle_with_a_maximum_below_zero_is_noted_once() -> None:
    original = SNCurve("o", 100.0, 2e6, 5.0, miner="original", amplitude_unit="N")
    res = assess_cycles([10.0, 300.0], [-50.0, 200.0], [1.0, 1.0], curve=original, mean_stress="swt")
    assert not any("below the knee" in n for n in res.notes)  # the first cycle's maximum is -45: its own note
    assert any("1 cycle(s) with a maximum <= 0" in n for n in res.notes)


# --- item 12: errors name the argument that is wrong ------------------------------------------------


def test_an_overflow_caused_by_the_load_factor_names_the_load_factor() -> None:
    with pytest.raises(ValueError, match=r"^safety_factor_load: 1e\+300 times the loads .*beyond the range"):
        assess_history([0.0, 100.0, 0.0], curve=LOAD, safety_factor_load=1e300)
    with pytest.raises(ValueError, match=r"^safety_factor_load: "):
        assess_cycles([200.0], None, [1.0], curve=LOAD, safety_factor_load=1e300)


def test_a_mean_the_load_factor_takes_past_the_ultimate_is_said_so() -> None:
    """Not an overflow: the factored mean (540) reaches the ultimate (500), Goodman's limit."""
    goodman = MeanStressCorrection("goodman", ultimate=500.0)
    assess_cycles([100.0], [450.0], [1.0], curve=LOAD, mean_stress=goodman)  # unfactored: fine
    with pytest.raises(ValueError, match=r"^ultimate: a cycle has mean 540 >= ultimate 500 .*safety_factor_load 1\.2"):
        assess_cycles([100.0], [450.0], [1.0], curve=LOAD, mean_stress=goodman, safety_factor_load=1.2)


# --- item 13: an input that would be ignored is an error -----------------------------------------


def test_a_moment_with_a_section_without_bending_is_refused() -> None:
    stress = preset_curve("illustrative-dropper-wire-stress-k5")
    force, moment = [80.0, 120.0, 60.0, 80.0], [0.0, 0.01, -0.01, 0.0]
    with pytest.raises(ValueError, match=r"^moment_nm: the section has no bending factor .*ignored"):
        assess_history(force, moment, curve=stress, section=Section(area_m2=9.6e-6))
    with pytest.raises(ValueError, match=r"^moment_nm: .*load-based"):
        assess_history(force, moment, curve=LOAD)
    with pytest.raises(ValueError, match=r"^section: .*load-based"):
        assess_history(force, curve=LOAD, section=Section.stranded_wire())
    used = assess_history(force, moment, curve=stress, section=Section.stranded_wire())
    assert used.critical_fibre in ("axial+bending", "axial-bending")


def test_a_custom_k2_is_kept_not_replaced_by_a_miner_variant() -> None:
    own = SNCurve("own", 100.0, 2e6, 5.0, miner="custom", k2=3.0, amplitude_unit="N")
    for variant in ("haibach", "elementary", "original"):
        with pytest.raises(ValueError, match=r"^miner: curve 'own' gives its own slope below the knee, k2 = 3"):
            own.with_miner(variant)  # type: ignore[arg-type]
    assert own.with_miner("custom", k2=6.0).slope_below_knee == 6.0  # an explicit replacement
    d = assess_history([0.0, 100.0, 0.0], curve=own).damage_per_passage  # one cycle of 50 N
    assert d == pytest.approx(0.5**3 / 2e6, rel=1e-14)


def test_the_model_fatigue_setup_refuses_moments_it_would_ignore() -> None:
    from models.assessment import FatigueSetup

    stress = preset_curve("illustrative-dropper-wire-stress-k5")
    with pytest.raises(ValueError, match=r"^use_moments: .*ignored"):
        FatigueSetup(curve=stress, section=Section(area_m2=9.6e-6), use_moments=True)
    FatigueSetup(curve=stress, section=Section.stranded_wire(), use_moments=True)
