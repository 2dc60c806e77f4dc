"""The ensemble studies behind docs/lives.md: along the line, seeds, precision against K, the
ambient sideways amplitude.

    python scripts/lives_study.py along  [--spans 30] [--members 16]  # ~2.5 min (2 cores)
    python scripts/lives_study.py seeds  [--members 16]               # two seeds, reference line
    python scripts/lives_study.py precision                           # K = 4, 8, 16, 32
    python scripts/lives_study.py ambient                             # 0.3, 1, 3 mm
    python scripts/lives_study.py all --out docs/img

The members of every run are kept under ``--cache`` (default /tmp/dropperlife-lives), so a second
call with the same inputs only redoes the statistics. All runs: the EN 50318 line (10 spans, or
extended), one EN 50318 pantograph at 300 km/h (speed sigma 2 km/h), 120 trains a day, the
illustrative load curve.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import pickle
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fatigue import preset_curve
from models.assessment import (
    Assessment,
    AssessmentResult,
    Ensemble,
    FatigueSetup,
    TrainType,
    assess,
    member_draws,
    summarise,
)
from models.pantograph import Train
from models.presets import EN50318_LINE, EN50318_PANTOGRAPH


def assessment(
    spans: int = 10, members: int = 16, seed: int = 0, ambient_m: float = 1e-3, speed_kmh: float = 300.0
) -> Assessment:
    line = dataclasses.replace(EN50318_LINE, n_spans=spans)
    train = TrainType("EN 50318 pantograph", Train.single(speed_kmh / 3.6, EN50318_PANTOGRAPH), 120.0)
    return Assessment(
        line=line,
        traffic=(train,),
        fatigue=FatigueSetup(preset_curve("illustrative-dropper-load-k5")),
        ensemble=Ensemble(members=members, seed=seed, ambient_sideways_m=ambient_m),
    )


def run(a: Assessment, cache: Path, workers: int) -> AssessmentResult:
    """assess(a), its members kept on disk (keyed by the assessment)."""
    key = hashlib.sha256(repr(a).encode()).hexdigest()[:16]
    path = cache / f"{key}.pkl"
    if path.exists():
        members = pickle.loads(path.read_bytes())
        for t, row in enumerate(members):  # members kept before the controls were: redraw them
            for m in row:
                if "controls" not in m.__dict__:
                    object.__setattr__(m, "controls", member_draws(a, t, m.member).controls)
        return summarise(a, members)
    t0 = time.perf_counter()
    result = assess(a, workers=workers)
    print(
        f"  ran {a.ensemble.members} members of {a.line.n_spans} spans in {time.perf_counter() - t0:.0f} s", flush=True
    )
    cache.mkdir(parents=True, exist_ok=True)
    stripped = [[dataclasses.replace(m, histories=None) for m in row] for row in result.members]
    path.write_bytes(pickle.dumps(stripped))
    return result


def per_position(r: AssessmentResult) -> tuple[np.ndarray, np.ndarray]:
    """(spans, k) expected damage per passage and its standard error."""
    per_span = len(r.assessment.line.dropper_positions_m)
    n = r.assessment.line.n_spans
    mean = r.lives.damage_per_passage[0].reshape(n, per_span)
    se = r.lives.damage_per_passage_se[0].reshape(n, per_span)
    return mean, se


def twin_scores(mean: np.ndarray, se: np.ndarray) -> np.ndarray:
    """(spans, k): each dropper's expected damage against the weighted mean of its twins (the
    same position k in the other spans given), in standard errors of the difference."""
    w = 1.0 / se**2
    pooled = (w * mean).sum(axis=0) / w.sum(axis=0)
    pooled_se = 1.0 / np.sqrt(w.sum(axis=0))
    return np.asarray((mean - pooled) / np.sqrt(np.maximum(se**2 - pooled_se**2, 1e-300)))


def along(args: argparse.Namespace) -> None:
    a = assessment(spans=args.spans, members=args.members, speed_kmh=args.speed)
    r = run(a, args.cache, args.workers)
    mean, se = per_position(r)
    n, per_span = mean.shape
    print(f"\nalong the line: {n} spans, {args.speed:g} km/h, {args.members} passages, damage / passage x 1e6 (+- SE)")
    header = "span " + " ".join(f"{'k=' + str(k + 1):>12s}" for k in range(per_span))
    print(header)
    for s in range(n):
        print(f"{s + 1:4d} " + " ".join(f"{1e6 * mean[s, k]:6.2f}+-{1e6 * se[s, k]:4.2f}" for k in range(per_span)))
    print("\nmarkdown (damage per passage x 1e6, +- standard error):")
    print("| span | " + " | ".join(f"k = {k + 1}" for k in range(per_span)) + " |")
    print("|---|" + "---|" * per_span)
    for s in range(n):
        print(
            f"| {s + 1} | "
            + " | ".join(f"{1e6 * mean[s, k]:.2f} ± {1e6 * se[s, k]:.2f}" for k in range(per_span))
            + " |"
        )
    print("\ntwins against their pooled mean (spans run_in + 1 .. n - run_out):")
    for run_in in (8, 10, 11, 12):
        for run_out in (1, 2, 3):
            z = twin_scores(mean[run_in : n - run_out], se[run_in : n - run_out])
            print(f"  run-in {run_in:2d}, run-out {run_out}: spans {run_in + 1}-{n - run_out}: {np.sum(np.abs(z) > 3)} "
                  f"of {z.size} beyond 3 SE (largest {np.abs(z).max():.2f}), {np.sum(np.abs(z) > 2)} beyond 2 SE "
                  f"(a normal error: {0.0455 * z.size:.1f})")  # fmt: skip
    if args.out is not None:
        figure_along(mean, se, args.out / f"lives_along_{n}_spans_{args.speed:.0f}.png", args.members, args.speed)


def figure_along(mean: np.ndarray, se: np.ndarray, path: Path, members: int, speed_kmh: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n, per_span = mean.shape
    spans = np.arange(1, n + 1)
    fig, axs = plt.subplots(3, 3, figsize=(11, 7.5), sharex=True)
    for k in range(per_span):
        ax = axs.flat[k]
        ax.errorbar(spans, 1e6 * mean[:, k], yerr=1e6 * 3 * se[:, k], fmt="o", ms=3, lw=0.8, capsize=1.5)
        ax.set_title(f"position k = {k + 1}", fontsize=9)
        ax.grid(alpha=0.3)
        if k % 3 == 0:
            ax.set_ylabel("damage / passage x 1e6")
        if k >= 6:
            ax.set_xlabel("span")
    fig.suptitle(
        f"Expected damage per passage along the EN 50318 line extended to {n} spans, {speed_kmh:g} km/h "
        f"({members} passages; bars: 3 standard errors)",
        fontsize=10,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    print(f"wrote {path}")


def compare(r1: AssessmentResult, r2: AssessmentResult) -> dict[str, float]:
    d1, d2 = r1.lives.damage_per_year, r2.lives.damage_per_year
    s = np.sqrt(r1.lives.damage_per_year_se**2 + r2.lives.damage_per_year_se**2)
    z = np.abs(d1 - d2) / s
    top1, top2 = set(r1.critical[:5].tolist()), set(r2.critical[:5].tolist())
    return {
        "within_2se_pct": 100.0 * float(np.mean(z <= 2.0)),
        "beyond_4se": float(np.sum(z > 4.0)),
        "max_z": float(z.max()),
        "total_ratio": float(d2.sum() / d1.sum()),
        "common_top5": float(len(top1 & top2)),
    }


def seeds(args: argparse.Namespace) -> None:
    r1 = run(assessment(members=args.members, seed=0), args.cache, args.workers)
    r2 = run(assessment(members=args.members, seed=1), args.cache, args.workers)
    c = compare(r1, r2)
    print(f"\ntwo seeds, {args.members} passages each, reference line (90 droppers):")
    print(f"  expected damage within 2 combined SE: {c['within_2se_pct']:.0f} % of droppers; beyond 4 SE: "
          f"{c['beyond_4se']:.0f} (largest {c['max_z']:.2f}); total damage ratio {c['total_ratio']:.3f}")  # fmt: skip
    print(f"  the five most critical (outside run-in/out): {[r1.ids[j] for j in r1.critical[:5]]} and "
          f"{[r2.ids[j] for j in r2.critical[:5]]}: {c['common_top5']:.0f} in common")  # fmt: skip
    for r, name in ((r1, "seed 0"), (r2, "seed 1")):
        top = r.critical[:5]
        rel = r.lives.damage_per_year_se[top] / r.lives.damage_per_year[top]
        print(f"  {name}: SE of the top five's expected damage {', '.join(f'{100 * x:.1f} %' for x in rel)}")


def precision(args: argparse.Namespace) -> None:
    big = run(assessment(members=32), args.cache, args.workers)
    print("\nprecision against K (the first K members of a 32-member ensemble), reference line:")
    print(f"{'K':>4s} {'top-5 SE (max / mean) [%]':>30s} {'x sqrt(K)':>10s} {'top five':>40s}")
    for k in (4, 8, 16, 32):
        r = summarise(
            dataclasses.replace(big.assessment, ensemble=Ensemble(members=k)), [row[:k] for row in big.members]
        )
        top = r.critical[:5]
        rel = r.lives.damage_per_year_se[top] / r.lives.damage_per_year[top]
        print(f"{k:4d} {100 * rel.max():14.1f} / {100 * rel.mean():5.1f} {100 * rel.mean() * np.sqrt(k):10.1f} "
              f"{[r.ids[j] for j in top]!s:>40s}")  # fmt: skip
    # every dropper: the median relative SE falls as 1 / sqrt(K)
    for k in (4, 8, 16, 32):
        r = summarise(
            dataclasses.replace(big.assessment, ensemble=Ensemble(members=k)), [row[:k] for row in big.members]
        )
        rel = r.lives.damage_per_year_se / r.lives.damage_per_year
        print(f"  K = {k:2d}: median relative SE over the 90 droppers {100 * np.median(rel):.2f} %, "
              f"x sqrt(K) = {100 * np.median(rel) * np.sqrt(k):.1f} %")  # fmt: skip


def ambient(args: argparse.Namespace) -> None:
    runs = {
        mm: run(assessment(members=args.members, ambient_m=mm * 1e-3), args.cache, args.workers)
        for mm in (0.3, 1.0, 3.0)
    }
    print(f"\nambient sideways RMS, {args.members} passages each (same seed):")
    for mm, r in runs.items():
        top = r.critical[:5]
        print(f"  {mm:3.1f} mm: total damage per year {r.lives.damage_per_year.sum():.4g}, "
              f"top five {[r.ids[j] for j in top]}, shortest life {r.lives.life_years[top[0]]:.2f} years")  # fmt: skip
    for lo, hi in ((0.3, 1.0), (1.0, 3.0)):
        c = compare(runs[lo], runs[hi])
        print(f"  {lo} vs {hi} mm: within 2 SE {c['within_2se_pct']:.0f} %, beyond 4 SE {c['beyond_4se']:.0f}, "
              f"total ratio {c['total_ratio']:.3f}, common top five {c['common_top5']:.0f}")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("study", choices=["along", "seeds", "precision", "ambient", "all"])
    parser.add_argument("--spans", type=int, default=30)
    parser.add_argument("--members", type=int, default=16)
    parser.add_argument("--speed", type=float, default=300.0, help="km/h (along)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--cache", type=Path, default=Path("/tmp/dropperlife-lives"))
    parser.add_argument("--out", type=Path, default=None, help="folder for the figure")
    args = parser.parse_args(argv)
    studies = {"along": along, "seeds": seeds, "precision": precision, "ambient": ambient}
    try:
        assessment(spans=args.spans, members=args.members, speed_kmh=args.speed)
    except ValueError as exc:  # the options as given, before any run
        parser.error(str(exc))
    for name in studies if args.study == "all" else [args.study]:
        studies[name](args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
