"""EN 50318:2002 validation: evaluation of a run and the reference-model command.

Evaluation (EN 50318:2002 as applied in the seed paper, section 4): the contact force is
low-pass filtered with an ideal filter at 20 Hz (the default of :class:`ContactForceFilter`;
a Butterworth low-pass or no filter are options); the statistics are taken over the analysis
section (spans 5 and 6 of the 10-span reference line); the uplift is the largest contact-wire
uplift at the three supports bounding that section over the whole run (all pantographs; the
uplift of each pantograph over its own passage is reported alongside); contact loss is the share of time in the
section with zero (unfiltered) contact force.

Command::

    python -m models.en50318 --speed 300 [--json] [--time-step 0.001] [--element-length 0.5]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .dynamics import CatenaryResult, SimulationSettings, simulate
from .fe import FloatArray
from .line import is_real, require, require_finite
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


FilterKind = Literal["ideal", "butterworth", "none"]
FilterPhase = Literal["zero", "causal"]
MAX_BUTTERWORTH_ORDER = 10


@dataclass(frozen=True)
class ContactForceFilter:
    """The low-pass filter applied to the contact force before its statistics are taken.

    The filter acts on the whole contact history of the pantograph (its mean removed and added
    back, so the mean is kept exactly); the statistics are then taken over the section.
    """

    kind: FilterKind = "ideal"
    """``"ideal"`` (default): brick-wall band limit, every Fourier component above the cut-off
    zeroed (EN 50318:2002 as applied in the seed paper, section 4; the results in the 2002
    reference ranges were obtained so). ``"butterworth"``: a Butterworth low-pass of
    :attr:`order` at :attr:`cutoff_hz` (scipy.signal.butter, second-order sections), run as
    :attr:`phase` says; published results after the 2002 edition mostly state a Butterworth
    low-pass. The reference data here does not say which order or phase EN 50318:2018 implies;
    it reports that a 4th-order zero-phase Butterworth at 20 Hz gives sigma about 1 N lower than
    the ideal filter on the 2002 reference model. ``"none"``: the raw contact force."""
    cutoff_hz: float = FILTER_CUTOFF_HZ
    """Cut-off frequency [Hz]: the band edge of the ideal filter, the -3 dB frequency of one
    Butterworth pass (so -6 dB for the zero-phase forward-backward pair). Ignored for "none"."""
    order: int = 4
    """Butterworth order (1..10) of one pass; the zero-phase pair's magnitude is that of a
    single pass squared (twice the roll-off, 2 x order x 20 dB/decade)."""
    phase: FilterPhase = "zero"
    """Butterworth only: ``"zero"`` runs the filter forward and backward (scipy.signal.sosfiltfilt,
    its default odd-extension padding): no phase shift, so the peaks stay where the wire has
    them; ``"causal"`` runs it forward once (scipy.signal.sosfilt, started in steady state at
    the first sample), as a measuring system's analogue filter would, with its phase lag."""

    def __post_init__(self) -> None:
        require(
            self.kind in ("ideal", "butterworth", "none"),
            "kind",
            f"must be 'ideal', 'butterworth' or 'none', got {self.kind!r}",
        )
        require(self.phase in ("zero", "causal"), "phase", f"must be 'zero' or 'causal', got {self.phase!r}")
        require(
            isinstance(self.cutoff_hz, (int, float)) and not isinstance(self.cutoff_hz, bool),
            "cutoff_hz",
            "must be a number",
        )
        require(
            bool(np.isfinite(self.cutoff_hz)) and self.cutoff_hz > 0.0,
            "cutoff_hz",
            f"must be > 0 Hz, got {self.cutoff_hz}",
        )
        require(
            isinstance(self.order, int)
            and not isinstance(self.order, bool)
            and 1 <= self.order <= MAX_BUTTERWORTH_ORDER,
            "order",
            f"must be an integer in 1..{MAX_BUTTERWORTH_ORDER}, got {self.order!r}",
        )
        if self.kind != "butterworth":  # a setting that would be ignored is an error, as over HTTP
            require(self.order == 4, "order", f"is the Butterworth filter's; leave it at 4 with kind={self.kind!r}")
            require(
                self.phase == "zero",
                "phase",
                f"is the Butterworth filter's; leave it at 'zero' with kind={self.kind!r}",
            )

    def apply(self, signal: FloatArray, dt_s: float) -> FloatArray:
        """The filtered signal (same length), sampled at ``dt_s``."""
        require(is_real(dt_s) and math.isfinite(dt_s) and dt_s > 0, "dt_s", f"must be a time step > 0 s, got {dt_s!r}")
        try:
            signal = np.asarray(signal, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError("signal: must be a 1-D array of numbers") from None
        require(
            signal.ndim == 1 and signal.size > 0, "signal", f"must be a non-empty 1-D array, got shape {signal.shape}"
        )
        require(bool(np.isfinite(signal).all()), "signal", "must be finite (no NaN or inf)")
        if self.kind == "none":
            return signal.copy()
        if self.kind == "ideal":
            return ideal_lowpass(signal, dt_s, self.cutoff_hz)
        fs = 1.0 / dt_s
        require(
            self.cutoff_hz < 0.5 * fs,
            "cutoff_hz",
            f"must be below the Nyquist frequency {0.5 * fs:g} Hz of the run's time step, got {self.cutoff_hz:g}",
        )
        # imported here: scipy.signal takes about 0.6 s to import, half of the start of every
        # spawned member process, and only this optional filter needs it
        import scipy.signal as sps

        sos = sps.butter(self.order, self.cutoff_hz, btype="lowpass", fs=fs, output="sos")
        if self.phase == "zero":
            padlen = 3 * (2 * sos.shape[0] + 1)  # sosfiltfilt's default; shorter signals are refused
            require(signal.size > padlen, "cutoff_hz", f"the signal needs more than {padlen} samples to be filtered")
            return np.asarray(sps.sosfiltfilt(sos, signal))
        zi = sps.sosfilt_zi(sos) * signal[0]
        return np.asarray(sps.sosfilt(sos, signal, zi=zi)[0])


IDEAL_20_HZ = ContactForceFilter()
"""The EN 50318:2002 evaluation filter (the default)."""


@dataclass(frozen=True)
class ContactStatistics:
    mean_n: float
    std_n: float
    stat_max_n: float
    stat_min_n: float
    max_n: float
    min_n: float
    uplift_max_mm: float
    """Largest contact-wire uplift at the section's supports over the whole run, whatever
    pantograph caused it (the EN 50318:2002 statistic for one pantograph; with several, the same
    number for each of them)."""
    contact_loss_pct: float
    uplift_passage_max_mm: float = float("nan")
    """Largest uplift at the section's supports while this pantograph passes them: at each support,
    over the time its contact point is within half the support spacing of it (the per-pantograph
    uplift of multi-pantograph evaluations). Not one of :data:`STATISTICS` (no reference range)."""

    def as_dict(self) -> dict[str, float]:
        return {k: float(getattr(self, k)) for k in STATISTICS}


def evaluate(
    result: CatenaryResult,
    section_m: tuple[float, float],
    pantograph: int = 0,
    cutoff_hz: float = FILTER_CUTOFF_HZ,
    force_filter: ContactForceFilter | None = None,
) -> ContactStatistics:
    """EN 50318 statistics of one pantograph's contact force over the section [start, end] m.

    ``force_filter`` (default: the ideal low-pass at ``cutoff_hz``) is applied to the contact
    force before the force statistics; contact loss counts the unfiltered force.
    """
    if force_filter is None:
        force_filter = ContactForceFilter(cutoff_hz=cutoff_hz)
    else:
        require(
            cutoff_hz == FILTER_CUTOFF_HZ,
            "cutoff_hz",
            "give the cut-off in force_filter.cutoff_hz when a force_filter is given",
        )
    n_p = result.contact_force_n.shape[0]
    require(
        isinstance(pantograph, int | np.integer) and not isinstance(pantograph, bool) and 0 <= pantograph < n_p,
        "pantograph",
        f"must be a pantograph index in 0..{n_p - 1} (0: the leading one), got {pantograph!r}",
    )
    require(np.shape(section_m) == (2,), "section_m", f"must be (start, end) [m], got {section_m!r}")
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
    filtered = force_filter.apply(raw - raw.mean(), result.time_step_s) + raw.mean()
    # the section's ends inclusive, to the positions' round-off (v t put the sample at 240 m at
    # 239.99999999999997 and left it out: 1440 samples where [240, 360] m holds 1441)
    tol = 1e-9 * max(abs(start), abs(end), 1.0)
    sel = (pos[on] >= start - tol) & (pos[on] <= end + tol)
    f_sec = filtered[sel]
    mean, std = float(f_sec.mean()), float(f_sec.std())
    at = (result.support_x_m >= start - 1e-6) & (result.support_x_m <= end + 1e-6)
    uplift = float(np.max(result.support_uplift_m[at])) if np.any(at) else float("nan")
    passage = float("nan")
    if np.any(at):
        xs = result.support_x_m
        half = 0.5 * float(np.min(np.diff(xs))) if xs.size > 1 else np.inf
        peaks = [
            float(np.max(result.support_uplift_m[s, near]))
            for s in np.flatnonzero(at)
            if np.any(near := on & (np.abs(pos - xs[s]) <= half))
        ]
        passage = max(peaks) if peaks else float("nan")
    return ContactStatistics(
        mean_n=mean,
        std_n=std,
        stat_max_n=mean + 3 * std,
        stat_min_n=mean - 3 * std,
        max_n=float(f_sec.max()),
        min_n=float(f_sec.min()),
        uplift_max_mm=1000.0 * uplift,
        contact_loss_pct=100.0 * float(np.mean(raw[sel] <= 0.0)),
        uplift_passage_max_mm=1000.0 * passage,
    )


def reference_section_m() -> tuple[float, float]:
    """Spans 5 and 6 of the reference line."""
    span = EN50318_LINE.span_length_m
    return 4 * span, 6 * span


def check_ranges(stats: ContactStatistics, speed_kmh: int) -> dict[str, bool]:
    """Whether each statistic lies inside its EN 50318:2002 reference range (Table 1), bounds
    included, as computed (not rounded first: a value rounded to the table's 0.1 would let
    sigma = 31.04 N pass 26-31 N, and a contact loss of 0.04 % pass the standard's 0 %)."""
    ranges = REFERENCE_RANGES[speed_kmh]
    values = stats.as_dict()
    return {k: ranges[k][0] <= values[k] <= ranges[k][1] for k in STATISTICS}


def run_reference(
    speed_kmh: float, settings: SimulationSettings | None = None
) -> tuple[CatenaryResult, ContactStatistics]:
    """The EN 50318:2002 reference line and pantograph at ``speed_kmh``."""
    require_finite(speed_kmh, "speed_kmh")
    require(speed_kmh > 0, "speed_kmh", f"must be > 0 km/h, got {speed_kmh!r}")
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
        "within": passed,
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
        ok = bool(rep["within"][k])  # type: ignore[index]
        lines.append(f"{_LABELS[k]:38s} {stats[k]:9.1f} {f'{lo:g} - {hi:g}':>15s}  {'yes' if ok else 'NO'}")
    lines.append(f"result: {'PASS' if rep['pass'] else 'FAIL'}   (wall {rep['wall_s']:.2f} s)")
    return "\n".join(lines)


CLI_MAX_STEPS = 1_000_000
"""The most time steps the command takes (0.6 us steps asked for 10 GiB); the service's own limit
is DROPPERLIFE_MAX_TIME_STEPS."""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m models.en50318",
        description=__doc__.split("\n")[0],
        epilog="exit status: 0 every statistic inside its range, 1 one outside, 2 a usage error",
    )
    parser.add_argument("--speed", type=int, default=300, choices=sorted(REFERENCE_RANGES), help="km/h")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--time-step", type=float, default=SimulationSettings.time_step_s, help="s")
    parser.add_argument("--element-length", type=float, default=SimulationSettings.element_length_m, help="m")
    parser.add_argument(
        "--spectral-radius",
        type=float,
        default=SimulationSettings.spectral_radius,
        help="generalized-alpha rho_inf in [0, 1] (1: no numerical damping)",
    )
    args = parser.parse_args(argv)
    try:
        settings = SimulationSettings(
            time_step_s=args.time_step,
            element_length_m=args.element_length,
            spectral_radius=args.spectral_radius,
        )
    except ValueError as exc:
        parser.error(str(exc))
    steps = EN50318_LINE.length_m / (args.speed / 3.6) / settings.time_step_s
    if steps > CLI_MAX_STEPS:
        parser.error(
            f"--time-step: {steps:.0f} steps for the passage exceed {CLI_MAX_STEPS} (a step of at least "
            f"{EN50318_LINE.length_m / (args.speed / 3.6) / CLI_MAX_STEPS:.2g} s)"
        )
    try:
        rep = report(args.speed, settings)
    except ValueError as exc:  # e.g. an element longer than a span
        parser.error(str(exc))
    print(json.dumps(rep) if args.json else format_table(rep))
    return 0 if rep["pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
