"""Ensemble statistics: expected damage, standard errors, lives, ranking probability, remaining life."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fatigue.ensemble import (
    combined_degrees_of_freedom,
    ensemble_lives,
    mean_and_se,
    mean_se_dof,
    remaining_life,
    top_share,
)


def members(rng: np.random.Generator, means: np.ndarray, cv: float, k: int, types: int = 1) -> np.ndarray:
    """(types, k, droppers, 2) lognormal member damages with the given means; the bottom end
    carries half the top end's damage."""
    sigma = math.sqrt(math.log(1 + cv**2))
    top = means[None, None, :] * rng.lognormal(-0.5 * sigma**2, sigma, (types, k, means.size))
    return np.stack([top, 0.5 * top], axis=-1)


def test_expected_damage_and_its_standard_error_are_the_textbook_ones() -> None:
    rng = np.random.default_rng(1)
    d = members(rng, np.array([1e-6, 3e-6, 2e-7]), 0.4, 16)
    n = np.array([43800.0])
    res = ensemble_lives(d, n, safety_factor_life=2.0)
    top = d[0, :, :, 0]
    np.testing.assert_array_equal(res.critical_end, [0, 0, 0])
    np.testing.assert_allclose(res.damage_per_passage[0], top.mean(axis=0), rtol=1e-14)
    np.testing.assert_allclose(res.damage_per_year, n[0] * top.mean(axis=0), rtol=1e-14)
    np.testing.assert_allclose(res.damage_per_year_se, n[0] * top.std(axis=0, ddof=1) / 4.0, rtol=1e-14)
    np.testing.assert_allclose(res.life_years, 1.0 / (2.0 * n[0] * top.mean(axis=0)), rtol=1e-14)
    member_life = 1.0 / (2.0 * n[0] * top)
    np.testing.assert_allclose(res.life_years_p10, np.percentile(member_life, 10, axis=0), rtol=1e-14)
    np.testing.assert_allclose(res.life_years_p90, np.percentile(member_life, 90, axis=0), rtol=1e-14)
    assert np.all(res.life_years_ci95[:, 0] < res.life_years) and np.all(res.life_years < res.life_years_ci95[:, 1])


def test_a_mixs_single_passage_spread_is_each_types_spread_combined_as_rates() -> None:
    # K = 11: the 10th and 90th percentiles fall on the 2nd and 10th order statistics exactly, so
    # the life if every passage of each type were like that type's 10 % worst (best) one is
    # 1 / (sum_t n_t x the type's 2nd largest (2nd smallest) damage)
    rng = np.random.default_rng(7)
    a = members(rng, np.array([1e-6, 2e-6, 5e-7]), 1.3, 11)
    b = members(rng, np.array([3e-6, 1e-7, 1e-6]), 0.8, 11)
    n = np.array([20_000.0, 5_000.0])
    mix = ensemble_lives(np.concatenate([a, b]), n, bootstrap=0)
    end, cols = mix.critical_end, np.arange(3)
    ordered = [np.sort(x[0][:, cols, end], axis=0) for x in (a, b)]
    np.testing.assert_allclose(mix.life_years_p10, 1.0 / (n[0] * ordered[0][-2] + n[1] * ordered[1][-2]), rtol=1e-14)
    np.testing.assert_allclose(mix.life_years_p90, 1.0 / (n[0] * ordered[0][1] + n[1] * ordered[1][1]), rtol=1e-14)
    # the same traffic as two identical halves, or the types swapped: the same spread (members of
    # different types are not paired, so the spread does not depend on how the traffic is typed)
    halves = ensemble_lives(np.concatenate([a, a]), [n[0] / 2, n[0] / 2], bootstrap=0)
    whole = ensemble_lives(a, [n[0]], bootstrap=0)
    np.testing.assert_allclose(halves.life_years_p10, whole.life_years_p10, rtol=1e-14)
    np.testing.assert_allclose(halves.life_years_p90, whole.life_years_p90, rtol=1e-14)
    swapped = ensemble_lives(np.concatenate([b, a]), n[::-1], bootstrap=0)
    np.testing.assert_allclose(swapped.life_years_p10, mix.life_years_p10, rtol=1e-15)
    np.testing.assert_allclose(swapped.life_years_p90, mix.life_years_p90, rtol=1e-15)


