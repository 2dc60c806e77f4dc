"""Real line layouts: spans of different lengths, dropper layouts and pre-sags (models.line.Span)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from models.assessment import line_dropper_ids, line_dropper_spans
from models.catenary import build_model
from models.dynamics import SimulationSettings, simulate
from models.en50318 import evaluate
from models.line import Line, Span
from models.pantograph import Train
from models.presets import EN50318_LINE, EN50318_PANTOGRAPH
from models.simulation import spans_section_m

SPAN_45 = Span(45.0, (4.0, 11.0, 18.0, 27.0, 34.0, 41.0), 0.0)
SPAN_60 = Span(60.0, tuple(4.5 + 6.375 * i for i in range(9)), 0.030)
SPAN_63 = Span(63.5, (5.0, 12.0, 19.0, 26.0, 31.75, 37.5, 44.5, 51.5, 58.5), 0.055)
SPAN_54 = Span(54.0, (4.5, 11.5, 18.5, 27.0, 35.5, 42.5, 49.5), 0.030)
LAYOUT = (SPAN_45, SPAN_60, SPAN_63, SPAN_54)


def non_uniform_line(**changes: object) -> Line:
    return dataclasses.replace(EN50318_LINE, spans=LAYOUT, **changes)


def test_a_non_uniform_line_is_laid_out_span_by_span() -> None:
    line = non_uniform_line()
    assert line.n_spans == 4
    assert line.support_positions_m == (0.0, 45.0, 105.0, 168.5, 222.5)
    assert line.length_m == 222.5
    assert line.droppers_per_span == (6, 9, 9, 7)
    assert line.model_extent_m == (-45.0, 276.5)
    ids = line_dropper_ids(line)
    assert len(ids) == 31 and ids[5] == "1-6" and ids[6] == "2-1" and ids[-1] == "4-7"
    assert line_dropper_spans(line).tolist() == [1] * 6 + [2] * 9 + [3] * 9 + [4] * 7
    assert spans_section_m(line, (2, 3)) == (45.0, 168.5)
    # the requested profile: each span's own parabola
    assert line.presag_profile_m(105.0 + 31.75) == pytest.approx(-0.055)
    assert line.presag_profile_m(45.0 + 30.0) == pytest.approx(-0.030)
    assert line.presag_profile_m(22.5) == pytest.approx(0.0)
    assert line.presag_profile_m(-22.5) == pytest.approx(0.0)  # the anchor span copies span 1
    assert line.presag_profile_m(222.5 + 27.0) == pytest.approx(-0.030)  # and the last one span 4


def test_identical_spans_make_the_uniform_line() -> None:
    span = Span(EN50318_LINE.span_length_m, EN50318_LINE.dropper_positions_m, 0.0)
    line = dataclasses.replace(EN50318_LINE, spans=(span,) * EN50318_LINE.n_spans)
    assert line == EN50318_LINE and hash(line) == hash(EN50318_LINE)
    uniform = build_model(EN50318_LINE)
    same = build_model(line)
    np.testing.assert_array_equal(same.static.displacement_m, uniform.static.displacement_m)
    np.testing.assert_array_equal(same.design.length_m, uniform.design.length_m)


def test_the_general_layout_reproduces_the_uniform_mesh() -> None:
    """A uniform line and a line of the same spans but one dropper moved by 1 mm differ there only."""
    moved = Span(60.0, (4.501, *EN50318_LINE.dropper_positions_m[1:]), 0.0)
    spans = (moved, *[Span(60.0, EN50318_LINE.dropper_positions_m, 0.0)] * 9)
    line = dataclasses.replace(EN50318_LINE, spans=spans)
    assert line.spans is not None
    a, b = build_model(EN50318_LINE).mesh, build_model(line).mesh
    assert a.dropper_nodes.size == b.dropper_nodes.size
    differ = np.flatnonzero(a.x_m[a.dropper_nodes] != b.x_m[b.dropper_nodes])
    # the moved dropper in span 1 and its copy in the anchor span before it
    np.testing.assert_allclose(b.x_m[b.dropper_nodes[differ]], [-55.499, 4.501], atol=1e-12)


def test_dropper_design_meets_every_spans_presag() -> None:
    model = build_model(non_uniform_line())
    assert model.static.presag_error_m < 1e-3
    assert model.static.presag_error_m < 1e-9  # in fact to round-off
    assert not model.static.slack.any()
    x = model.mesh.x_m[model.mesh.dropper_nodes]
    cw = model.static.displacement_m[model.mesh.dof(model.mesh.dropper_nodes, 1)]
    mid63 = np.argmin(np.abs(x - (105.0 + 31.75)))
    assert cw[mid63] == pytest.approx(-0.055, abs=1e-9)
    # vertical equilibrium of the whole model: the supports carry every weight
    d = model.design
    line = model.line
    lo, hi = line.model_extent_m
    wires = (line.messenger.mass_per_length_kg_m + line.contact.mass_per_length_kg_m) * 9.81 * (hi - lo)
    clamps = (line.dropper_clamp_mass_mw_kg + line.dropper_clamp_mass_cw_kg) * 9.81 * x.size
    arms = line.steady_arm.mass_kg * 9.81 * model.mesh.support_nodes.size
    total = d.cw_support_force_n.sum() + d.mw_support_force_n.sum() + d.end_force_n.sum()
    assert total == pytest.approx(wires + clamps + arms, rel=1e-12)


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"spans": ()}, "spans"),
        ({"spans": (SPAN_45, "60")}, r"spans\[1\]"),
        ({"spans": (SPAN_45, Span(60.0, (), 1.5))}, r"spans\[1\]\.contact_wire_presag_m"),
        # a span without droppers among spans with: its contact wire would hang free, 0.298 m
        ({"spans": (SPAN_45, Span(60.0, (), 0.05))}, r"^spans\[1\]\.dropper_positions_m: .* 0\.298 m"),
    ],
)
def test_bad_layouts_are_refused_by_name(changes: dict[str, object], field: str) -> None:
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(EN50318_LINE, **changes)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"length_m": 0.0}, "length_m"),
        ({"length_m": 2000.0}, "length_m"),
        ({"dropper_positions_m": (4.0, 4.02)}, r"dropper_positions_m\[1\]"),  # overlapping
        ({"dropper_positions_m": (4.0, 61.0)}, r"dropper_positions_m\[1\]"),  # span shorter than the layout
        ({"dropper_positions_m": (float("nan"),)}, r"dropper_positions_m\[0\]"),
        ({"contact_wire_presag_m": -0.01}, "contact_wire_presag_m"),
        ({"dropper_positions_m": None}, "^dropper_positions_m: must be a sequence"),  # were TypeErrors
        ({"dropper_positions_m": 30.0}, "^dropper_positions_m: must be a sequence"),
        ({"dropper_positions_m": {30.0: 1}}, "^dropper_positions_m: must be a sequence"),  # was read as ()
    ],
)
def test_bad_spans_are_refused_by_name(kwargs: dict[str, object], field: str) -> None:
    base: dict[str, object] = {"length_m": 60.0, "dropper_positions_m": (4.5, 30.0), "contact_wire_presag_m": 0.0}
    with pytest.raises(ValueError, match=field):
        Span(**{**base, **kwargs})  # type: ignore[arg-type]


def test_element_longer_than_the_shortest_span_is_refused() -> None:
    with pytest.raises(ValueError, match="element_length_m"):
        build_model(non_uniform_line(), element_length_m=50.0)


def test_a_short_run_on_a_non_uniform_line_is_plausible() -> None:
    """200 km/h over the four spans, coarse: the mean contact force over spans 2-3 is within a
    few N of the static 120 N, the force stays positive and the statistics are finite."""
    line = non_uniform_line()
    settings = SimulationSettings(time_step_s=2e-3, element_length_m=1.0)
    result = simulate(line, Train.single(200 / 3.6, EN50318_PANTOGRAPH), settings)
    stats = evaluate(result, spans_section_m(line, (2, 3)))
    assert abs(stats.mean_n - 120.0) < 5.0
    assert 5.0 < stats.std_n < 40.0
    assert stats.min_n > 0.0 and stats.contact_loss_pct == 0.0
    assert result.dropper_force_n.shape[0] == 31
    assert result.static_presag_error_m < 1e-9
