"""Benchmark of the fatigue package: rainflow counting and Miner damage of 10^6-sample histories.

Run from the repository root: ``python bench/bench_fatigue.py [--repeat N]``.

(a) a band-limited, dropper-like force history: static 80 N, decaying oscillation bursts (one per
    pantograph passage, three modes), slack clipped at 0 N, low band-limited noise; 10 kHz, 100 s.
(b) the worst case for the pure-Python part of the counting: white noise (2/3 of the samples are
    reversals).

Prints wall times (best and median of ``--repeat`` runs) of counting (turning points + rainflow)
and of damage (mean-stress correction + S-N + Miner sum), the number of reversals and cycles, and
the target (counting + damage <= 0.5 s for (a)).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy import signal

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fatigue import (
    MeanStressCorrection,
    RainflowCounter,
    Section,
    assess_history,
    count_cycles,
    miner_damage,
    preset_curve,
    turning_points,
)

N_SAMPLES = 1_000_000
FS_HZ = 10_000.0
TARGET_S = 0.5


def dropper_like_force_n(seed: int = 0) -> NDArray[np.float64]:
    """Static 80 N + 8 decaying three-mode bursts + 0.5 N rms noise below 50 Hz, clipped at 0 N."""
    rng = np.random.default_rng(seed)
    t = np.arange(N_SAMPLES) / FS_HZ
    force = np.full(N_SAMPLES, 80.0)
    modes = ((1.7, 60.0, 1.5), (4.3, 25.0, 0.6), (11.0, 10.0, 0.25))  # Hz, N, decay s
    for t0 in np.linspace(5.0, 90.0, 8):
        scale = rng.uniform(0.7, 1.3)
        tau = np.clip(t - t0, 0.0, None)
        on = t >= t0
        for f_hz, amp_n, decay_s in modes:
            phase = rng.uniform(0, 2 * np.pi)
            burst = scale * amp_n * np.exp(-tau / decay_s) * np.sin(2 * np.pi * f_hz * tau + phase)
            force += np.where(on, burst, 0.0)
    sos = signal.butter(4, 50.0, fs=FS_HZ, output="sos")
    noise = signal.sosfiltfilt(sos, rng.standard_normal(N_SAMPLES))
    force += 0.5 * noise / noise.std()
    return np.clip(force, 0.0, None)  # a slack dropper carries no compression


def white_noise_force_n(seed: int = 1) -> NDArray[np.float64]:
    """80 N + 30 N rms white noise (worst case for the number of reversals)."""
    return 80.0 + 30.0 * np.random.default_rng(seed).standard_normal(N_SAMPLES)


def timed(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times)


def bench(label: str, force_n: NDArray[np.float64], repeat: int) -> None:
    curve = preset_curve("illustrative-dropper-load-k5")
    ms = MeanStressCorrection("swt")
    n_rev = turning_points(force_n)[0].size
    cycles = count_cycles(force_n, "repeat")
    count_best, count_med = timed(lambda: count_cycles(force_n, "repeat"), repeat)
    dmg_best, dmg_med = timed(lambda: miner_damage(cycles, curve, ms), repeat)

    def streamed() -> object:
        counter = RainflowCounter()
        for chunk in np.array_split(force_n, force_n.size // 10_000):
            counter.feed(chunk)
        return counter.cycles("repeat")

    stream_best, stream_med = timed(streamed, repeat)
    total = count_best + dmg_best
    print(f"({label}) {force_n.size:,} samples, {n_rev:,} reversals, {len(cycles):,} cycles")
    print(
        f"    counting (turning points + rainflow, repeat): best {count_best * 1e3:8.1f} ms, "
        f"median {count_med * 1e3:8.1f} ms"
    )
    print(
        f"    damage (SWT + S-N + Miner):                   best {dmg_best * 1e3:8.1f} ms, "
        f"median {dmg_med * 1e3:8.1f} ms"
    )
    print(
        f"    streaming counter, 10^4-sample chunks:        best {stream_best * 1e3:8.1f} ms, "
        f"median {stream_med * 1e3:8.1f} ms"
    )
    verdict = "meets" if total <= TARGET_S else "EXCEEDS"
    print(f"    counting + damage: {total:.3f} s ({verdict} the {TARGET_S} s target)")
    print(f"    damage per passage {miner_damage(cycles, curve, ms):.4e} ({curve.name})")


def bench_assess(force_n: NDArray[np.float64], repeat: int) -> None:
    """Full assess_history with a moment history: two fibres, so two countings."""
    moment_nm = 0.02 * np.gradient(force_n) * FS_HZ / 1000.0  # an arbitrary, correlated moment
    section = Section.stranded_wire()
    curve = preset_curve("illustrative-dropper-wire-stress-k5")

    def run() -> object:
        return assess_history(force_n, moment_nm, curve=curve, section=section)

    best, med = timed(run, repeat)
    print(f"(a') assess_history(force, moment) on (a), 2 fibres: best {best * 1e3:.1f} ms, median {med * 1e3:.1f} ms")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}")
    realistic = dropper_like_force_n()
    bench("a: dropper-like", realistic, args.repeat)
    bench_assess(realistic, args.repeat)
    bench("b: white noise", white_noise_force_n(), args.repeat)


if __name__ == "__main__":
    main()
