"""Lives from ensembles of passages: expected damage, its standard error, member lives, ranking
probabilities and remaining life (docs/lives.md).

A traffic mix has train types t = 1..T with n_t passages a year; each type is simulated as K
passages (members k) whose inputs are drawn from the type's scatter. For every dropper j (and
each of its two end fittings) the members give damages D[t, k, j] per passage. Then

    expected damage per passage of type t   d_t = mean_k D[t, k, j]  (with control variates:
                                            :func:`mean_and_se`), standard error SE_t
    expected damage per year                Y   = sum_t n_t d_t
    its standard error                      SE  = sqrt(sum_t n_t^2 SE_t^2)
    life (from the mean)                    L   = 1 / (gamma_life Y)
    its 95 % interval                       1 / (gamma_life (Y +- t SE)), t Student's 97.5 %
                                            quantile at the SE's degrees of freedom
    member life                             L_k = 1 / (gamma_life sum_t n_t D[t, k, j])
    single passages' P10 / P90              1 / sum_t (1 / P_t), P_t the percentile over k of
                                            1 / (gamma_life n_t D[t, k, j])

The member lives are the lives of a line on which every passage of each type were its member
k. The P10 / P90 show how much one passage scatters (the life if every passage of each type
were like that type's 10 % worst, or best; the types' members are not paired, so splitting a
type or reordering the types leaves them), the standard error how well K members fix the mean.
The probability of a dropper being among the most critical is the share of
bootstrap resamples of the members (per type, with replacement, from a seed) in which its
expected damage ranks among the first ``top`` of those that do damage (droppers tied at the last
place share it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import stdtrit

from ._validation import check_at_least, check_finite

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = [
    "EnsembleLives",
    "RemainingLife",
    "combined_degrees_of_freedom",
    "ensemble_lives",
    "mean_and_se",
    "mean_se_dof",
    "paired_change",
    "remaining_life",
    "single_passage_lives",
    "top_share",
]


@dataclass(frozen=True, eq=False)
class EnsembleLives:
    """Per dropper (axis 0 of every array): the ensemble's statistics at the critical end."""

    critical_end: NDArray[np.int64]
    """Index of the end fitting with the larger expected damage per year."""
    damage_per_passage: FloatArray
    """(types, droppers) expected damage per passage of each type, d_t."""
    damage_per_passage_se: FloatArray
    """(types, droppers) its standard error SE_t (:func:`mean_and_se`)."""
    damage_per_year: FloatArray
    """Expected damage per year, Y = sum_t n_t d_t."""
    damage_per_year_se: FloatArray
    """Its standard error, SE = sqrt(sum_t n_t^2 SE_t^2)."""
    damage_per_year_dof: FloatArray
    """The degrees of freedom of SE (:func:`combined_degrees_of_freedom` of the types'
    :func:`mean_se_dof`): those of the 95 % interval's Student-t quantile."""
    life_years: FloatArray
    """1 / (gamma_life Y); inf for no damage."""
    life_years_ci95: FloatArray
    """(droppers, 2): the life at Y + t SE and at Y - t SE (inf where that is <= 0), t the 97.5 %
    quantile of Student's t at ``damage_per_year_dof`` degrees of freedom (1.96 for many members,
    2.16 for 16 members with two controls, 12.7 for two members)."""
    member_life_years: FloatArray
    """(members, droppers) L_k."""
    life_years_p10: FloatArray
    life_years_p90: FloatArray
    prob_top: FloatArray
    """Probability of being among the ``top`` most damaged of the eligible droppers that do
    damage in a resample (0 for the others; where droppers tie at the last place, each gets its
    share of it), from ``bootstrap`` resamples of the members (NaN for ``bootstrap=0``)."""
    top: int
    bootstrap: int
    members: int


def _life(damage_per_year: FloatArray, gamma: float) -> FloatArray:
    with np.errstate(divide="ignore"):
        return np.where(damage_per_year > 0, 1.0 / (gamma * np.maximum(damage_per_year, 1e-300)), math.inf)


def _unit(peak: FloatArray) -> FloatArray:
    """A power of two near each ``peak`` (1 where it is 0): dividing by it and multiplying back
    is exact, so statistics of values divided by it are today's to the bit wherever their squares
    and fourth powers were floats, and stay floats where they were not."""
    return np.where(peak > 0.0, np.ldexp(0.5, np.frexp(peak)[1]), 1.0)  # 2^(e-1) <= peak: finite


def _regresses(members: int, p: int) -> bool:
    """Whether :func:`mean_and_se` regresses on the p controls (it needs p + 3 members or more)."""
    return p > 0 and members >= p + 3


