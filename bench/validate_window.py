"""Validation of the stepping window against the full line: the EN 50318 line extended to n spans
(default 30), one pantograph, window vs full, the differences printed.

Run from the repository root: ``python bench/validate_window.py [--spans 30] [--speeds 300 250]
[--behind 500] [--ahead 500] [--damage]`` (default lengths: the documented rule,
``models.dynamics.window_lengths_m``, at each speed).

Per speed (``--members K`` instead: K paired passages of the one-train assessment, full line and
window, and the change of every steady dropper's expected damage against its standard error):
contact-force mean and standard deviation (EN 50318 statistics, 20 Hz low-pass) over
spans 12 to n - 3 (the steady spans of docs/lives.md; the middle two of a line under 30 spans), the largest uplift
at the section's supports, the largest difference of any dropper's (FEM) force over the record
and, with ``--damage``, every dropper's damage per passage of the one-passage assessment
(``run_member``: multibody droppers, rainflow, the illustrative load curve): median and largest
relative change over the droppers outside the run-in and run-out spans.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fatigue import preset_curve
from models.assessment import Assessment, Ensemble, FatigueSetup, TrainType, edge_spans, run_member
from models.dynamics import SimulationSettings, simulate, window_lengths_m
from models.en50318 import evaluate
from models.pantograph import Train
from models.presets import EN50318_LINE, EN50318_PANTOGRAPH


def section(n_spans: int) -> tuple[float, float]:
    span = EN50318_LINE.span_length_m
    first, last = (12, n_spans - 3) if n_spans >= 30 else (n_spans // 2, n_spans // 2 + 1)
    return (first - 1) * span, last * span


def resolve(length_m: float | str | None, rule_m: float) -> float | None:
    """A window length as :func:`_length` parsed it: metres, None, or "rule" (the documented length)."""
    return rule_m if isinstance(length_m, str) else length_m


def metres(length_m: float | None) -> str:
    """A window length for the report (None: no edge on that side)."""
    return "no edge" if length_m is None else f"{length_m:.0f} m"


def compare(
    n_spans: int, kmh: float, behind: float | str | None, ahead: float | str | None, damage: bool, perturb: bool
) -> None:
    line = dataclasses.replace(EN50318_LINE, n_spans=n_spans)
    train = Train.single(kmh / 3.6, EN50318_PANTOGRAPH)
    rule_b, rule_a = window_lengths_m(line, train.speed_m_s)
    full_s = SimulationSettings()
    behind_m, ahead_m = resolve(behind, rule_b), resolve(ahead, rule_a)
    win_s = dataclasses.replace(full_s, window_behind_m=behind_m, window_ahead_m=ahead_m)
    if perturb:  # the yardstick: the full line against itself at the converged step (0.75 ms)
        win_s = dataclasses.replace(full_s, time_step_s=0.75e-3)
    sec = section(n_spans)
    out = {}
    for name, s in (("full", full_s), ("window", win_s)):
        t0 = time.perf_counter()
        r = simulate(line, train, s)
        out[name] = (r, evaluate(r, sec), time.perf_counter() - t0)
    (rf, ef, tf), (rw, ew, tw) = out["full"], out["window"]
    what = (
        "full line at a 0.75 ms step instead of the window"
        if perturb
        else f"window behind {metres(behind_m)} / ahead {metres(ahead_m)}"
    )
    print(f"{n_spans} spans, {kmh:g} km/h, {what}; section {sec} m")
    print(f"  catenary wall: full {tf:.2f} s, window {tw:.2f} s")
    for key in ("mean_n", "std_n", "stat_max_n", "stat_min_n", "uplift_max_mm"):
        a, b = getattr(ef, key), getattr(ew, key)
        print(f"  {key:14s} full {a:10.4f}  window {b:10.4f}  change {100 * (b - a) / abs(a):+8.4f} %")
    if rw.time_s.size == rf.time_s.size:
        df = np.abs(rw.dropper_force_n - rf.dropper_force_n)
        span = rf.dropper_span
        inner = (span > 11) & (span <= n_spans - 3)
        steady = f"{df[inner].max():.2f} N (spans 12-{n_spans - 3})" if inner.any() else "no steady spans (under 15)"
        print(
            f"  dropper FEM force, largest difference: {df.max():.2f} N (all), {steady}; "
            f"largest force {rf.dropper_force_n.max():.0f} N"
        )
    if rw.time_s.size == rf.time_s.size:
        dc = np.abs(rw.contact_force_n - rf.contact_force_n)
        print(f"  contact force, largest difference at any step: {np.nanmax(dc):.3f} N")
    if not damage:
        return
    members = {}
    for name, s in (("full", full_s), ("window", win_s)):
        a = Assessment(
            line=line,
            traffic=(TrainType("train", train, 120.0),),
            fatigue=FatigueSetup(preset_curve("illustrative-dropper-load-k5")),
            ensemble=Ensemble(members=2),
            settings=s,
        )
        t0 = time.perf_counter()
        members[name] = run_member(a, 0, 0)
        print(f"  run_member {name}: {time.perf_counter() - t0:.1f} s")
    run_in, run_out = edge_spans(a)
    d_f = members["full"].damage.max(axis=1)
    d_w = members["window"].damage.max(axis=1)
    spans = np.repeat(np.arange(1, n_spans + 1), len(line.dropper_positions_m))
    keep = (spans > run_in) & (spans <= n_spans - run_out) & (d_f > 0)
    rel = np.abs(d_w[keep] - d_f[keep]) / d_f[keep]
    allrel = np.abs(d_w[d_f > 0] - d_f[d_f > 0]) / d_f[d_f > 0]
    worst = np.flatnonzero(keep)[np.argmax(rel)]
    print(
        f"  damage per passage (larger end), spans {run_in + 1}-{n_spans - run_out} ({keep.sum()} droppers): "
        f"median change {100 * np.median(rel):.3f} %, largest {100 * rel.max():.3f} % (dropper {worst}, span "
        f"{spans[worst]}); all droppers: median {100 * np.median(allrel):.3f} %, largest {100 * allrel.max():.3f} %"
    )
    print(f"  total damage change: {100 * (d_w.sum() - d_f.sum()) / d_f.sum():+.3f} %")
    print(
        f"  steady spans: 95th percentile of the change {100 * np.percentile(rel, 95):.2f} %, droppers beyond "
        f"1 % / 5 % / 17.6 % (one passage's scatter, docs/lives.md): {(rel > 0.01).sum()} / {(rel > 0.05).sum()} / "
        f"{(rel > 0.176).sum()} of {rel.size}; change of the steady spans' summed damage "
        f"{100 * (d_w[keep].sum() - d_f[keep].sum()) / d_f[keep].sum():+.3f} %"
    )
    change = np.where(d_f > 0, np.abs(d_w - d_f) / np.where(d_f > 0, d_f, 1.0), 0.0)
    for j in np.argsort(change)[::-1][:3]:
        print(
            f"    dropper {j} (span {spans[j]}, {'steady' if keep[j] else 'run-in/out'}): damage x 1e6 full "
            f"{1e6 * d_f[j]:.4f}, window {1e6 * d_w[j]:.4f} ({100 * (d_w[j] - d_f[j]) / d_f[j]:+.2f} %)"
        )


def _member(args: tuple[Assessment, int]) -> np.ndarray:
    a, k = args
    return run_member(a, 0, k).damage.max(axis=1)


def compare_ensembles(n_spans: int, kmh: float, behind: float | str | None, ahead: float | str | None, k: int) -> None:
    """K paired passages (the same draws: speed, static force, each dropper's ambient sideways
    state) on the full line and with the window: the change of every steady dropper's expected
    damage per passage, against the ensemble's own standard error of it."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    line = dataclasses.replace(EN50318_LINE, n_spans=n_spans)
    train = Train.single(kmh / 3.6, EN50318_PANTOGRAPH)
    rule_b, rule_a = window_lengths_m(line, train.speed_m_s)
    behind_m, ahead_m = resolve(behind, rule_b), resolve(ahead, rule_a)
    runs = {}
    for name, s in (
        ("full", SimulationSettings()),
        ("window", SimulationSettings(window_behind_m=behind_m, window_ahead_m=ahead_m)),
    ):
        a = Assessment(
            line=line,
            traffic=(TrainType("train", train, 120.0),),
            fatigue=FatigueSetup(preset_curve("illustrative-dropper-load-k5")),
            ensemble=Ensemble(members=k),
            settings=s,
        )
        t0 = time.perf_counter()
        with ProcessPoolExecutor(2, mp_context=get_context("fork")) as pool:
            runs[name] = np.array(list(pool.map(_member, [(a, m) for m in range(k)])))
        print(f"  {k} passages, {name}: {time.perf_counter() - t0:.1f} s")
    run_in, run_out = edge_spans(a)
    spans = np.repeat(np.arange(1, n_spans + 1), len(line.dropper_positions_m))
    keep = (spans > run_in) & (spans <= n_spans - run_out)
    full, win = runs["full"][:, keep], runs["window"][:, keep]
    mean_f, mean_w = full.mean(axis=0), win.mean(axis=0)
    se_f = full.std(axis=0, ddof=1) / np.sqrt(k)
    rel = np.abs(mean_w - mean_f) / mean_f
    z = np.abs(mean_w - mean_f) / se_f
    print(
        f"{n_spans} spans, {kmh:g} km/h, window {metres(behind_m)} / {metres(ahead_m)}, {k} paired passages, the "
        f"{keep.sum()} droppers of spans {run_in + 1}-{n_spans - run_out}:"
    )
    print(
        f"  expected damage change: median {100 * np.median(rel):.2f} %, 95th percentile "
        f"{100 * np.percentile(rel, 95):.2f} %, largest {100 * rel.max():.2f} %; "
        f"summed {100 * (mean_w.sum() / mean_f.sum() - 1):+.3f} %"
    )
    print(
        f"  in units of the full line's standard error of the mean (median {100 * np.median(se_f / mean_f):.1f} %): "
        f"median {np.median(z):.2f}, beyond 1 / 2 / 3: {(z > 1).sum()} / {(z > 2).sum()} / {(z > 3).sum()} of {z.size}"
    )
    top_f = np.argsort(mean_f)[::-1][:10]
    top_w = np.argsort(mean_w)[::-1][:10]
    print(f"  the ten most damaged: {len(set(top_f) & set(top_w))} in common")


def _length(text: str) -> float | str | None:
    """A length in metres, None ('none'), or 'rule': models.dynamics.window_lengths_m at each speed."""
    return None if text.lower() == "none" else "rule" if text.lower() == "rule" else float(text)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--spans", type=int, default=30)
    parser.add_argument("--speeds", type=float, nargs="+", default=[300.0, 250.0])
    parser.add_argument("--behind", type=_length, default="rule", help="metres, 'none', or 'rule' (default)")
    parser.add_argument("--ahead", type=_length, default="rule", help="metres, 'none', or 'rule' (default)")
    parser.add_argument("--damage", action="store_true")
    parser.add_argument(
        "--perturb", action="store_true", help="instead of the window: the full line at a 0.75 ms step (the yardstick)"
    )
    parser.add_argument("--members", type=int, default=0, help="instead: K paired passages of the assessment")
    args = parser.parse_args()
    for kmh in args.speeds:
        if args.members:
            compare_ensembles(args.spans, kmh, args.behind, args.ahead, args.members)
        else:
            compare(args.spans, kmh, args.behind, args.ahead, args.damage, args.perturb)
    return 0


if __name__ == "__main__":
    sys.exit(main())
