"""How good the life's 95 % interval is: its coverage on synthetic member damages (docs/lives.md,
*How good the interval is*).

Run from the repository root: ``python bench/interval_coverage.py [--ensembles 100000] [--seed 1]`` (about 90 s).

Calls :func:`fatigue.ensemble.ensemble_lives` on ensembles of K member damages per passage whose
true mean is 1e-6 (true life 100 years at 1e4 passages a year) and counts the share of ensembles
whose ``life_years_ci95`` holds the true life, without and with a control variate (a standard
normal input correlated with the log-damage at r = 0.7, as the speed is). Member damages:
lognormal of a given coefficient of variation (log-sd sqrt(ln(1 + CV^2))), or a share of members
without damage and the others lognormal. Without the control the ensembles are the droppers of
one call (independent); with it each call holds ``--per-call`` droppers that share one draw of
the control (the members' inputs are per member, not per dropper), over many calls, so the
coverage is the unconditional one. Also printed: where the misses fall (true life below the
interval's lower end, or above its upper end), the median over ensembles of the expected life
over the true life, and the share of intervals whose upper end is infinite.

Deterministic for a seed; the Monte Carlo error of a coverage near 0.95 is sqrt(0.95 0.05 / N),
0.07 points at the default N = 100 000 ensembles.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fatigue.ensemble import ensemble_lives

MEAN_DAMAGE = 1e-6
PASSAGES_PER_YEAR = 1e4
TRUE_LIFE_YEARS = 1.0 / (MEAN_DAMAGE * PASSAGES_PER_YEAR)
CONTROL_CORRELATION = 0.7
CASES: tuple[tuple[str, float, float], ...] = (
    ("lognormal, coefficient of variation 0.4 (the measured slack droppers)", 0.4, 0.0),
    ("lognormal, CV 0.53", 0.53, 0.0),
    ("lognormal, CV 1.3", 1.3, 0.0),
    ("lognormal, CV 2.9", 2.9, 0.0),
    ("30 % of the members without damage, the others lognormal CV 1.3", 1.3, 0.3),
)
MEMBERS = (4, 8, 16, 32)


def member_damages(
    rng: np.random.Generator, cv: float, zero_share: float, k: int, droppers: int, xi: np.ndarray | None
) -> np.ndarray:
    """(k, droppers) damages per passage of mean MEAN_DAMAGE; log-damage correlated with ``xi``
    (k,) at CONTROL_CORRELATION where given."""
    sigma = math.sqrt(math.log1p(cv * cv))
    z = rng.standard_normal((k, droppers))
    if xi is not None:
        r = CONTROL_CORRELATION
        z = r * xi[:, None] + math.sqrt(1.0 - r * r) * z
    mean_nonzero = MEAN_DAMAGE / (1.0 - zero_share)
    d = mean_nonzero * np.exp(sigma * z - 0.5 * sigma * sigma)
    if zero_share > 0.0:
        d = np.where(rng.random((k, droppers)) < zero_share, 0.0, d)
    return d


def score(damage: np.ndarray, controls: list[np.ndarray] | None) -> np.ndarray:
    """(droppers, 4): held, missed below, missed above, expected life / true life; the upper end's
    finiteness in a fifth column."""
    res = ensemble_lives(damage, [PASSAGES_PER_YEAR], controls=controls, bootstrap=0)
    lo, hi = res.life_years_ci95[:, 0], res.life_years_ci95[:, 1]
    return np.stack(
        [
            (lo <= TRUE_LIFE_YEARS) & (TRUE_LIFE_YEARS <= hi),
            TRUE_LIFE_YEARS < lo,
            TRUE_LIFE_YEARS > hi,
            res.life_years / TRUE_LIFE_YEARS,
            np.isinf(hi),
        ],
        axis=1,
    ).astype(float)


def cell(
    rng: np.random.Generator, cv: float, zero_share: float, k: int, ensembles: int, control: bool, per_call: int
) -> np.ndarray:
    """The ensembles' scores of one cell (:func:`score`)."""
    if not control:
        d = member_damages(rng, cv, zero_share, k, ensembles, None)
        return score(np.stack([d, np.zeros_like(d)], axis=-1)[None], None)
    parts = []
    for _ in range(math.ceil(ensembles / per_call)):
        xi = rng.standard_normal(k)
        d = member_damages(rng, cv, zero_share, k, per_call, xi)
        parts.append(score(np.stack([d, np.zeros_like(d)], axis=-1)[None], [xi[:, None]]))
    return np.concatenate(parts)[:ensembles]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ensembles", type=int, default=100_000, help="ensembles a cell")
    parser.add_argument("--per-call", type=int, default=10, help="ensembles sharing a control draw")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    n = args.ensembles
    print(
        f"coverage of the 95 % interval of the life, {n} ensembles a cell (Monte Carlo error "
        f"{100 * math.sqrt(0.95 * 0.05 / n):.2f} points), without / with the control (r = {CONTROL_CORRELATION})"
    )
    print("| member damages | " + " | ".join(f"K = {k}" for k in MEMBERS) + " |")
    print("|---|" + "---|" * len(MEMBERS))
    details: dict[tuple[str, int, bool], np.ndarray] = {}
    for name, cv, zero_share in CASES:
        row = []
        for k in MEMBERS:
            got = []
            for control in (False, True):
                s = cell(rng, cv, zero_share, k, n, control, args.per_call)
                details[name, k, control] = s
                got.append(100 * s[:, 0].mean())
            row.append(f"{got[0]:.1f} / {got[1]:.1f}")
        print(f"| {name} | " + " | ".join(row) + " |")
    print("misses with the control: true life below the lower end / above the upper end [%]")
    for name, _, _ in CASES:
        parts = []
        for k in MEMBERS:
            s = details[name, k, True]
            parts.append(f"K = {k}: {100 * s[:, 1].mean():.1f} / {100 * s[:, 2].mean():.1f}")
        print(f"  {name}: " + ", ".join(parts))
    print("median over ensembles of the expected life / the true life, without the control")
    for name, _, _ in CASES:
        print(f"  {name}: " + ", ".join(f"K = {k}: {np.median(details[name, k, False][:, 3]):.2f}" for k in MEMBERS))
    print("intervals whose upper end is infinite (the interval reaches zero damage), with the control [%]")
    for name, _, _ in CASES:
        print(f"  {name}: " + ", ".join(f"K = {k}: {100 * details[name, k, True][:, 4].mean():.1f}" for k in MEMBERS))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