def combined_degrees_of_freedom(weighted_se: FloatArray, dof: ArrayLike) -> FloatArray:
    """Welch-Satterthwaite degrees of freedom of SE = sqrt(sum_t w_t^2), w_t = n_t SE_t
    (``weighted_se`` (types, droppers), ``dof`` (types,) or (types, droppers)): (sum_t w_t^2)^2 /
    sum_t (w_t^4 / nu_t) (Satterthwaite, Biometrics Bulletin 2, 1946). One type: its own nu; where
    every w_t is 0, the smallest nu_t (the interval is a point there anyway)."""
    w = np.asarray(weighted_se, dtype=float)
    w2 = (w / _unit(np.abs(w).max(axis=0))) ** 2  # nu is unchanged; its 4th powers stay floats
    nu = np.asarray(dof, dtype=float)
    if nu.ndim == 1:
        nu = nu.reshape(-1, *([1] * (w2.ndim - 1)))
    nu = np.broadcast_to(nu, w2.shape)
    num = np.sum(w2, axis=0) ** 2
    den = np.sum(w2**2 / nu, axis=0)  # nu_t >= 1 (at least 2 members)
    return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.min(nu, axis=0))


def mean_and_se(y: FloatArray, controls: FloatArray | None) -> tuple[FloatArray, FloatArray]:
    """Mean of members ``y`` (members, droppers) and its standard error: :func:`mean_se_dof`
    without the degrees of freedom."""
    mu, se, _ = mean_se_dof(y, controls)
    return mu, se


