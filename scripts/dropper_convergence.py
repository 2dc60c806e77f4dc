"""Convergence and conditioning of the multibody dropper (docs/dropper.md, "Convergence").

    python scripts/dropper_convergence.py            # the rig: n = 15 ... 120 and dt / 2 (~15 s)
    python scripts/dropper_convergence.py --n 240    # add finer chains (n = 240: ~25 s more)
    python scripts/dropper_convergence.py --line     # also line mode, all 90 droppers (~2 min)

Rig: peak and sum(range^5) (rainflow, half cycles for the residue) of both clamp forces and the
virtual sensor, and the peak end moment, 1 s after release. Line: the EN 50318 reference run at
300 km/h; per-dropper sum(range^5) of the top clamp force for n = 30 and 60, and for n = 30 with
EI and the line density changed by 1 % and 0.5 % (physically indistinguishable droppers), so the
discretisation error can be read against the conditioning of the quantity itself.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fatigue import count_cycles
from models.dropper import Chain, ChainSettings, DropperResult, DropperWire
from models.dropper_rig import RigParameters, simulate_rig


def damage_measure(history: np.ndarray) -> float:
    cycles = count_cycles(history, residue="half")
    return float(np.sum(cycles.counts * cycles.ranges**5))


def rig_row(n: int, step_factor: float) -> dict[str, float]:
    wire = DropperWire()
    dt = step_factor * 0.9 * float(Chain([1.07], wire, n).stable_time_step().min())
    settings = ChainSettings(n_segments=n, time_step_s=dt, output_step_s=1e-4, lateral_step_s=1e-3)
    result, _ = simulate_rig(RigParameters(duration_s=1.0), wire=wire, settings=settings)
    row = {}
    for name in ("top_force", "bottom_force", "sensor_force"):
        history = result.peak_history(name)
        row[f"{name} peak [N]"] = float(history.max())
        row[f"{name} sum r^5"] = damage_measure(history)
    for name in ("top_moment", "bottom_moment"):
        history = result.peak_history(name)
        row[f"{name} peak [N m]"] = float(np.abs(history).max())
        row[f"{name} sum r^5"] = damage_measure(history)
    return row


def print_rig(counts: list[int]) -> None:
    cases = [(n, 1.0) for n in counts] + [(30, 0.5)]
    rows = {}
    for case in cases:
        t0 = time.perf_counter()
        rows[case] = rig_row(*case)
        print(f"  rig n = {case[0]:3d}, dt x {case[1]:.1f}: {time.perf_counter() - t0:5.1f} s", flush=True)
    keys = list(rows[cases[0]])
    print("\nrig, 1 s after release")
    print(f"{'case':>14s} " + " ".join(f"{k:>22s}" for k in keys))
    for case, row in rows.items():
        print(f"{f'n={case[0]} dt x{case[1]:g}':>14s} " + " ".join(f"{row[k]:22.5g}" for k in keys))
    print("\nchanges")
    pairs = [((a, 1.0), (b, 1.0)) for a, b in itertools.pairwise(counts)] + [((30, 1.0), (30, 0.5))]
    for coarse, fine in pairs:
        change = " ".join(f"{100 * (rows[fine][k] / rows[coarse][k] - 1):+21.2f}%" for k in keys)
        print(f"{f'{coarse[0]}->{fine[0]} dt x{fine[1]:g}':>14s} {change}")


def line_damage(result: DropperResult) -> np.ndarray:
    out = np.empty(result.n_droppers)
    for k in range(result.n_droppers):
        out[k] = damage_measure(result.top_force_extremes_n[k, : result.n_samples[k]].reshape(-1))
    return out[np.argsort(result.dropper_index)]


def print_line() -> None:
    from models.dropper_line import infer_dropper_stiffness_n_m, simulate_line
    from models.en50318 import run_reference
    from models.presets import EN50318_LINE

    catenary, _ = run_reference(300)
    droppers = list(range(catenary.dropper_length_m.size))
    base = DropperWire(axial_stiffness_n_m=infer_dropper_stiffness_n_m(catenary))
    cases = {
        "n = 30": (base, 30),
        "n = 60": (base, 60),
        "n = 30, EI +1 %": (dataclasses.replace(base, bending_stiffness_nm2=1.01 * base.bending_stiffness_nm2), 30),
        "n = 30, mu +0.5 %": (dataclasses.replace(base, mass_per_length_kg_m=1.005 * base.mass_per_length_kg_m), 30),
    }
    damage = {}
    for label, (wire, n) in cases.items():
        t0 = time.perf_counter()
        settings = ChainSettings(n_segments=n, record_lateral=False)
        result = simulate_line(catenary, droppers, wire=wire, settings=settings, clamps=EN50318_LINE)
        damage[label] = line_damage(result)
        print(f"  line {label}: {time.perf_counter() - t0:5.1f} s", flush=True)
    ref = damage["n = 30"]
    print("\nline, 90 droppers, top clamp force sum(range^5), change from n = 30")
    print(f"{'case':>20s} {'total':>8s} {'median |d|':>11s} {'90 % |d|':>9s} {'max |d|':>8s} {'> 3 %':>6s}")
    for label, values in damage.items():
        if label == "n = 30":
            continue
        rel = values / ref - 1.0
        a = np.abs(rel)
        print(
            f"{label:>20s} {100 * (values.sum() / ref.sum() - 1):+7.1f}% {100 * np.median(a):10.1f}% "
            f"{100 * np.quantile(a, 0.9):8.1f}% {100 * a.max():7.1f}% {int(np.sum(a > 0.03)):6d}"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n", type=int, nargs="*", default=[], help="extra segment counts beyond 120")
    parser.add_argument("--line", action="store_true", help="line mode as well (about 2 minutes)")
    args = parser.parse_args(argv)
    print_rig([15, 30, 60, 120, *args.n])
    if args.line:
        print_line()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
