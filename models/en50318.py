"""EN 50318:2002 validation: evaluation of a run and the reference-model command.

Evaluation (EN 50318:2002 as applied in the seed paper, section 4): the contact force is
low-pass filtered with an ideal filter at 20 Hz; the statistics are taken over the analysis
section (spans 5 and 6 of the 10-span reference line); the uplift is the largest contact-wire
uplift at the three supports bounding that section; contact loss is the share of time in the
section with zero (unfiltered) contact force.

Command::

    python -m models.en50318 --speed 300 [--json] [--time-step 0.001] [--element-length 0.5]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass

import numpy as np

from .dynamics import CatenaryResult, SimulationSettings, simulate
from .fe import FloatArray
from .line import require
from .pantograph import Train
from .presets import EN50318_LINE, EN50318_PANTOGRAPH

STATISTICS = (
    "mean_n",
    "std_n",
    "stat_max_n",
    "stat_min_n",
    "max_n",
    "min_n",
    "uplift_max_mm",
    "contact_loss_pct",
)

REFERENCE_RANGES: dict[int, dict[str, tuple[float, float]]] = {
    250: {
        "mean_n": (110.0, 120.0),
        "std_n": (26.0, 31.0),
        "stat_max_n": (190.0, 210.0),
        "stat_min_n": (20.0, 40.0),
        "max_n": (175.0, 210.0),
        "min_n": (50.0, 75.0),
        "uplift_max_mm": (48.0, 55.0),
        "contact_loss_pct": (0.0, 0.0),
    },
    300: {
        "mean_n": (110.0, 120.0),
        "std_n": (32.0, 40.0),
        "stat_max_n": (210.0, 230.0),
        "stat_min_n": (-5.0, 20.0),
        "max_n": (190.0, 225.0),
        "min_n": (30.0, 55.0),
        "uplift_max_mm": (55.0, 65.0),
        "contact_loss_pct": (0.0, 0.0),
    },
}
"""EN 50318:2002 reference ranges (seed paper Table 1; the same in two other public sources)."""

FILTER_CUTOFF_HZ = 20.0


def ideal_lowpass(signal: FloatArray, dt_s: float, cutoff_hz: float = FILTER_CUTOFF_HZ) -> FloatArray:
    """Ideal (brick-wall) low-pass filter: zero every Fourier component above the cut-off."""
    spectrum = np.fft.rfft(signal)
    spectrum[np.fft.rfftfreq(signal.size, dt_s) > cutoff_hz] = 0.0
    return np.fft.irfft(spectrum, signal.size)


@dataclass(frozen=True)
class ContactStatistics:
    mean_n: float
    std_n: float
    stat_max_n: float
    stat_min_n: float
    max_n: float
    min_n: float
    uplift_max_mm: float
    contact_loss_pct: float

    def as_dict(self) -> dict[str, float]:
        return {k: float(getattr(self, k)) for k in STATISTICS}


def evaluate(
    result: CatenaryResult,
    section_m: tuple[float, float],
    pantograph: int = 0,
    cutoff_hz: float = FILTER_CUTOFF_HZ,
) -> ContactStatistics:
    """EN 50318 statistics of one pantograph's contact force over the section [start, end] m."""
    start, end = section_m
    require(end > start, "section_m", f"end must exceed start, got {section_m}")
    force = result.contact_force_n[pantograph]
    on = ~np.isnan(force)
    pos = result.pantograph_position_m[pantograph]
    ran = pos[on]
    step_m = float(np.max(np.diff(pos))) if pos.size > 1 else 0.0  # the section's ends within one sample
    require(
        ran.size > 0 and ran.min() <= start + step_m and ran.max() >= end - step_m,
        "section_m",
        f"the pantograph must run over the whole section {start:g}..{end:g} m",
    )
    raw = force[on]
    filtered = ideal_lowpass(raw - raw.mean(), result.time_step_s, cutoff_hz) + raw.mean()
    sel = (pos[on] >= start) & (pos[on] <= end)
    f_sec = filtered[sel]
    mean, std = float(f_sec.mean()), float(f_sec.std())
    at = (result.support_x_m >= start - 1e-6) & (result.support_x_m <= end + 1e-6)
    uplift = float(np.max(result.support_uplift_m[at])) if np.any(at) else float("nan")
    return ContactStatistics(
        mean_n=mean,
        std_n=std,
        stat_max_n=mean + 3 * std,
        stat_min_n=mean - 3 * std,
        max_n=float(f_sec.max()),
        min_n=float(f_sec.min()),
        uplift_max_mm=1000.0 * uplift,
        contact_loss_pct=100.0 * float(np.mean(raw[sel] <= 0.0)),
    )


