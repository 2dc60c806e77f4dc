"""The catenary-pantograph simulation alone, with its EN 50318 statistics (no droppers, no fatigue).

:func:`run_simulation` runs :func:`models.dynamics.simulate` and evaluates, for every pantograph
and every analysis section, the contact-force statistics of EN 50318:2002 as
:func:`models.en50318.evaluate` takes them (20 Hz ideal low-pass filter by default, or the
``force_filter`` given; mean, standard deviation, statistical and actual extremes, largest
uplift at the supports in the section, the uplift over each pantograph's own passage, contact
loss). The default section is the middle two spans, as the assessment's
(:func:`models.assessment.analysis_section_m`); on the 10-span reference line that is spans 5-6,
the section of EN 50318:2002's reference model (:func:`models.en50318.reference_section_m`).

Example::

    from models.pantograph import Train
    from models.presets import EN50318_LINE, EN50318_PANTOGRAPH
    from models.simulation import run_simulation

    sim = run_simulation(EN50318_LINE, Train.single(300 / 3.6, EN50318_PANTOGRAPH))
    sim.statistics[0][0].mean_n            # pantograph 0, section 0 (spans 5-6) [N]
    sim.catenary.contact_force_n           # the histories (models.dynamics.CatenaryResult)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .dynamics import CatenaryResult, SimulationSettings, simulate
from .en50318 import IDEAL_20_HZ, ContactForceFilter, ContactStatistics, evaluate
from .line import Line, is_real, require
from .pantograph import Train

Section = tuple[float, float]

MIN_SECTION_M = 1.0
"""Shortest analysis section [m] (at 500 km/h and a 5 ms step a sample every 0.7 m)."""


def spans_section_m(line: Line, spans: tuple[int, int] | None = None) -> Section:
    """The section [start, end] m along the line covering spans ``first..last`` (1-based,
    inclusive); None: the middle two spans (one on a one-span line)."""
    if spans is None:
        first = max(1, line.n_spans // 2)
        spans = (first, min(line.n_spans, first + 1))
    first, last = spans
    require(1 <= first <= last <= line.n_spans, "spans", f"must satisfy 1 <= first <= last <= {line.n_spans}")
    supports = line.support_positions_m
    return supports[first - 1], supports[last]


def _is_pair(section: Any) -> bool:
    """Whether ``section`` is two real numbers (a tuple, list or array)."""
    try:
        return np.shape(section) == (2,) and all(is_real(v) for v in section)
    except (ValueError, TypeError):  # ragged
        return False


def check_sections(line: Line, sections: Sequence[Section]) -> tuple[Section, ...]:
    """The sections as floats; ``ValueError("sections[i]: ...")`` for one that does not lie on
    the line (0 to its length), whose start is not before its end, or shorter than
    ``MIN_SECTION_M``."""
    out = []
    for i, section in enumerate(sections):
        require(
            _is_pair(section),
            f"sections[{i}]",
            f"must be a (start, end) pair of positions [m], got {section!r}",
        )
        start, end = section
        require(start < end, f"sections[{i}]", f"start must be before end, got [{start:g}, {end:g}] m")
        require(
            end - start >= MIN_SECTION_M,
            f"sections[{i}]",
            f"must be at least {MIN_SECTION_M:g} m long, got [{start:g}, {end:g}] m",
        )
        require(
            0.0 <= start and end <= line.length_m,
            f"sections[{i}]",
            f"must lie on the line, 0 to {line.length_m:g} m, got [{start:g}, {end:g}] m",
        )
        out.append((float(start), float(end)))
    require(len(out) > 0, "sections", "at least one section is needed")
    return tuple(out)


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """A catenary-pantograph run and its EN 50318 statistics.

    ``statistics[p][s]`` is pantograph ``p``'s (0 = the leading one) over ``sections_m[s]``,
    its force filtered by ``force_filter``.
    """

    catenary: CatenaryResult
    sections_m: tuple[Section, ...]
    statistics: tuple[tuple[ContactStatistics, ...], ...]
    force_filter: ContactForceFilter = IDEAL_20_HZ

    def table(self) -> list[dict[str, float | int | list[float]]]:
        """One row per pantograph and section: ``pantograph``, ``section_m``, the statistics and
        the uplift over the pantograph's own passage (``uplift_passage_max_mm``)."""
        return [
            {
                "pantograph": p,
                "section_m": list(section),
                **stats.as_dict(),
                "uplift_passage_max_mm": float(stats.uplift_passage_max_mm),
            }
            for p, row in enumerate(self.statistics)
            for section, stats in zip(self.sections_m, row, strict=True)
        ]


def statistics(
    result: CatenaryResult, sections: Sequence[Section], force_filter: ContactForceFilter | None = None
) -> tuple[tuple[ContactStatistics, ...], ...]:
    """EN 50318 statistics of every pantograph of ``result`` over every section, the contact force
    filtered by ``force_filter`` (default the 20 Hz ideal low-pass of EN 50318:2002)."""
    n = result.contact_force_n.shape[0]
    return tuple(
        tuple(evaluate(result, s, pantograph=p, force_filter=force_filter) for s in sections) for p in range(n)
    )


def run_simulation(
    line: Line,
    train: Train,
    settings: SimulationSettings | None = None,
    sections: Sequence[Section] | None = None,
    progress: Callable[[float], None] | None = None,
    force_filter: ContactForceFilter | None = None,
) -> SimulationResult:
    """Run ``train`` along ``line`` (:func:`models.dynamics.simulate`) and evaluate the contact
    force of each pantograph over each section per EN 50318:2002 (:func:`models.en50318.evaluate`).

    ``sections``: [start, end] pairs along the line [m] (default: the middle two spans,
    :func:`spans_section_m`); each must lie on the line with start < end (``ValueError`` naming
    ``sections[i]`` otherwise, before anything is simulated). ``progress(fraction)`` is called
    during the time stepping (it may raise to abort the run). ``force_filter``: the contact-force
    filter before the statistics (:class:`models.en50318.ContactForceFilter`; default the ideal
    20 Hz low-pass of EN 50318:2002, a Butterworth of any order and phase, or none).
    """
    chosen = check_sections(line, [spans_section_m(line)] if sections is None else sections)
    run_from, run_to = (SimulationSettings() if settings is None else settings).run_window_m(line)
    for i, (start, end) in enumerate(chosen):  # the pantographs all run over [run_from, run_to]
        require(
            run_from <= start and end <= run_to,
            f"sections[{i}]",
            f"[{start:g}, {end:g}] m must lie in the run, settings.run_from_m to run_to_m = "
            f"[{run_from:g}, {run_to:g}] m, so that every pantograph runs over it",
        )
    chosen_filter = IDEAL_20_HZ if force_filter is None else force_filter
    result = simulate(line, train, settings, progress=progress)
    stats = statistics(result, chosen, chosen_filter)
    return SimulationResult(catenary=result, sections_m=chosen, statistics=stats, force_filter=chosen_filter)