def mean_se_dof(
    y: FloatArray, controls: FloatArray | None, *, nonnegative: bool = True
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Mean of members ``y`` (members, droppers), its standard error and the error's degrees of
    freedom, with control variates.

    ``controls`` (members, p): inputs of the members whose mean is known to be zero (standard
    normal draws of the speed and the static forces). The damage is regressed on them, y_k =
    mu + beta . xi_k + e_k (least squares), and mu is the estimate: the part of the members'
    scatter that follows the controls (a fast member does more damage) then no longer enters the
    mean's error, because the controls' own sample mean is known to be off its true value (zero).
    The standard error is that of the intercept, sqrt(s^2 [(X^T X)^-1]_00) with s^2 = RSS / (K - 1
    - p). Unbiased when y is linear in the controls, consistent otherwise (Glasserman, Monte
    Carlo Methods in Financial Engineering, 2004, sec. 4.1), with K - 1 - p degrees of freedom.
    The plain mean and std / sqrt(K), with K - 1, where the regression cannot be used: without
    controls, with fewer than p + 3 members, controls of rank below p (a bootstrap resample
    repeating members), and for each dropper whose regression estimate is <= 0 although its
    plain mean is not (a damage cannot be negative: few members did damage and the controls'
    draws are lopsided, so the straight line is a poor model there); ``nonnegative=False`` (a
    change of damage, which may be negative) keeps the regression there.
    """
    k = y.shape[0]
    p = 0 if controls is None else controls.shape[1]
    # each dropper's members divided by a power of two near their largest, so that squares neither
    # under- nor overflow whatever the damages' scale (every statistic here is linear in y's scale)
    scale = _unit(np.abs(y).max(axis=0))
    y = y / scale
    mu, se, nu = _mean_se_dof_scaled(y, controls, k, p, nonnegative)
    return mu * scale, se * scale, nu


def _mean_se_dof_scaled(
    y: FloatArray, controls: FloatArray | None, k: int, p: int, nonnegative: bool = True
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`mean_se_dof` of members of order 1."""
    plain = y.mean(axis=0), y.std(axis=0, ddof=1) / math.sqrt(k), np.full(y.shape[1:], float(k - 1))
    if not _regresses(k, p):
        return plain
    assert controls is not None
    x = np.concatenate([np.ones((k, 1)), controls], axis=1)
    if np.linalg.matrix_rank(x) < p + 1:
        return plain
    xtx_inv = np.linalg.pinv(x.T @ x)
    beta = xtx_inv @ (x.T @ y)
    resid = y - x @ beta
    s2 = np.sum(resid**2, axis=0) / (k - 1 - p)
    mu, se = beta[0], np.sqrt(s2 * xtx_inv[0, 0])
    off = (mu <= 0.0) & (plain[0] > 0.0) & nonnegative
    return (
        np.where(off, plain[0], mu),
        np.where(off, plain[1], se),
        np.where(off, plain[2], float(k - 1 - p)),
    )


def paired_change(
    damage: ArrayLike,
    reference: ArrayLike,
    passages_per_year: ArrayLike,
    *,
    controls: Sequence[ArrayLike] | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Change of the expected damage per year from ``reference`` to ``damage`` (each (types,
    members, droppers) per passage, member k of both drawn from the same random numbers: common
    random numbers), its standard error and degrees of freedom, from the members' differences:
    per type :func:`mean_se_dof` of D_tk - D0_tk (``controls`` as in :func:`ensemble_lives`,
    the change allowed to be negative), summed as Y is (SE = sqrt(sum_t n_t^2 SE_t^2), the
    degrees of freedom by Welch-Satterthwaite). Where the members' differences scatter less than
    each case's own damage, this error is smaller than the two cases' errors combined."""
    a, b = np.asarray(damage, dtype=float), np.asarray(reference, dtype=float)
    if a.ndim != 3 or a.shape != b.shape:
        raise ValueError(f"damage, reference: must be two (types, members, droppers) arrays, got {a.shape}, {b.shape}")
    if a.shape[1] < 2:
        raise ValueError(f"damage: a change needs at least 2 members for its error, got {a.shape[1]}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError("damage, reference: must be finite")
    d = a - b
    n = np.asarray(passages_per_year, dtype=float)
    if n.shape != (d.shape[0],) or not np.all(np.isfinite(n)) or np.any(n <= 0):
        raise ValueError(f"passages_per_year: must be {d.shape[0]} finite numbers > 0, got {n!r}")
    if controls is not None and len(controls) != d.shape[0]:
        raise ValueError(f"controls: must be {d.shape[0]} arrays, one per type, got {len(controls)}")
    change = np.zeros(d.shape[2])
    weighted, dofs = [], []
    for t in range(d.shape[0]):
        c = None if controls is None else np.asarray(controls[t], dtype=float)
        if c is not None and c.size and c.shape[0] != d.shape[1]:
            raise ValueError(f"controls: type {t} must have one row per member ({d.shape[1]}), got {c.shape}")
        c = None if c is None else c.reshape(d.shape[1], -1)
        mu, se, nu = mean_se_dof(d[t], c if c is not None and c.size else None, nonnegative=False)
        change = change + n[t] * mu
        weighted.append(n[t] * se)
        dofs.append(nu)
    w = np.array(weighted)
    return change, np.sqrt(np.sum(w**2, axis=0)), combined_degrees_of_freedom(w, np.array(dofs))


MAX_BOOTSTRAP = 100_000
"""The most bootstrap resamples (each a pass over the members of every type): 2000 by default;
10^9 was accepted and ran until stopped."""


def ensemble_lives(
    damage: ArrayLike,
    passages_per_year: ArrayLike,
    *,
    controls: Sequence[ArrayLike] | None = None,
    safety_factor_life: float = 1.0,
    eligible: ArrayLike | None = None,
    top: int = 5,
    bootstrap: int = 2000,
    seed: int = 0,
) -> EnsembleLives:
    """Statistics of member damages ``damage`` (types, members, droppers, ends) per passage.

    ``passages_per_year`` (types,): n_t. ``controls``: per type, (members, p_t) the members'
    standard normal input draws, used as control variates (:func:`mean_and_se`). ``eligible``
    (droppers,) bool: which droppers may be ranked among the most critical (default all).
    Deterministic for a given ``seed``.
    """
    d = np.asarray(damage, dtype=float)
    if d.ndim != 4 or d.shape[3] != 2:
        raise ValueError(f"damage: must have shape (types, members, droppers, 2 ends), got {d.shape}")
    n_types, k, n_drop, _ = d.shape
    if k < 2:
        raise ValueError(f"damage: an ensemble needs at least 2 members for its spread, got {k}")
    if not np.all(np.isfinite(d)) or np.any(d < 0):
        raise ValueError("damage: must be finite and >= 0")
    n = np.asarray(passages_per_year, dtype=float)
    if n.shape != (n_types,) or not np.all(np.isfinite(n)) or np.any(n <= 0):
        raise ValueError(f"passages_per_year: must be {n_types} finite numbers > 0, got {n!r}")
    xi: list[FloatArray] | None = None
    if controls is not None:
        arrays = [np.asarray(c, dtype=float) for c in controls]
        shaped = len(arrays) == n_types and all(c.size == 0 or (c.ndim in (1, 2) and c.shape[0] == k) for c in arrays)
        if not shaped or not all(np.all(np.isfinite(c)) for c in arrays):
            raise ValueError(
                f"controls: must be {n_types} finite arrays of shape ({k},) or ({k}, p), one row per member, "
                f"got shapes {[c.shape for c in arrays]}"
            )
        xi = [c.reshape(k, -1) if c.size else np.zeros((k, 0)) for c in arrays]
    gamma = check_at_least("safety_factor_life", safety_factor_life, 1.0)
    for name, value, least, most in (("top", top, 1, 10**9), ("bootstrap", bootstrap, 0, MAX_BOOTSTRAP)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or not least <= value <= most:
            raise ValueError(f"{name}: must be an integer in [{least}, {most}], got {value!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed: must be an integer >= 0, got {seed!r}")
    top, bootstrap = int(top), int(bootstrap)
    ok = np.ones(n_drop, dtype=bool) if eligible is None else np.asarray(eligible, dtype=bool)
    if ok.shape != (n_drop,):
        raise ValueError(f"eligible: must have shape ({n_drop},), got {ok.shape}")

    def estimate(sample: FloatArray, t: int, rows: IntArray | None = None) -> tuple[FloatArray, ...]:
        c = None if xi is None else (xi[t] if rows is None else xi[t][rows])
        flat = sample.reshape(sample.shape[0], -1)
        mu, se, nu = mean_se_dof(flat, c)
        return tuple(v.reshape(sample.shape[1:]) for v in (np.maximum(mu, 0.0), se, nu))

    both_ends = [estimate(d[t], t) for t in range(n_types)]  # (droppers, ends) mean, SE, dof
    year_e = np.zeros((n_drop, 2))
    for t in range(n_types):
        year_e = year_e + n[t] * both_ends[t][0]
    end = np.argmax(year_e, axis=1)
    pick = np.arange(n_drop)
    dc = d[:, :, pick, end]  # (types, members, droppers) at the critical end
    per_passage = np.array([mu[pick, end] for mu, _, _ in both_ends])
    per_passage_se = np.array([se[pick, end] for _, se, _ in both_ends])
    dof_t = np.array([nu[pick, end] for _, _, nu in both_ends])
    # sums written out in the order of the types, so that a mix is exactly the sum of its parts
    per_year = np.zeros(n_drop)
    weighted_se = n[:, None] * per_passage_se
    unit = _unit(weighted_se.max(axis=0))  # the sum of squares of order 1, whatever the scale
    var_year = np.zeros(n_drop)
    for t in range(n_types):
        per_year = per_year + n[t] * per_passage[t]
        var_year = var_year + (weighted_se[t] / unit) ** 2
    per_year_se = unit * np.sqrt(var_year)
    dof = combined_degrees_of_freedom(weighted_se, dof_t)
    t_975 = stdtrit(dof, 0.975)
    life = _life(per_year, gamma)
    ci = np.stack([_life(per_year + t_975 * per_year_se, gamma), _life(per_year - t_975 * per_year_se, gamma)], axis=1)
    member_year = np.zeros((k, n_drop))
    for t in range(n_types):
        member_year = member_year + n[t] * dc[t]
    member_life = _life(member_year, gamma)
    p10, p90 = single_passage_lives([n[t] * dc[t] for t in range(n_types)], gamma)
    rng = np.random.default_rng(seed)
    counts = np.zeros(n_drop)
    eligible_idx = np.flatnonzero(ok)
    for _ in range(bootstrap):
        resampled = np.zeros(n_drop)
        for t in range(n_types):
            rows = np.asarray(rng.integers(0, k, size=k), dtype=np.int64)
            resampled += n[t] * estimate(dc[t, rows], t, rows)[0]
        counts[eligible_idx] += top_share(resampled[eligible_idx], top)
    return EnsembleLives(
        critical_end=end.astype(np.int64),
        damage_per_passage=per_passage,
        damage_per_passage_se=per_passage_se,
        damage_per_year=per_year,
        damage_per_year_se=per_year_se,
        damage_per_year_dof=dof,
        life_years=life,
        life_years_ci95=ci,
        member_life_years=member_life,
        life_years_p10=p10,
        life_years_p90=p90,
        prob_top=counts / bootstrap if bootstrap else np.full(n_drop, math.nan),
        top=top,
        bootstrap=bootstrap,
        members=k,
    )


def single_passage_lives(type_damage_per_year: Sequence[FloatArray], gamma: float) -> tuple[FloatArray, FloatArray]:
    """P10 and P90 of single passages from each type's (members, droppers) n_t D_tk: per type
    the percentiles of its members' lives 1 / (gamma n_t D_tk), combined as rates,
    P = 1 / sum_t (1 / P_t): the life if every passage of each type were like that type's 10 %
    worst (P10) or best (P90). The members of different types are not paired, so the same traffic
    split into more types, or its types in another order, has the same spread. One type: its
    members' percentiles."""
    per_type = [_percentiles_with_inf(_life(y, gamma), (10.0, 90.0)) for y in type_damage_per_year]
    if len(per_type) == 1:
        return per_type[0][0], per_type[0][1]
    combined = []
    for level in range(2):
        rate = np.zeros(per_type[0][level].shape)
        for lives in per_type:
            rate = rate + 1.0 / lives[level]  # 1 / inf = 0: a type without damage adds none
        combined.append(_life(rate, 1.0))
    return combined[0], combined[1]


def top_share(damage: FloatArray, top: int) -> FloatArray:
    """Each entry's share of being among the ``top`` largest of ``damage`` that are > 0: 1 above
    the last place, 0 below it and for no damage, and the last places' share of ``top`` split
    equally among the entries tied there (so the shares sum to min(top, entries > 0))."""
    out = np.zeros(damage.size)
    positive = damage > 0.0
    if np.count_nonzero(positive) <= top:
        out[positive] = 1.0
        return out
    last = np.partition(damage, damage.size - top)[damage.size - top]  # the top-th largest
    above, tied = damage > last, damage == last
    out[above] = 1.0
    out[tied] = (top - np.count_nonzero(above)) / np.count_nonzero(tied)
    return out


def _percentiles_with_inf(values: FloatArray, q: tuple[float, ...]) -> tuple[FloatArray, ...]:
    """numpy's (linear) percentiles over axis 0 of values that may be ``inf``: where a percentile
    falls exactly on a finite order statistic next to an infinite one it is that statistic (numpy
    gives inf * 0 = NaN there), and between a finite and an infinite one it is inf."""
    with np.errstate(invalid="ignore"):
        out = np.percentile(values, list(q), axis=0)
    ordered = np.sort(values, axis=0)
    result = []
    for level, row in zip(q, out, strict=True):
        h = (values.shape[0] - 1) * level / 100.0
        exact = ordered[int(h)] if h == int(h) else np.full(row.shape, math.inf)
        result.append(np.where(np.isnan(row), exact, row))
    return tuple(result)


@dataclass(frozen=True, eq=False)
class RemainingLife:
    """Per dropper: damage consumed so far, what is left, and when it runs out."""

    consumed_damage: FloatArray
    """Miner damage consumed (with the load factor, without the life factor)."""
    allowed_damage: float
    """1 / gamma_life: the damage at which the dropper is due."""
    remaining_years: FloatArray
    """(allowed - consumed) / Y, 0 when already due, inf without damage."""
    due_year: FloatArray | None
    """reference_year + remaining_years (None without a reference year)."""


def remaining_life(
    damage_per_year: ArrayLike,
    *,
    years_in_service: float = 0.0,
    consumed_damage: ArrayLike | None = None,
    safety_factor_life: float = 1.0,
    reference_year: float | None = None,
) -> RemainingLife:
    """Remaining life after ``years_in_service`` under the same traffic, or after a given
    ``consumed_damage`` per dropper (NaN entries: from the years in service)."""
    y = np.asarray(damage_per_year, dtype=float)
    if y.ndim != 1 or not np.all(np.isfinite(y)) or np.any(y < 0):
        raise ValueError("damage_per_year: must be a 1-D array of finite numbers >= 0")
    years = check_finite("years_in_service", years_in_service)
    if years < 0:
        raise ValueError(f"years_in_service: must be a finite number >= 0, got {years_in_service!r}")
    gamma = check_at_least("safety_factor_life", safety_factor_life, 1.0)
    consumed = years * y
    if consumed_damage is not None:
        given = np.asarray(consumed_damage, dtype=float)
        if given.shape != y.shape:
            raise ValueError(f"consumed_damage: must have shape {y.shape}, got {given.shape}")
        if np.any(given[~np.isnan(given)] < 0) or np.any(np.isinf(given)):
            raise ValueError("consumed_damage: must be finite numbers >= 0 (NaN: from the years in service)")
        consumed = np.where(np.isnan(given), consumed, given)
    allowed = 1.0 / gamma
    left = np.maximum(allowed - consumed, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        remaining = np.where(y > 0, left / np.maximum(y, 1e-300), np.where(left > 0, math.inf, 0.0))
    due = None
    if reference_year is not None:
        ref = check_finite("reference_year", reference_year)
        due = ref + remaining
    return RemainingLife(consumed, allowed, remaining, due)