def test_a_mix_is_the_traffic_weighted_sum_of_its_types_exactly() -> None:
    rng = np.random.default_rng(2)
    a = members(rng, np.array([1e-6, 2e-6, 5e-7, 4e-6]), 0.3, 8)
    b = members(rng, np.array([3e-6, 1e-6, 1e-6, 1e-7]), 0.5, 8)
    n_a, n_b = 20_000.0, 5_000.0
    mix = ensemble_lives(np.concatenate([a, b]), [n_a, n_b])
    only_a, only_b = ensemble_lives(a, [n_a]), ensemble_lives(b, [n_b])
    end = mix.critical_end
    cols = np.arange(4)
    expected = n_a * a[0][:, cols, end].mean(axis=0) + n_b * b[0][:, cols, end].mean(axis=0)
    assert np.array_equal(mix.damage_per_year, expected)
    np.testing.assert_array_equal(
        mix.damage_per_passage, np.concatenate([only_a.damage_per_passage, only_b.damage_per_passage])
    )
    se = np.sqrt(only_a.damage_per_year_se**2 + only_b.damage_per_year_se**2)
    np.testing.assert_allclose(mix.damage_per_year_se, se, rtol=1e-13)


def test_the_critical_end_is_the_more_damaged_in_expectation() -> None:
    d = np.zeros((1, 4, 2, 2))
    d[0, :, 0, 0] = [1.0, 1.0, 1.0, 5.0]  # top: mean 2
    d[0, :, 0, 1] = [2.5, 2.5, 2.5, 0.0]  # bottom: mean 1.875, larger in 3 of 4 members
    d[0, :, 1, 1] = 1.0
    res = ensemble_lives(d * 1e-6, [1000.0])
    np.testing.assert_array_equal(res.critical_end, [0, 1])


def test_ranking_probability_separates_clear_leaders_from_ties_and_respects_eligibility() -> None:
    rng = np.random.default_rng(3)
    means = np.array([10.0, 9.0, 8.0, 7.0, 6.0, 1.0, 1.0, 1.0, 1.0, 20.0]) * 1e-6
    res = ensemble_lives(members(rng, means, 0.05, 32), [1e4], eligible=np.arange(10) < 9)
    assert res.prob_top[9] == 0.0  # not eligible, however damaged
    np.testing.assert_allclose(res.prob_top[:5], 1.0)
    np.testing.assert_allclose(res.prob_top[5:9], 0.0)
    tied = ensemble_lives(members(rng, np.full(10, 1e-6), 0.5, 16), [1e4])
    assert np.all((tied.prob_top > 0.02) & (tied.prob_top < 0.98))  # noise: nobody is certain
    assert tied.prob_top.sum() == pytest.approx(5.0)
    again = ensemble_lives(members(np.random.default_rng(3), means, 0.05, 32), [1e4], eligible=np.arange(10) < 9)
    np.testing.assert_array_equal(again.prob_top, res.prob_top)


def test_zero_damage_means_infinite_life() -> None:
    d = np.zeros((1, 4, 1, 2))
    res = ensemble_lives(d, [1e4])
    assert res.life_years[0] == math.inf and res.life_years_p10[0] == math.inf


def test_droppers_without_damage_are_never_among_the_most_critical() -> None:
    # two of eight droppers do damage: the other six (infinite life) must not fill the top five
    rng = np.random.default_rng(0)
    d = np.zeros((1, 8, 8, 2))
    d[0, :, 5, 0] = rng.lognormal(-12, 0.3, 8)
    d[0, :, 7, 0] = rng.lognormal(-12, 0.3, 8)
    res = ensemble_lives(d, [1000.0], bootstrap=100)
    np.testing.assert_array_equal(res.prob_top, [0, 0, 0, 0, 0, 1, 0, 1])


def test_droppers_tied_at_the_last_place_share_it() -> None:
    np.testing.assert_array_equal(top_share(np.array([3.0, 1.0, 1.0, 0.5, 0.0]), 2), [1, 0.5, 0.5, 0, 0])
    np.testing.assert_array_equal(top_share(np.array([3.0, 1.0, 1.0, 2.0, 0.0]), 3), [1, 0.5, 0.5, 1, 0])
    np.testing.assert_array_equal(top_share(np.array([0.0, 2.0, 0.0]), 2), [0, 1, 0])
    # identical droppers: each has the same chance, and the chances add up to the five places
    res = ensemble_lives(np.full((1, 6, 10, 2), 1e-6), [1e4], bootstrap=50)
    np.testing.assert_allclose(res.prob_top, 0.5)
    assert np.isnan(ensemble_lives(np.full((1, 6, 10, 2), 1e-6), [1e4], bootstrap=0).prob_top).all()


