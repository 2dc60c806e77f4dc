"""Ensemble statistics: expected damage, standard errors, lives, ranking probability, remaining life."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fatigue.ensemble import ensemble_lives, mean_and_se, remaining_life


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


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"damage": np.ones((1, 1, 3, 2))}, "damage"),
        ({"damage": -np.ones((1, 4, 3, 2))}, "damage"),
        ({"damage": np.full((1, 4, 3, 2), np.nan)}, "damage"),
        ({"damage": np.ones((4, 3, 2))}, "damage"),
        ({"passages_per_year": [0.0]}, "passages_per_year"),
        ({"passages_per_year": [1.0, 2.0]}, "passages_per_year"),
        ({"safety_factor_life": 0.5}, "safety_factor_life"),
        ({"eligible": [True]}, "eligible"),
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
