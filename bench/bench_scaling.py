"""Benchmark: cost against the length of the line: one passage of the EN 50318 line extended to
10, 20 and 40 spans at 300 km/h (catenary, every dropper, fatigue), each in a fresh process, on
the full line and with the stepping window (the documented lengths,
``models.dynamics.window_lengths_m``: 617 m behind and ahead at 300 km/h).

Run from the repository root: ``python bench/bench_scaling.py [--spans 10 20 40] [--modes full window]``.

Prints, per line, the wall time of the stages (one process, after the compiled kernels are
loaded), the time per span-passage and the process's peak resident memory; then the work behind
those times (counted by read-only wrappers in the child): the catenary's DOF-steps (the free
DOFs each step works on) and the time in its steps, its set-up, and the droppers' simulated
seconds (their windows), each per span and per unit of work; then the time of each span along
the line (its steps, its droppers, their fatigue), which shows where a short line saves: a span
costs what its place makes it cost (build-up, steady, run-out), whatever the line's length. The dropper and
fatigue stages grow with the number of droppers; the catenary's steps grow with the line and so
does the work of each step (the whole wire behind the pantograph keeps ringing, and the wire
ahead of it is at rest only until the fastest waves get there); with the window a step works on
a block of constant length, so the cost per span is constant once the line is longer than it.
"""

from __future__ import annotations

import argparse
import collections
import inspect
import itertools
import json
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TOLERANCE = 0.20
"""Issue 13's target: the time per span-passage constant within 20 % over the lines measured."""


def ratio(r: dict[str, float], base: dict[str, float], key: str, per: str) -> float:
    """r's ``key`` per unit of its ``per`` (spans, DOF-steps, ...) against the base line's."""
    return r[key] / r[per] / (base[key] / base[per])


def instrument() -> dict[str, Any]:
    """Count the work of the next passage (read-only wrappers in this child process): the
    catenary's DOF-steps (the free DOFs each step of the kernel works on, the block up to the
    waves' front: ``run_steps``'s ``active_dofs``, ``lo``, ``hi``) and the time in its steps, and
    the catenary record the droppers' windows are cut from."""
    import models.assessment
    import models.catenary_stepper
    import models.dropper_line

    work: dict[str, Any] = {"dof_steps": 0.0, "stepping_s": 0.0, "catenary": [], "chunks": []}
    work["dropper_s"] = collections.defaultdict(float)  # line dropper index: seconds
    work["fatigue_s"] = collections.defaultdict(float)
    kernel = models.catenary_stepper.run_steps
    signature = inspect.signature(kernel.py_func)
    simulate = models.assessment.simulate
    one_dropper = models.dropper_line._simulate_one
    statics = models.dropper_line._start_equilibria
    fatigue = models.assessment.dropper_fatigue

    def counted_steps(*args: Any) -> None:
        bound = signature.bind(*args).arguments
        n_a, n_b, lo, hi = (int(bound[k]) for k in ("n_start", "n_stop", "lo", "hi"))
        stepped = np.minimum(np.asarray(bound["active_dofs"][n_a:n_b]), hi) - lo
        work["dof_steps"] += float(stepped.sum())
        t = time.perf_counter()
        kernel(*args)
        work["stepping_s"] += (spent := time.perf_counter() - t)
        work["chunks"].append((n_a, n_b, spent))

    def kept_simulate(*args: Any, **kwargs: Any) -> Any:
        work["catenary"].append(result := simulate(*args, **kwargs))
        return result

    def timed_dropper(cat: Any, d: int, *args: Any) -> Any:
        t = time.perf_counter()
        out = one_dropper(cat, d, *args)
        work["dropper_s"][int(d)] += time.perf_counter() - t
        return out

    def timed_statics(cat: Any, droppers: Any, *args: Any) -> Any:
        t = time.perf_counter()
        out = statics(cat, droppers, *args)
        share = (time.perf_counter() - t) / len(droppers)  # one batch's statics, shared equally
        for d in droppers:
            work["dropper_s"][int(d)] += share
        return out

    def timed_fatigue(fat: Any, cat: Any, mb: Any, k: int, d: int) -> Any:
        t = time.perf_counter()
        out = fatigue(fat, cat, mb, k, d)
        work["fatigue_s"][int(d)] += time.perf_counter() - t
        return out

    for module, name, wrapper in (
        (models.catenary_stepper, "run_steps", counted_steps),
        (models.assessment, "simulate", kept_simulate),
        (models.dropper_line, "_simulate_one", timed_dropper),
        (models.dropper_line, "_start_equilibria", timed_statics),
        (models.assessment, "dropper_fatigue", timed_fatigue),
    ):
        setattr(module, name, wrapper)
    return work