def test_member_life_percentiles_on_an_order_statistic_next_to_an_infinite_life() -> None:
    # 11 members, one without damage: P90 sits exactly on the 10th smallest life (numpy: inf * 0)
    d = np.zeros((1, 11, 1, 2))
    d[0, :10, 0, 0] = np.arange(1, 11) * 1e-6
    res = ensemble_lives(d, [1000.0], bootstrap=0)
    lives = np.sort(res.member_life_years[:, 0])
    assert lives[-1] == math.inf
    assert res.life_years_p90[0] == lives[9] == pytest.approx(1000.0)  # the least damaged member
    assert res.life_years_p10[0] == lives[1]  # (11 - 1) x 10 % = 1: the second smallest
    # between a finite and an infinite one the percentile is infinite
    d12 = np.zeros((1, 12, 1, 2))
    d12[0, :10, 0, 0] = np.arange(1, 11) * 1e-6  # (12 - 1) x 90 % = 9.9: between the 10th life and inf
    assert ensemble_lives(d12, [1000.0], bootstrap=0).life_years_p90[0] == math.inf


def test_the_control_variate_estimate_falls_back_to_the_mean_where_it_cannot_be_used() -> None:
    # a resample repeating members: the controls' rank is below p, the regression is undefined
    z = np.array([[1.5, 0.2]] * 3 + [[-0.3, 1.0]] * 2)
    y = np.array([[2e-6]] * 3 + [[1e-6]] * 2)
    mu, se, nu = mean_se_dof(y, z)
    assert mu[0] == pytest.approx(y.mean()) and nu[0] == 4
    # one member of six did damage, the fastest: the regression's intercept is negative, the
    # damage cannot be; the plain mean (and its K - 1 degrees of freedom) is used for that dropper
    z1 = np.array([[2.0], [1.0], [1.1], [0.9], [1.05], [0.95]])
    y2 = np.stack([np.array([1e-6, 0, 0, 0, 0, 0]), 1e-6 * (1.0 + 0.1 * z1[:, 0])], axis=1)
    raw = np.linalg.lstsq(np.hstack([np.ones((6, 1)), z1]), y2, rcond=None)[0][0]
    assert raw[0] < 0 < raw[1]
    mu, se, nu = mean_se_dof(y2, z1)
    assert mu[0] == pytest.approx(y2[:, 0].mean()) and se[0] == pytest.approx(y2[:, 0].std(ddof=1) / math.sqrt(6))
    assert mu[1] == pytest.approx(raw[1]) and nu.tolist() == [5, 4]
    d = np.zeros((1, 6, 2, 2))
    d[0, :, :, 0] = y2
    res = ensemble_lives(d, [1000.0], controls=[z1], bootstrap=0)
    assert res.life_years[0] == pytest.approx(1.0 / (1000.0 * y2[:, 0].mean()))
    np.testing.assert_array_equal(res.damage_per_year_dof, [5, 4])


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"damage": np.ones((1, 1, 3, 2))}, "damage"),
        ({"damage": -np.ones((1, 4, 3, 2))}, "damage"),
        ({"damage": np.full((1, 4, 3, 2), np.nan)}, "damage"),
        ({"damage": np.ones((4, 3, 2))}, "damage"),
        ({"damage": np.ones((1, 4, 3, 3))}, "damage"),
        ({"damage": np.ones((1, 4, 3, 1))}, "damage"),
        ({"passages_per_year": [0.0]}, "passages_per_year"),
        ({"passages_per_year": [1.0, 2.0]}, "passages_per_year"),
        ({"safety_factor_life": 0.5}, "safety_factor_life"),
        ({"eligible": [True]}, "eligible"),
        ({"controls": [np.zeros((1, 4))]}, "controls"),
        ({"controls": [np.zeros(8)]}, "controls"),
        ({"controls": [np.zeros(4), np.zeros(4)]}, "controls"),
        ({"top": 0}, "top"),
        ({"top": 0.5}, "top"),
        ({"bootstrap": -5}, "bootstrap"),
        ({"bootstrap": 1.5}, "bootstrap"),
    ],
)
def test_bad_input_names_the_field(kwargs: dict[str, object], field: str) -> None:
    args: dict[str, object] = {"damage": np.ones((1, 4, 3, 2)) * 1e-6, "passages_per_year": [1e4]}
    args.update(kwargs)
    with pytest.raises(ValueError, match=rf"^{field}"):
        ensemble_lives(args.pop("damage"), args.pop("passages_per_year"), **args)  # type: ignore[arg-type]