def reference_section_m() -> tuple[float, float]:
    """Spans 5 and 6 of the reference line."""
    span = EN50318_LINE.span_length_m
    return 4 * span, 6 * span


def check_ranges(stats: ContactStatistics, speed_kmh: int) -> dict[str, bool]:
    ranges = REFERENCE_RANGES[speed_kmh]
    values = stats.as_dict()
    return {k: ranges[k][0] <= round(values[k], 1) <= ranges[k][1] for k in STATISTICS}


def run_reference(
    speed_kmh: float, settings: SimulationSettings | None = None
) -> tuple[CatenaryResult, ContactStatistics]:
    """The EN 50318:2002 reference line and pantograph at ``speed_kmh``."""
    train = Train.single(speed_kmh / 3.6, EN50318_PANTOGRAPH)
    result = simulate(EN50318_LINE, train, settings)
    return result, evaluate(result, reference_section_m())


def report(speed_kmh: int, settings: SimulationSettings | None = None) -> dict[str, object]:
    """The JSON object of the command: statistics, ranges, pass flag and wall time."""
    if speed_kmh not in REFERENCE_RANGES:
        raise ValueError(f"speed: EN 50318:2002 gives reference ranges at 250 and 300 km/h only, got {speed_kmh}")
    t0 = time.perf_counter()
    _, stats = run_reference(speed_kmh, settings)
    wall = time.perf_counter() - t0
    passed = check_ranges(stats, speed_kmh)
    return {
        "speed_kmh": speed_kmh,
        "statistics": {k: round(v, 3) for k, v in stats.as_dict().items()},
        "ranges": {k: list(v) for k, v in REFERENCE_RANGES[speed_kmh].items()},
        "pass": all(passed.values()),
        "wall_s": round(wall, 3),
    }


_LABELS = {
    "mean_n": "mean contact force F_m [N]",
    "std_n": "standard deviation [N]",
    "stat_max_n": "statistical maximum F_m + 3 s [N]",
    "stat_min_n": "statistical minimum F_m - 3 s [N]",
    "max_n": "actual maximum [N]",
    "min_n": "actual minimum [N]",
    "uplift_max_mm": "max. uplift at supports [mm]",
    "contact_loss_pct": "contact loss [%]",
}


def format_table(rep: dict[str, object]) -> str:
    stats = rep["statistics"]
    ranges = rep["ranges"]
    assert isinstance(stats, dict) and isinstance(ranges, dict)
    lines = [
        f"EN 50318:2002 reference model at {rep['speed_kmh']} km/h (analysis section: spans 5-6, 20 Hz ideal filter)",
        f"{'statistic':38s} {'value':>9s} {'range':>15s}  ok",
    ]
    for k in STATISTICS:
        lo, hi = ranges[k]
        ok = lo <= round(stats[k], 1) <= hi
        lines.append(f"{_LABELS[k]:38s} {stats[k]:9.1f} {f'{lo:g} - {hi:g}':>15s}  {'yes' if ok else 'NO'}")
    lines.append(f"result: {'PASS' if rep['pass'] else 'FAIL'}   (wall {rep['wall_s']:.2f} s)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m models.en50318", description=__doc__.split("\n")[0])
    parser.add_argument("--speed", type=int, default=300, choices=sorted(REFERENCE_RANGES), help="km/h")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--time-step", type=float, default=SimulationSettings.time_step_s, help="s")
    parser.add_argument("--element-length", type=float, default=SimulationSettings.element_length_m, help="m")
    parser.add_argument("--spectral-radius", type=float, default=SimulationSettings.spectral_radius)
    args = parser.parse_args(argv)
    try:
        settings = SimulationSettings(
            time_step_s=args.time_step,
            element_length_m=args.element_length,
            spectral_radius=args.spectral_radius,
        )
    except ValueError as exc:
        parser.error(str(exc))
    rep = report(args.speed, settings)
    print(json.dumps(rep) if args.json else format_table(rep))
    return 0 if rep["pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
