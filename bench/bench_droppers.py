"""Benchmark of the multibody droppers: all 90 droppers of the EN 50318 line through one passage.

Run from the repository root::

    python bench/bench_droppers.py [--speed 300] [--workers 2] [--rigid]
        [--figure docs/img/droppers_line_300.png] [--json]

Runs the 300 km/h reference catenary (FEM), then every dropper of the 10-span line as a
multibody chain over the window in which its ends move, each at its own stable step by the
compiled kernel (the droppers split by cost between workers), with the wires' clamp compliance (``--rigid``: the
clamps follow the FEM rigidly). Prints the catenary time and the dropper stage's wall time
separately, with the step, the number of steps and the simulated dropper-seconds; the figure
shows every dropper's peak force and correlation next to the FEM's spring.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from models.dropper_line import compare_with_fem, simulate_line
from models.en50318 import run_reference
from models.presets import EN50318_LINE

TARGET_S = 3.0


def figure(rows: list[dict[str, float]], speed: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.array([r["x_m"] for r in rows])
    fig, axs = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True)
    axs[0].plot(x, [r["peak_multibody_n"] for r in rows], "o", ms=3.5, label="multibody, max over both ends")
    axs[0].plot(x, [r["peak_fem_n"] for r in rows], "s", ms=3, mfc="none", label="FEM tension-only spring")
    axs[0].set_ylabel("peak force [N]")
    axs[0].legend(fontsize=8)
    axs[0].set_title(f"All 90 droppers of the EN 50318 line, one {speed:.0f} km/h passage")
    axs[1].plot(x, [r["correlation"] for r in rows], "o", ms=3.5, label="whole window")
    axs[1].plot(x, [r["correlation_taut"] for r in rows], "^", ms=3.5, label="taut (FEM) samples")
    axs[1].set_ylabel("correlation with FEM")
    axs[1].legend(fontsize=8)
    axs[2].plot(x, [r["max_lateral_mm"] for r in rows], "o", ms=3.5, color="C2")
    axs[2].set_ylabel("max sideways [mm]")
    axs[2].set_xlabel("position along the line [m] (supports every 60 m)")
    for ax in axs:
        ax.grid(alpha=0.3)
        for s in range(0, 601, 60):
            ax.axvline(s, color="0.8", lw=0.6, zorder=0)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def imperfection_study(speed: float, workers: int) -> None:
    """Peak force, peak compression and sum(range^5) for three initial bows (docs/dropper.md)."""
    from fatigue import count_cycles
    from models.dropper import DropperWire
    from models.dropper_rig import RigParameters, simulate_rig

    def measures(extremes: np.ndarray) -> tuple[float, float, float]:
        history = extremes[np.isfinite(extremes)].reshape(-1)
        cycles = count_cycles(history, residue="half")
        return float(history.max()), float(history.min()), float(np.sum(cycles.counts * cycles.ranges**5))

    bows = (1 / 2000, 1 / 500, 1 / 200)
    print("imperfection study: bow = mid offset of the stress-free shape / length")
    print(f"{'case':34s} {'bow':>7s} {'peak N':>8s} {'min N':>8s} {'sum r^5 [N^5]':>14s}")
    for bow in bows:
        result, _ = simulate_rig(RigParameters(duration_s=1.0), wire=DropperWire(bow_ratio=bow))
        peak, low, damage = measures(result.top_force_extremes_n[0])
        print(f"{'rig, top force, 1 s':34s} {'L/' + str(round(1 / bow)):>7s} {peak:8.1f} {low:8.1f} {damage:14.4g}")
    catenary, _ = run_reference(speed)
    droppers = [4, 8, 9, 13]
    for bow in bows:
        res = simulate_line(catenary, droppers, wire=DropperWire(bow_ratio=bow), clamps=EN50318_LINE, workers=workers)
        for k, d in enumerate(droppers):
            ex = np.concatenate([res.top_force_extremes_n[k], res.bottom_force_extremes_n[k]], axis=1)
            peak, low, _ = measures(ex)
            _, _, damage = measures(res.top_force_extremes_n[k])
            label = f"line {speed:.0f} km/h, dropper {d} (L {res.length_m[k]:.2f} m)"
            print(f"{label:34s} {'L/' + str(round(1 / bow)):>7s} {peak:8.1f} {low:8.1f} {damage:14.4g}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--speed", type=float, default=300.0, help="km/h")
    parser.add_argument("--workers", type=int, default=2, help="processes for the dropper stage")
    parser.add_argument("--rigid", action="store_true", help="clamps follow the FEM rigidly")
    parser.add_argument("--figure", type=Path, default=None, help="PNG of the per-dropper comparison")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--imperfection-study", action="store_true", help="run the bow study instead")
    args = parser.parse_args(argv)
    if args.imperfection_study:
        imperfection_study(args.speed, args.workers)
        return 0

    t0 = time.perf_counter()
    catenary, _ = run_reference(args.speed)
    t_catenary = time.perf_counter() - t0

    t1 = time.perf_counter()
    result = simulate_line(catenary, clamps="rigid" if args.rigid else EN50318_LINE, workers=args.workers)
    t_droppers = time.perf_counter() - t1

    dropper_s = float(np.sum(result.n_steps * result.time_step_s))
    steps = int(result.n_steps.max())
    rows = compare_with_fem(result, catenary)
    corr = np.array([r["correlation"] for r in rows])
    lengths = np.array([r["length_m"] for r in rows])
    peaks = np.array([r["peak_multibody_n"] for r in rows])
    fem_peaks = np.array([r["peak_fem_n"] for r in rows])
    report = {
        "speed_kmh": args.speed,
        "catenary_wall_s": round(t_catenary, 3),
        "dropper_wall_s": round(t_droppers, 3),
        "target_s": TARGET_S,
        "workers": args.workers,
        "clamps": "rigid" if args.rigid else "wire compliance",
        "time_steps_s": sorted({float(f"{dt:.6g}") for dt in result.time_step_s}),
        "steps_longest_window": steps,
        "dropper_steps_total": int(result.n_steps.sum()),
        "simulated_dropper_seconds": round(dropper_s, 2),
        "wall_per_dropper_second_ms": round(1000 * t_droppers / dropper_s, 2),
        "correlation_by_length": {
            f"{length:.3f}": [
                round(float(corr[np.isclose(lengths, length, atol=1e-3)].min()), 3),
                round(float(corr[np.isclose(lengths, length, atol=1e-3)].max()), 3),
            ]
            for length in np.unique(np.round(lengths, 4))
        },
        "peak_force_multibody_n": [round(float(peaks.min()), 1), round(float(peaks.max()), 1)],
        "peak_force_fem_n": [round(float(fem_peaks.min()), 1), round(float(fem_peaks.max()), 1)],
    }
    if args.figure is not None:
        figure(rows, args.speed, args.figure)
        report["figure"] = str(args.figure)
    if args.json:
        print(json.dumps(report))
    else:
        print(f"catenary (FEM, {args.speed:.0f} km/h)       {t_catenary:8.2f} s")
        stage = f"dropper stage, 90 droppers, {args.workers} worker(s)"
        print(f"{stage} {t_droppers:8.2f} s   (target <= {TARGET_S:.0f} s)")
        print(f"  time steps                     {', '.join(f'{d * 1e6:.2f} us' for d in report['time_steps_s'])}")
        print(f"  steps (longest window)         {steps}")
        print(f"  dropper-steps                  {int(result.n_steps.sum())}")
        print(f"  simulated dropper-seconds      {dropper_s:.1f} s")
        print(f"  wall per dropper-second        {1000 * t_droppers / dropper_s:.1f} ms")
        print(f"  clamps                         {report['clamps']}")
        for key, (lo, hi) in report["correlation_by_length"].items():
            print(f"  correlation, L = {key} m       {lo:.3f} .. {hi:.3f}")
        mb, fe = f"{peaks.min():.0f}..{peaks.max():.0f} N", f"{fem_peaks.min():.0f}..{fem_peaks.max():.0f} N"
        print(f"  peak force multibody / FEM     {mb} / {fe}")
        if args.figure is not None:
            print(f"wrote {args.figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