def test_remaining_life_after_years_in_service_and_with_a_measured_consumption() -> None:
    y = np.array([0.1, 0.02, 0.0, 0.5])
    r = remaining_life(y, years_in_service=4.0, safety_factor_life=2.0, reference_year=2026.0)
    np.testing.assert_allclose(r.consumed_damage, [0.4, 0.08, 0.0, 2.0])
    assert r.allowed_damage == 0.5
    np.testing.assert_allclose(r.remaining_years, [1.0, 21.0, math.inf, 0.0])
    assert r.due_year is not None
    np.testing.assert_allclose(r.due_year, [2027.0, 2047.0, math.inf, 2026.0])
    measured = remaining_life(
        y, years_in_service=4.0, consumed_damage=[np.nan, 0.3, np.nan, 0.0], safety_factor_life=2.0
    )
    np.testing.assert_allclose(measured.consumed_damage, [0.4, 0.3, 0.0, 0.0])
    np.testing.assert_allclose(measured.remaining_years, [1.0, 10.0, math.inf, 1.0])
    assert measured.due_year is None
    with pytest.raises(ValueError, match=r"^years_in_service"):
        remaining_life(y, years_in_service=-1.0)
    for bad in ("5", True, None):  # were coerced ('5', True) or a TypeError
        with pytest.raises(ValueError, match=r"^years_in_service: expected a real number"):
            remaining_life(y, years_in_service=bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^consumed_damage"):
        remaining_life(y, consumed_damage=[0.1, -0.1, 0.0, 0.0])


def test_control_variates_take_the_inputs_share_out_of_the_error_but_keep_the_mean() -> None:
    """Damage that follows a known-mean input: the regression estimate is unbiased and its
    standard error is that of the residual scatter (checked over many synthetic ensembles)."""
    rng = np.random.default_rng(5)
    k, trials = 16, 4000
    xi = rng.standard_normal((trials, k))
    noise = 0.2 * rng.standard_normal((trials, k))
    y = 1.0 + 0.8 * xi + noise  # true mean 1, 94 % of the variance follows xi
    plain = y.mean(axis=1)
    est, se = np.array([[v[0] for v in mean_and_se(y[i][:, None], xi[i][:, None])] for i in range(trials)]).T
    assert est.mean() == pytest.approx(1.0, abs=3 * est.std() / np.sqrt(trials))
    assert est.std() < 0.3 * plain.std()  # the error shrinks by far
    assert np.median(se) == pytest.approx(est.std(), rel=0.1)  # and the standard error says so
    coverage = np.mean(np.abs(est - 1.0) < 2 * se)
    assert 0.92 < coverage < 0.97  # t with 14 degrees of freedom: 93.5 %
    # without controls (or too few members) the plain mean
    mu, s = mean_and_se(y[0][:, None], None)
    assert mu[0] == pytest.approx(plain[0]) and s[0] == pytest.approx(y[0].std(ddof=1) / 4)


def _coverage(damage: np.ndarray, n: np.ndarray, controls: list[np.ndarray] | None) -> tuple[float, float, np.ndarray]:
    """Share of the droppers (each an independent ensemble of member damages whose true mean is
    1e-6 per passage) whose 95 % interval of the life holds the true life; the same with the
    normal quantile 1.96 in place of Student's; the degrees of freedom."""
    res = ensemble_lives(damage, n, controls=controls, bootstrap=0)
    true_per_year = 1e-6 * n.sum()
    true_life = 1.0 / true_per_year
    lo, hi = res.life_years_ci95[:, 0], res.life_years_ci95[:, 1]
    normal = np.abs(res.damage_per_year - true_per_year) <= 1.96 * res.damage_per_year_se
    return float(np.mean((lo <= true_life) & (true_life <= hi))), float(np.mean(normal)), res.damage_per_year_dof


@pytest.mark.parametrize(("k", "p", "dof"), [(2, 0, 1), (4, 0, 3), (16, 2, 13)])
def test_the_95_percent_interval_of_the_life_holds_the_true_life_95_percent_of_the_time(
    k: int, p: int, dof: int
) -> None:
    """Normal member damages, for which Student's t interval is exact (conditionally on the
    controls, with them): over 4000 droppers, each its own ensemble of k members, the interval
    holds the true life in 95 % of them (+- 1.5 %; the Monte Carlo error is 0.34 %). The normal
    quantile 1.96 holds it in P(|t_dof| < 1.96) of them: 70 / 86 / 93 %."""
    rng = np.random.default_rng(11)
    droppers = 4000
    xi = rng.standard_normal((k, p))
    y = 1e-6 * (1.0 + (xi @ np.full(p, 0.1))[:, None] + 0.1 * rng.standard_normal((k, droppers)))
    damage = np.stack([y, np.zeros_like(y)], axis=-1)[None]  # the bottom end undamaged
    coverage, with_normal_quantile, nu = _coverage(damage, np.array([40_000.0]), [xi] if p else None)
    np.testing.assert_allclose(nu, dof, rtol=1e-12)
    assert abs(coverage - 0.95) < 0.015, coverage
    assert with_normal_quantile < 0.935, with_normal_quantile  # the test tells the two apart


def test_a_mix_combines_the_types_degrees_of_freedom_by_welch_satterthwaite() -> None:
    """Two types of 16 members, one with two controls (13 degrees of freedom), one without (15):
    the interval of their weighted sum still holds the true life in 95 % of 4000 ensembles (the
    normal quantile: 92 %); its degrees of freedom lie between the smallest type's and the sum of
    both (Satterthwaite)."""
    rng = np.random.default_rng(12)
    k, droppers = 16, 4000
    xi = rng.standard_normal((k, 2))
    a = 1e-6 * (1.0 + xi @ np.array([0.1, 0.08]) + 0.12 * rng.standard_normal((droppers, k))).T
    b = 1e-6 * (1.0 + 0.1 * rng.standard_normal((k, droppers)))
    damage = np.stack([np.stack([a, np.zeros_like(a)], -1), np.stack([b, np.zeros_like(b)], -1)])
    n = np.array([30_000.0, 10_000.0])
    coverage, with_normal_quantile, nu = _coverage(damage, n, [xi, np.zeros((k, 0))])
    assert abs(coverage - 0.95) < 0.015, coverage
    assert with_normal_quantile < 0.935, with_normal_quantile
    assert np.all((nu >= 13) & (nu <= 28))
    # the formula itself: equal weights and degrees of freedom add them; one weight alone keeps its own
    np.testing.assert_allclose(combined_degrees_of_freedom(np.array([[1.0], [1.0]]), np.array([10, 10])), [20.0])
    np.testing.assert_allclose(combined_degrees_of_freedom(np.array([[2.0], [0.0]]), np.array([7, 30])), [7.0])


@pytest.mark.parametrize("scale", [1e-170, 1e-85, 1e76, 1e150])
def test_the_statistics_scale_with_the_damages_whatever_their_size(scale: float) -> None:
    """Every statistic is linear (or invariant) in the damages' scale: at scales where squares or
    fourth powers of the damages would under- or overflow, the standard error, the degrees of
    freedom (Welch-Satterthwaite of two types, one with a control) and the interval are those at
    1e-6, scaled; with a power-of-two scale exactly so."""
    rng = np.random.default_rng(3)
    k = 6
    damage = np.zeros((2, k, 3, 2))
    damage[..., 0] = rng.lognormal(0.0, 0.5, (2, k, 3))
    controls = [rng.standard_normal((k, 1)), np.zeros((k, 0))]
    n = [3e4, 1e4]
    ref = ensemble_lives(1e-6 * damage, n, controls=controls, bootstrap=0)
    got = ensemble_lives(scale * damage, n, controls=controls, bootstrap=0)
    ratio = scale / 1e-6
    np.testing.assert_allclose(got.damage_per_year, ratio * ref.damage_per_year, rtol=1e-13)
    np.testing.assert_allclose(got.damage_per_year_se, ratio * ref.damage_per_year_se, rtol=1e-13)
    np.testing.assert_allclose(got.damage_per_year_dof, ref.damage_per_year_dof, rtol=1e-13)
    assert np.all(ref.damage_per_year_dof > 4.0)  # the two types combined: more than either alone
    np.testing.assert_allclose(got.life_years_ci95 * ratio, ref.life_years_ci95, rtol=1e-12)
    exact = ensemble_lives(2.0**-300 * damage, n, controls=controls, bootstrap=0)
    base = ensemble_lives(damage, n, controls=controls, bootstrap=0)
    assert np.array_equal(exact.damage_per_year_se, 2.0**-300 * base.damage_per_year_se)
    assert np.array_equal(exact.damage_per_year_dof, base.damage_per_year_dof)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_damages_at_the_top_of_the_float_range_give_no_infinite_life() -> None:
    """Member damages near the largest float (2^1023 and more): the statistics stay finite where
    their members are, and the life is 0 (the damage per year overflows), never inf, which would
    say no damage."""
    d = np.zeros((1, 3, 1, 2))
    d[0, :, 0, 0] = [1.0e308, 1.5e308, 1.7e308]
    res = ensemble_lives(d, [1.0], bootstrap=10)
    assert np.isfinite(res.damage_per_passage).all() and res.damage_per_passage[0, 0] == pytest.approx(1.4e308)
    assert res.life_years[0] < 1e-300 and res.prob_top[0] == 1.0


def test_a_paired_change_is_the_difference_of_the_means_with_the_members_differences_error() -> None:
    """Common random numbers: member k of both cases from the same draws, so the change's error is
    that of the members' differences, far below the two cases' errors combined where they move
    together; a change may be negative (the damage's fallback for a mean <= 0 is not applied)."""
    from fatigue.ensemble import paired_change

    rng = np.random.default_rng(11)
    k = 16
    base = members(rng, np.array([1e-6, 3e-6, 2e-7]), 1.0, k)[..., 0]  # (1, k, 3)
    faster = base * 1.05 + 1e-9 * rng.standard_normal(base.shape)  # the same passages, 5 % more
    slower = 0.9 * base
    n = np.array([40_000.0])
    change, se, dof = paired_change(faster, base, n)
    np.testing.assert_allclose(change, n[0] * (faster[0].mean(axis=0) - base[0].mean(axis=0)), rtol=1e-12)
    np.testing.assert_allclose(se, n[0] * (faster[0] - base[0]).std(axis=0, ddof=1) / math.sqrt(k), rtol=1e-12)
    assert np.all(dof == k - 1)
    own = [ensemble_lives(np.stack([x, x], axis=-1), n, bootstrap=0).damage_per_year_se for x in (faster, base)]
    assert np.all(se < 0.1 * np.hypot(*own))  # the paired error is a small part of the unpaired one
    down, _, _ = paired_change(slower, base, n)
    np.testing.assert_allclose(down, -0.1 * n[0] * base[0].mean(axis=0), rtol=1e-12)
    # with a control the change follows: exactly linear in it, the change is its intercept, error ~0
    z = rng.standard_normal(k)
    linear = base + 1e-7 * z[None, :, None]
    change_c, se_c, dof_c = paired_change(linear, base, n, controls=[z[:, None]])
    np.testing.assert_allclose(change_c, 0.0, atol=1e-18)
    # a negative change whose members' plain mean is positive (the controls' draws lopsided) is the
    # regression's: a damage's fallback to the plain mean (it cannot be negative) is not applied
    lopsided = np.abs(z) + 0.2
    shifted = base + (-1e-8 + 1e-7 * lopsided)[None, :, None]
    assert np.all((shifted - base)[0].mean(axis=0) > 0)
    down_c, _, _ = paired_change(shifted, base, n, controls=[lopsided[:, None] - 0.0])
    np.testing.assert_allclose(down_c, n[0] * -1e-8, rtol=1e-6)
    with pytest.raises(ValueError, match=r"^damage, reference: must be two"):
        paired_change(base[:, :, :1], base, n)
    with pytest.raises(ValueError, match=r"^damage: a change needs at least 2 members"):
        paired_change(base[:, :1], base[:, :1], n)
    with pytest.raises(ValueError, match=r"^passages_per_year"):
        paired_change(base, base, [-1.0])
    with pytest.raises(ValueError, match=r"^controls: type 0 must have one row per member"):
        paired_change(base, base, n, controls=[z[:3, None]])
    assert np.all(se_c < 1e-15) and dof_c == pytest.approx(np.full(3, k - 2.0))
