"""The stepping window (SimulationSettings.window_behind_m / window_ahead_m): its absorbing edges
against the closed form of a string's end dashpot, and window against full line."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.sparse.linalg as spla

import models.catenary_stepper as catenary_stepper
import models.dynamics as dynamics
from models.catenary import build_model
from models.catenary_stepper import _Stepper
from models.dynamics import SimulationSettings, simulate
from models.en50318 import evaluate
from models.fe import CW, dof
from models.line import Line, Wire
from models.pantograph import Train
from models.presets import EN50318_LINE, EN50318_PANTOGRAPH

STRING = Line(
    n_spans=1,
    span_length_m=300.0,
    dropper_positions_m=(),
    system_height_m=1.2,
    messenger=Wire(16_000.0, 1.07, 131.7),
    contact=Wire(20_000.0, 1.35, 195.0),
    anchor_spans=0,
)


def _pulse_runs(edge: str, scale: float, monkeypatch: pytest.MonkeyPatch) -> tuple[float, float]:
    """A bump on the CW, 40 m from a window edge at x = 140 m; returns the largest difference of
    window and full line inside the block (more than 5 m from the edge) after the half running
    into the edge has left it, and the half's amplitude."""
    model = build_model(STRING, element_length_m=0.25)
    settings = SimulationSettings(time_step_s=2.5e-4)
    stepper = _Stepper(model, Train.single(1.0, EN50318_PANTOGRAPH), settings)
    x_nodes = model.mesh.x_m
    cw_w = model.to_free(dof(np.arange(1, x_nodes.size - 1), CW))
    centre = 100.0 if edge == "ahead" else 180.0
    amplitude = 0.01
    x0 = model.static.displacement_m[model.free].copy()
    x0[cw_w] += amplitude * np.exp(-0.5 * ((x_nodes[1:-1] - centre) / 2.0) ** 2)
    a0 = spla.spsolve(model.mass.tocsc(), model.constant_force_n - model.stiffness @ x0)
    n_steps = 2800  # 0.7 s: the half reaches the edge at 0.33 s and is 45 m past it at the end
    # a pantograph off the wire, standing still, only places the window: its edge at 140 m
    positions = np.full((1, n_steps), 40.0 if edge == "ahead" else 240.0)
    window = (None, 100.0) if edge == "ahead" else (100.0, None)
    off = np.zeros((1, n_steps), bool)
    monkeypatch.setattr(catenary_stepper, "EDGE_IMPEDANCE_SCALE", scale)
    _, full = stepper.run(x0, positions, off, cw_w, a0=a0)
    _, win = stepper.run(x0, positions, off, cw_w, a0=a0, window_m=window)
    x_edge = x_nodes[stepper.edge_node(140.0)]
    inside = x_nodes[1:-1] < x_edge - 5.0 if edge == "ahead" else x_nodes[1:-1] > x_edge + 5.0
    diff = np.abs(win[-1, 0, inside] - full[-1, 0, inside]).max()
    return float(diff), amplitude / 2