def along_the_line(work: dict[str, Any], cat: Any, spans: int) -> dict[str, list[float]]:
    """The work's time by span [s] on the passage's catenary record ``cat``: the catenary's steps
    by the span the leading pantograph is in (each chunk of steps by its middle step), the
    droppers' and their fatigue by the span the dropper hangs in (its window's simulation and its
    share of the starting statics)."""
    edges = cat.support_x_m[1:-1]  # span k (1..n) is [support k - 1, support k)
    catenary = np.zeros(spans)
    for n_a, n_b, spent in work["chunks"]:
        x = cat.pantograph_position_m[0, (n_a + n_b) // 2]
        catenary[int(np.searchsorted(edges, x, side="right"))] += spent
    out = {"catenary": catenary.tolist()}
    for key in ("dropper_s", "fatigue_s"):
        by_span = np.zeros(spans)
        for d, spent in work[key].items():
            by_span[int(cat.dropper_span[d]) - 1] += spent
        out[key.removesuffix("_s")] = by_span.tolist()
    return out


def one(spans: int, mode: str) -> dict[str, Any]:
    """One passage on an n-span line, in this process (``mode``: "full" or "window")."""
    sys.path.insert(0, str(ROOT))
    import dataclasses

    from fatigue import preset_curve
    from models.assessment import (
        Assessment,
        Ensemble,
        FatigueSetup,
        TrainType,
        edge_spans,
        run_member,
        selected_droppers,
    )
    from models.dropper_line import LineWindow, dropper_windows
    from models.dynamics import SimulationSettings, window_lengths_m
    from models.pantograph import Train
    from models.presets import EN50318_LINE, EN50318_PANTOGRAPH

    def assessment(n: int) -> Assessment:
        line = dataclasses.replace(EN50318_LINE, n_spans=n)
        behind, ahead = window_lengths_m(line, 300 / 3.6)
        return Assessment(
            line=line,
            traffic=(TrainType("train", Train.single(300 / 3.6, EN50318_PANTOGRAPH), 120.0),),
            fatigue=FatigueSetup(preset_curve("illustrative-dropper-load-k5")),
            ensemble=Ensemble(members=2),
            settings=SimulationSettings(window_behind_m=behind, window_ahead_m=ahead)
            if mode == "window"
            else SimulationSettings(),
        )

    run_member(assessment(3), 0, 0)  # the compiled kernels loaded (not timed)
    work = instrument()
    spent = {"catenary": 0.0, "droppers": 0.0, "fatigue": 0.0}
    now: dict[str, Any] = {"stage": "catenary", "since": 0.0}

    def report(stage: str, fraction: float) -> None:
        """Time to each stage (the droppers are simulated and counted in groups, in turn)."""
        t = time.perf_counter()
        spent[str(now["stage"])] += t - float(now["since"])
        now["stage"], now["since"] = stage, t

    t0 = now["since"] = time.perf_counter()
    a = assessment(spans)
    run_member(a, 0, 0, report=report)
    report("end", 1.0)
    t1 = time.perf_counter()
    (cat,) = work["catenary"]
    start, end = dropper_windows(cat, selected_droppers(a), LineWindow())  # run_member's windows
    return {
        "spans": spans,
        "dof_steps": work["dof_steps"],
        "stepping_s": work["stepping_s"],
        "dropper_s": float(np.sum(end - start)),
        "catenary_s": spent["catenary"],
        "droppers_s": spent["droppers"],
        "fatigue_s": spent["fatigue"],
        "wall_s": t1 - t0,
        "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "along": along_the_line(work, cat, spans),
        "edge_spans": edge_spans(a),
    }


def span_times(r: dict[str, Any]) -> np.ndarray:
    """The time of each span-passage of a line [s]: its steps, droppers and their fatigue."""
    return np.sum([r["along"][k] for k in ("catenary", "dropper", "fatigue")], axis=0)


def steady(r: dict[str, Any]) -> np.ndarray:
    """The span times of a line's steady spans (clear of its run-in and run-out)."""
    t = span_times(r)
    run_in, run_out = r["edge_spans"]
    return t[run_in : len(t) - run_out]


def print_along_the_line(rows: dict[str, list[dict[str, Any]]]) -> None:
    """Where a longer line's time goes: the time of each span against its place on the line
    (build-up, steady, run-out: ``models.assessment.edge_spans``), and a span of the short line
    against the same span of the longest."""
    print(
        "time by span along the line [s]: the catenary's steps while the leading pantograph is in the "
        "span, the span's droppers (windows, starting statics) and their fatigue (set-up apart)"
    )
    for mode, rs in rows.items():
        for r in rs:
            t = span_times(r)
            n = len(t)
            run_in, run_out = r["edge_spans"]
            mid = steady(r)
            print(
                f"{mode:>9s} {n:3d} spans: spans 1-{min(n, 10)}: "
                + " ".join(f"{v:.3f}" for v in t[:10])
                + f" | run-in {run_in}, run-out {run_out}; steady spans {run_in + 1}-{n - run_out}: "
                + (f"mean {mid.mean():.3f} ({mid.min():.3f}-{mid.max():.3f})" if mid.size else "none")
                + " | last 3: "
                + " ".join(f"{v:.3f}" for v in t[-3:])
                + f" | mean {t.mean():.3f}"
            )
        short, long_ = span_times(rs[0]), span_times(rs[-1])
        k = len(short) - rs[-1]["edge_spans"][1]  # the short line's spans clear of a full run-out
        if len(rs) > 1 and k > 0:
            same = short[:k] / long_[:k]
            print(
                f"{mode}: spans 1-{k} of the {len(short)}-span line against the same spans of the "
                f"{len(long_)}-span line: x {same.min():.2f}-{same.max():.2f} (all {short[:k].sum():.2f} s "
                f"against {long_[:k].sum():.2f} s); the steady spans of the longest line cost "
                f"x {steady(rs[-1]).mean() / short.mean():.2f} "
                f"the short line's mean span"
            )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--spans", type=int, nargs="+", default=[10, 20, 40])
    parser.add_argument("--modes", nargs="+", choices=("full", "window"), default=["full", "window"])
    parser.add_argument("--repeat", type=int, default=3, help="runs of each case; the fastest is kept")
    parser.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--mode", default="full", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        print(json.dumps(one(args.child, args.mode)))
        return 0
    print(
        "one passage at 300 km/h on the EN 50318 line extended to n spans (fresh process each; "
        f"the fastest of {args.repeat} runs, the cases interleaved as the machine's load drifts)"
    )
    names = ("mode", "spans", "catenary", "droppers", "fatigue", "wall", "per span", "peak MiB")
    best: dict[tuple[str, int], dict[str, Any]] = {}
    for _ in range(args.repeat):
        for n in args.spans:
            for mode in args.modes:
                out = subprocess.run(
                    [sys.executable, __file__, "--child", str(n), "--mode", mode],
                    check=True,
                    capture_output=True,
                    text=True,
                    cwd=ROOT,
                )
                r = json.loads(out.stdout.strip().splitlines()[-1])
                if (mode, n) not in best or r["wall_s"] < best[mode, n]["wall_s"]:
                    best[mode, n] = r
    print(" ".join(f"{n:>9s}" for n in names))
    rows: dict[str, list[dict[str, Any]]] = {m: [] for m in args.modes}
    for n in args.spans:
        for mode in args.modes:
            r = best[mode, n]
            rows[mode].append(r)
            print(
                f"{mode:>9s} {n:9d} {r['catenary_s']:8.2f}s {r['droppers_s']:8.2f}s {r['fatigue_s']:8.2f}s "
                f"{r['wall_s']:8.2f}s {r['wall_s'] / n:8.3f}s {r['peak_mib']:9.0f}"
            )
    for mode, rs in rows.items():
        base = rs[0]

        def per_span(r: dict[str, float], key: str, base: dict[str, float] = base) -> float:
            return ratio(r, base, key, "spans")

        for r in rs[1:]:
            print(
                f"{mode}: {r['spans']:.0f} vs {base['spans']:.0f} spans: time per span x {per_span(r, 'wall_s'):.2f} "
                f"(catenary x {per_span(r, 'catenary_s'):.2f}, droppers x {per_span(r, 'droppers_s'):.2f}, fatigue x "
                f"{per_span(r, 'fatigue_s'):.2f}), memory per span x {per_span(r, 'peak_mib'):.2f}"
            )
        # the cost of the spans added from one line to the next: T(n) = a + b n has a constant b
        # even where a short line's a is not 0 (a line shorter than the window's block)
        for r0, r1 in itertools.pairwise(rs):
            added = r1["spans"] - r0["spans"]
            print(
                f"{mode}: spans {r0['spans']:.0f} -> {r1['spans']:.0f}: time per added span "
                f"{(r1['wall_s'] - r0['wall_s']) / added:.3f} s (catenary "
                f"{(r1['catenary_s'] - r0['catenary_s']) / added:.3f} s, droppers "
                f"{(r1['droppers_s'] - r0['droppers_s']) / added:.3f} s), memory per added span "
                f"{(r1['peak_mib'] - r0['peak_mib']) / added:.1f} MiB"
            )
    # the work behind the times: the catenary's DOF-steps and the droppers' simulated seconds per
    # span, and the time per unit of it (constant if the implementation is linear in its work)
    print(
        f"{'mode':>9s} {'spans':>9s} {'DOF-steps':>12s} {'stepping':>9s} {'ns/DOF-st':>9s} {'set-up':>9s} "
        f"{'dropper-s':>10s} {'ms/drop-s':>9s}   (per span: DOF-steps, set-up, dropper-seconds)"
    )
    for mode, rs in rows.items():
        for r in rs:
            n = r["spans"]
            print(
                f"{mode:>9s} {n:9.0f} {r['dof_steps'] / n / 1e6:11.1f}M {r['stepping_s']:8.2f}s "
                f"{r['stepping_s'] / r['dof_steps'] * 1e9:9.2f} {(r['catenary_s'] - r['stepping_s']) / n:8.3f}s "
                f"{r['dropper_s'] / n:9.2f}s {r['droppers_s'] / r['dropper_s'] * 1e3:9.1f}"
            )
        base = rs[0]
        for r in rs[1:]:
            print(
                f"{mode}: {r['spans']:.0f} vs {base['spans']:.0f} spans: work per span: DOF-steps x "
                f"{ratio(r, base, 'dof_steps', 'spans'):.2f}, dropper-seconds x "
                f"{ratio(r, base, 'dropper_s', 'spans'):.2f}; time per unit of work: stepping x "
                f"{ratio(r, base, 'stepping_s', 'dof_steps'):.2f}, droppers x "
                f"{ratio(r, base, 'droppers_s', 'dropper_s'):.2f}"
            )
    print_along_the_line(rows)
    if "full" in rows and "window" in rows:
        for f, w in zip(rows["full"], rows["window"], strict=True):
            print(
                f"{f['spans']:.0f} spans: window / full: wall x {w['wall_s'] / f['wall_s']:.2f}, catenary x "
                f"{w['catenary_s'] / f['catenary_s']:.2f}, fatigue x {w['fatigue_s'] / f['fatigue_s']:.2f}, "
                f"peak memory x {w['peak_mib'] / f['peak_mib']:.2f}"
            )
    for mode, rs in rows.items():
        if len(rs) < 2:
            continue
        span_s = [r["wall_s"] / r["spans"] for r in rs]
        spread = max(span_s) / min(span_s)
        tail = max(span_s[1:]) / min(span_s[1:]) if len(rs) > 2 else float("nan")
        print(
            f"target ({mode}): time per span constant within {TOLERANCE:.0%}: x {spread:.2f} over "
            f"{rs[0]['spans']:.0f}-{rs[-1]['spans']:.0f} spans ({'met' if spread <= 1 + TOLERANCE else 'not met'}"
            + (f"; x {tail:.2f} from {rs[1]['spans']:.0f} spans on" if len(rs) > 2 else "")
            + ")"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
