"""The catenary-pantograph simulation alone (models.simulation): the same numbers as simulate + evaluate."""

from __future__ import annotations

import dataclasses
import re

import pytest

from models import simulation as simulation_module
from models.dynamics import SimulationSettings, simulate
from models.en50318 import check_ranges, evaluate, reference_section_m, run_reference
from models.pantograph import Train
from models.presets import EN50318_LINE, EN50318_PANTOGRAPH
from models.simulation import check_sections, run_simulation, spans_section_m

SHORT = dataclasses.replace(EN50318_LINE, n_spans=4)


def test_the_default_section_is_the_reference_section_and_the_statistics_are_unchanged() -> None:
    """On the EN 50318 line the default section is spans 5-6; the statistics are exactly those of
    the reference run, still inside every EN 50318:2002 range at 300 km/h."""
    assert spans_section_m(EN50318_LINE) == reference_section_m()
    sim = run_simulation(EN50318_LINE, Train.single(300 / 3.6, EN50318_PANTOGRAPH))
    _, reference = run_reference(300)
    assert sim.sections_m == (reference_section_m(),)
    assert sim.statistics == ((reference,),)
    assert all(check_ranges(sim.statistics[0][0], 300).values())


def test_every_pantograph_and_section_equals_simulate_plus_evaluate() -> None:
    train = Train(
        speed_m_s=250 / 3.6,
        pantographs=(EN50318_PANTOGRAPH, EN50318_PANTOGRAPH),
        pantograph_offsets_m=(0.0, 60.0),
    )
    sections = [(60.0, 180.0), (120.0, 240.0)]
    sim = run_simulation(SHORT, train, sections=sections)
    direct = simulate(SHORT, train)
    assert sim.sections_m == ((60.0, 180.0), (120.0, 240.0))
    for p in range(2):
        for s, section in enumerate(sections):
            assert sim.statistics[p][s] == evaluate(direct, section, pantograph=p)
    rows = sim.table()
    assert [(r["pantograph"], r["section_m"]) for r in rows] == [(p, list(s)) for p in range(2) for s in sections]
    assert rows[3]["mean_n"] == sim.statistics[1][1].mean_n


@pytest.mark.parametrize(
    ("sections", "message"),
    [
        ([(100.0, 100.0)], "sections[0]: start must be before end"),
        ([(100.0, 100.5)], "sections[0]: must be at least 1 m long"),
        ([(0.0, 60.0), (200.0, 250.0)], "sections[1]: must lie on the line, 0 to 240 m"),
        ([(-1.0, 60.0)], "sections[0]: must lie on the line"),
        ([], "sections: at least one section"),
        ([(0.0, 50.0, 60.0)], "sections[0]: must be a (start, end) pair of positions [m], got (0.0, 50.0, 60.0)"),
        ([(0.0, "60")], "sections[0]: must be a (start, end) pair"),
    ],
)
def test_a_section_off_the_line_or_backwards_names_itself(sections: list[tuple[float, float]], message: str) -> None:
    with pytest.raises(ValueError, match=re.escape(message)):
        check_sections(SHORT, sections)


def test_spans_give_their_section() -> None:
    assert spans_section_m(SHORT, (2, 3)) == (60.0, 180.0)
    assert spans_section_m(dataclasses.replace(SHORT, n_spans=1)) == (0.0, 60.0)
    with pytest.raises(ValueError, match="spans: must satisfy"):
        spans_section_m(SHORT, (3, 5))


@pytest.mark.parametrize(
    ("settings", "run"),
    [(SimulationSettings(run_from_m=150.0), "[150, 240]"), (SimulationSettings(run_to_m=100.0), "[0, 100]")],
)
def test_a_section_outside_the_run_is_refused_before_anything_is_simulated(
    settings: SimulationSettings, run: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The pantographs all run over [run_from_m, run_to_m]; a section beyond it was found only
    after the whole passage, naming ``section_m``, which run_simulation has not."""

    def not_called(*args: object, **kwargs: object) -> None:
        raise AssertionError("simulated")

    monkeypatch.setattr(simulation_module, "simulate", not_called)
    with pytest.raises(ValueError, match=r"^sections\[0\]: \[60, 180\] m must lie in the run, .* = " + re.escape(run)):
        run_simulation(SHORT, Train.single(80.0, EN50318_PANTOGRAPH), settings, sections=[(60.0, 180.0)])