@pytest.mark.parametrize("edge", ["ahead", "behind"])
def test_a_wave_leaves_through_the_window_edge_unreflected(edge: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Dashpot Z_d = sqrt(T rho) = Z: reflection coefficient (Z - Z_d) / (Z + Z_d) = 0. Measured:
    0.06 % of the incident amplitude (energy 4e-7); asserted below 1 %."""
    diff, incident = _pulse_runs(edge, 1.0, monkeypatch)
    assert diff < 0.01 * incident


@pytest.mark.parametrize("scale", [3.0, 0.5])
def test_the_edge_reflects_as_a_string_end_dashpot_does(scale: float, monkeypatch: pytest.MonkeyPatch) -> None:
    """A dashpot s times the impedance reflects |1 - s| / (1 + s) of the amplitude (3: 0.5, measured
    0.496; 0.5: 1/3, measured 0.330)."""
    diff, incident = _pulse_runs("ahead", scale, monkeypatch)
    assert diff / incident == pytest.approx(abs(1 - scale) / (1 + scale), abs=0.01)


def test_a_window_covering_the_whole_line_is_the_full_line_exactly() -> None:
    line = dataclasses.replace(EN50318_LINE, n_spans=3)
    train = Train.single(300 / 3.6, EN50318_PANTOGRAPH)
    full = simulate(line, train, SimulationSettings())
    win = simulate(line, train, SimulationSettings(window_behind_m=1e4, window_ahead_m=1e4))
    for name in ("contact_force_n", "mw_height_m", "cw_height_m", "dropper_force_n", "support_uplift_m"):
        assert np.array_equal(getattr(full, name), getattr(win, name), equal_nan=True), name


@pytest.mark.parametrize("window", [(200.0, 200.0), (None, 200.0), (200.0, None)])
def test_window_agrees_with_the_full_line_on_the_reference_line(window: tuple[float | None, float | None]) -> None:
    """EN 50318 line, 300 km/h, a 200 m window (both edges move along the line; the leading one
    leaves it at its end, where the block becomes the rest of the line): what
    the edges and the block's moves do never reaches the pantograph (a wrong held force or cut
    would send a wave there at c - v within 5 s): the contact force within 1e-3 N at every step,
    the statistics within 1e-5."""
    train = Train.single(300 / 3.6, EN50318_PANTOGRAPH)
    section = (4 * EN50318_LINE.span_length_m, 6 * EN50318_LINE.span_length_m)
    full = simulate(EN50318_LINE, train, SimulationSettings())
    win = simulate(EN50318_LINE, train, SimulationSettings(window_behind_m=window[0], window_ahead_m=window[1]))
    assert np.nanmax(np.abs(win.contact_force_n - full.contact_force_n)) < 1e-3
    a, b = evaluate(full, section), evaluate(win, section)
    for key in ("mean_n", "std_n", "stat_max_n", "uplift_max_mm"):
        assert getattr(b, key) == pytest.approx(getattr(a, key), rel=1e-5), key
    if window[0] is None:
        return
    # the wire the block left behind keeps its last position at rest: its records stop changing
    behind = full.dropper_x_m < 100.0
    assert np.all(win.mw_height_m[behind, -1000:] == win.mw_height_m[behind, -1:])
    assert np.all(win.mw_velocity_m_s[behind, -1000:] == 0.0)


@pytest.mark.parametrize("name", ["window_behind_m", "window_ahead_m"])
def test_a_window_length_may_be_a_numpy_number(name: str) -> None:  # was refused as "got 700"
    for value in (np.int64(700), np.float64(700.0)):
        assert getattr(SimulationSettings(**{name: value}), name) == 700


@pytest.mark.parametrize("name", ["window_behind_m", "window_ahead_m"])
@pytest.mark.parametrize("value", [0.0, 5.0, -100.0, float("inf"), float("nan"), True])
def test_bad_window_lengths_are_refused(name: str, value: float) -> None:
    with pytest.raises(ValueError, match=f"^{name}:"):
        SimulationSettings(**{name: value})


@pytest.mark.parametrize("moment", [False, True])
def test_counting_only_the_moving_part_of_a_history_changes_no_damage(moment: bool) -> None:
    """run_member counts a dropper's history from its leading plateau's last sample to its
    trailing plateau's first (models.assessment.moving_part): the same damage to the last bit."""
    from fatigue import Section, preset_curve
    from fatigue.assessment import assess_history
    from models.assessment import moving_part

    rng = np.random.default_rng(3)
    force = np.concatenate([np.full(500, 120.0), 120.0 + 40.0 * rng.standard_normal(300), np.full(700, 95.0)])
    mom = np.concatenate([np.zeros(450), 0.2 * rng.standard_normal(380), np.full(670, 0.05)]) if moment else None
    part = moving_part(force, mom)
    assert (part.start, part.stop) == ((449, 831) if moment else (499, 801))
    curve = preset_curve("illustrative-dropper-wire-stress-k5" if moment else "illustrative-dropper-load-k5")
    section = Section.stranded_wire() if moment else None
    whole = assess_history(force, mom, curve=curve, section=section)
    cut = assess_history(force[part], None if mom is None else mom[part], curve=curve, section=section)
    assert cut.damage_per_passage == whole.damage_per_passage
    assert moving_part(np.full(10, 3.0), None) == slice(0, 1)


@pytest.mark.slow
def test_the_documented_window_on_30_spans_is_the_full_line_at_the_pantograph() -> None:
    """The documented lengths (2 (c - v) 11 spans / v: 617 m each side at 300 km/h) on the
    reference line extended to 30 spans: both edges move, yet what the window leaves out has not
    come back to the pantograph by the end of the run (docs/catenary.md, "Stepping window"):
    contact force within 0.01 N at every step (measured: below 0.001 N)."""
    line = dataclasses.replace(EN50318_LINE, n_spans=30)
    train = Train.single(300 / 3.6, EN50318_PANTOGRAPH)
    behind, ahead = dynamics.window_lengths_m(line, train.speed_m_s)
    assert behind == ahead == pytest.approx(617.0, abs=0.1)
    full = simulate(line, train, SimulationSettings())
    win = simulate(line, train, SimulationSettings(window_behind_m=behind, window_ahead_m=ahead))
    assert np.nanmax(np.abs(win.contact_force_n - full.contact_force_n)) < 0.01


def test_the_documented_window_needs_a_train_slower_than_the_waves() -> None:
    """2 (c - v) T_b has no meaning at or above the wave speed: refused, naming the speed."""
    c = max(EN50318_LINE.contact.wave_speed_m_s, EN50318_LINE.messenger.wave_speed_m_s)
    assert dynamics.window_lengths_m(EN50318_LINE, 0.999 * c)[0] == dynamics.MIN_WINDOW_EDGE_M
    with pytest.raises(ValueError, match=r"^speed_m_s: the stepping window needs a train slower"):
        dynamics.window_lengths_m(EN50318_LINE, c)


def test_a_window_on_a_stitched_line_is_refused() -> None:
    """The window's edges cut the messenger's and contact wire's beam elements only: on a line
    with stitch wires it is refused, naming the option, rather than stepping a wrong block."""
    from models.elasticity import comparison_lines
    from models.pantograph import Train
    from models.presets import EN50318_PANTOGRAPH

    _, stitched = comparison_lines(3)
    with pytest.raises(ValueError, match=r"^window_behind_m: the stepping window is not available"):
        simulate(
            build_model(stitched),
            Train.single(250 / 3.6, EN50318_PANTOGRAPH),
            SimulationSettings(window_behind_m=500.0, window_ahead_m=1000.0),
        )
