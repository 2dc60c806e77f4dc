"""Stitch wires at the supports (stitched catenary): statics against hand calculations, elasticity,
dynamics against the brute-force solve, and bad input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fatigue import preset_curve
from models.assessment import Assessment, Ensemble, FatigueSetup, TrainType, assess, line_dropper_ids
from models.catenary import build_model
from models.catenary_kernel import _backward_update_banded, _rhs_forward_banded, backward_update, rhs_forward
from models.dropper_line import clamp_compliance
from models.dynamics import SimulationSettings, simulate
from models.elasticity import COMPARISON_STITCH, comparison_lines, elasticity_m_n, uniformity
from models.en50318 import evaluate
from models.fe import CW, MW, SW
from models.line import GRAVITY_M_S2, Span, StitchWire
from models.pantograph import Train
from models.presets import EN50318_PANTOGRAPH
from models.simulation import spans_section_m
from tests.test_catenary_dynamics import reference_run

G = GRAVITY_M_S2


def test_stitch_droppers_are_droppers_of_the_adjacent_spans_in_position_order() -> None:
    _, line = comparison_lines(4)
    assert line.droppers_per_span == (9, 9, 9, 9)
    pos, on_stitch = line.span_droppers(2)
    assert pos[0] == 4.5 and pos[-1] == 55.5 and on_stitch[0] and on_stitch[-1] and not any(on_stitch[1:-1])
    assert line_dropper_ids(line)[9:11] == ("2-1", "2-2")  # 2-1 hangs from the stitch wire of support 1
    model = build_model(line)
    mesh = model.mesh
    assert mesh.dofs_per_node == 5 and mesh.dropper_on_stitch is not None
    # the anchor spans' outer ends are wire ends: no stitch there, so 1 + 7 + 1 droppers inside
    assert int(mesh.dropper_on_stitch.sum()) == 2 * mesh.support_nodes.size


def test_stitch_wire_statics_match_the_string_hand_calculation() -> None:
    """At a middle support, with EI = 0 the stitch wire is a string between its two clamps A, B
    (span L = 18 m, tension T): its sag below the chord at x (from A) is
    sum_j P_j G(x, a_j) + rho g x (L - x) / (2 T), G(x, a) = x (L - a) / (T L) for x <= a, and the
    load on the messenger at A is sum_j P_j (L - a_j) / L + rho g L / 2 - T (w_B - w_A) / L, with
    P_j the stitch dropper's force plus its clamp's weight. Linear string elements are nodally
    exact, so both hold to round-off."""
    _, line = comparison_lines(4)
    st = line.stitch_wire
    assert st is not None
    model = build_model(line)
    mesh, u = model.mesh, model.static.displacement_m
    s = int(mesh.support_nodes[mesh.support_x_m == 120.0][0])
    x_s = mesh.x_m[s]
    big_l, t, rho = st.length_m, st.tension_n, st.mass_per_length_kg_m
    a_node, b_node = (int(np.argmin(np.abs(mesh.x_m - (x_s + d)))) for d in (-big_l / 2, big_l / 2))
    w_a, w_b = u[mesh.dof(a_node, MW)], u[mesh.dof(b_node, MW)]
    assert mesh.stitch_nodes is not None
    assert a_node not in mesh.stitch_nodes and a_node + 1 in mesh.stitch_nodes
    sel = np.flatnonzero(mesh.dropper_on_stitch & (np.abs(mesh.x_m[mesh.dropper_nodes] - x_s) < big_l / 2))
    assert sel.size == 2
    a_j = mesh.x_m[mesh.dropper_nodes[sel]] - (x_s - big_l / 2)
    p_j = model.static.dropper_force_n[sel] + line.dropper_clamp_mass_mw_kg * G

    def sag(x: np.ndarray) -> np.ndarray:
        green = np.where(x[:, None] <= a_j, x[:, None] * (big_l - a_j), a_j * (big_l - x[:, None])) / (t * big_l)
        return green @ p_j + rho * G * x * (big_l - x) / (2 * t)

    nodes = np.arange(a_node + 1, b_node)
    x = mesh.x_m[nodes] - mesh.x_m[a_node]
    chord = w_a + (w_b - w_a) * x / big_l
    fe_sag = chord - u[mesh.dof(nodes, SW)]
    np.testing.assert_allclose(fe_sag, sag(x), rtol=1e-9, atol=1e-12)
    at_droppers = sag(a_j)
    assert at_droppers == pytest.approx([0.1117, 0.1117], abs=1e-4)  # the figures of docs/catenary.md
    # load on the messenger at clamp A from the first stitch element's equation
    h = mesh.x_m[a_node + 1] - mesh.x_m[a_node]
    fe_clamp = t / h * (w_a - u[mesh.dof(a_node + 1, SW)]) + rho * G * h / 2
    hand = p_j @ (big_l - a_j) / big_l + rho * G * big_l / 2 - t * (w_b - w_a) / big_l
    assert fe_clamp == pytest.approx(hand, rel=1e-9)
    # the messenger stays above the stitch wire everywhere (they touch only at the clamps)
    assert np.all(u[mesh.dof(nodes, MW)] + 1e-3 > u[mesh.dof(nodes, SW)])


def test_stitched_line_holds_the_contact_wire_and_carries_every_weight() -> None:
    """The dropper design holds the contact wire at its height at the stitch droppers too, and the
    supports carry every weight: wires, stitch wires, clamps and steady arms."""
    _, line = comparison_lines(4)
    line = dataclasses.replace(line, contact_wire_presag_m=0.03)
    model = build_model(line)
    assert model.static.presag_error_m < 1e-9 and not model.static.slack.any()
    mesh, d = model.mesh, model.design
    assert mesh.dropper_on_stitch is not None
    on = mesh.dropper_on_stitch
    cw = model.static.displacement_m[mesh.dof(mesh.dropper_nodes, CW)]
    np.testing.assert_allclose(cw[on], line.presag_profile_m(mesh.x_m[mesh.dropper_nodes[on]]), atol=1e-12)
    lo, hi = line.model_extent_m
    n_sup = mesh.support_nodes.size
    weights = (
        (line.messenger.mass_per_length_kg_m + line.contact.mass_per_length_kg_m) * (hi - lo)
        + COMPARISON_STITCH.mass_per_length_kg_m * COMPARISON_STITCH.length_m * n_sup
        + (line.dropper_clamp_mass_mw_kg + line.dropper_clamp_mass_cw_kg) * mesh.dropper_nodes.size
        + line.steady_arm.mass_kg * n_sup
    ) * G
    total = d.cw_support_force_n.sum() + d.mw_support_force_n.sum() + d.end_force_n.sum()
    assert total == pytest.approx(weights, rel=1e-12)
    # the stitch wire shortens the stitch droppers: it sags below the messenger
    assert np.all(d.length_m[on] < line.system_height_m - 0.2)


def test_stitch_wire_makes_the_elasticity_along_the_span_more_uniform() -> None:
    """Uplift per 100 N along span 5 of 10, every 0.5 m: the stitched line is softer at the support, the
    ratio support / mid-span nearer 1 and the uniformity factor lower (docs/catenary.md figures)."""
    x = 240.0 + np.arange(0.0, 60.01, 0.5)
    mid = x.size // 2
    figures = []
    for line in comparison_lines(10):
        e = elasticity_m_n(build_model(line), x)
        assert np.all(e > 0) and e[0] == pytest.approx(e[-1], rel=1e-6)  # symmetric span
        figures.append((e[0] / e[mid], uniformity(e), e[0]))
    (r_plain, u_plain, e0_plain), (r_st, u_st, e0_st) = figures
    assert r_plain == pytest.approx(0.505, abs=0.01) and r_st == pytest.approx(0.875, abs=0.01)
    assert u_plain == pytest.approx(0.450, abs=0.01) and u_st == pytest.approx(0.236, abs=0.01)
    assert e0_st > 1.5 * e0_plain
    assert abs(1 - r_st) < 0.5 * abs(1 - r_plain) and u_st < 0.6 * u_plain


def test_the_banded_passes_equal_the_written_out_ones() -> None:
    """The plain-loop passes (any band; used with stitch wires) equal the 5-band ones."""
    rng = np.random.default_rng(3)
    nf, m = 40, 33
    mu, vu = rng.normal(size=(6, nf)), rng.normal(size=(5, nf)) * 0.2
    const, q = rng.normal(size=nf), rng.normal(size=nf)
    y1, y2 = np.zeros(nf), np.zeros(nf)
    rhs_forward(mu, const, q, vu, y1, m)
    _rhs_forward_banded(mu, const, q, vu, y2, m)
    np.testing.assert_allclose(y1, y2, rtol=1e-12, atol=1e-12)
    scale, pk, xs, vs, acc = (rng.normal(size=nf) for _ in range(5))
    combined = rng.normal(size=(5, 4))
    outs = []
    for fn in (backward_update, _backward_update_banded):
        y, nxt = y1.copy(), np.zeros((6, nf))
        fn(vu, scale, y, 0.3, pk, xs, vs, acc, nxt, 0, combined, m)
        outs.append((y, nxt))
    np.testing.assert_allclose(outs[0][0][:m], outs[1][0][:m], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(outs[0][1][:, :m], outs[1][1][:, :m], rtol=1e-12, atol=1e-12)


def test_stitched_stepper_agrees_with_the_full_nonlinear_solve_step_by_step() -> None:
    """The stepper on the stitched line's 6-band matrices equals the brute-force solve."""
    _, line = comparison_lines(2)
    model = build_model(line, element_length_m=1.0)
    settings = SimulationSettings(time_step_s=1e-3, element_length_m=1.0, run_from_m=-20.0, run_to_m=100.0)
    train = Train.single(300 / 3.6, EN50318_PANTOGRAPH)
    fast = simulate(model, train, settings)
    n_steps = 300  # 25 m, over the support at 0 m and its stitch
    slow = reference_run(model, train, settings, n_steps)
    np.testing.assert_allclose(fast.contact_force_n[0, :n_steps], slow, rtol=1e-7, atol=1e-6)


def test_not_stepping_the_quiet_wire_changes_nothing_on_a_stitched_line() -> None:
    _, line = comparison_lines(4)
    base = SimulationSettings(time_step_s=2e-3, element_length_m=1.0, run_to_m=120.0)
    train = Train.single(250 / 3.6, EN50318_PANTOGRAPH)
    quiet = simulate(line, train, base)
    full = simulate(line, train, dataclasses.replace(base, skip_quiet_wire=False))
    np.testing.assert_allclose(quiet.contact_force_n, full.contact_force_n, rtol=0, atol=1e-8)
    np.testing.assert_allclose(quiet.dropper_force_n, full.dropper_force_n, rtol=0, atol=1e-8)


def test_a_short_run_on_a_stitched_line_is_plausible() -> None:
    """250 km/h over 5 spans, coarse: mean within a few N of the static 120 N over spans 2-4."""
    _, line = comparison_lines(5)
    settings = SimulationSettings(time_step_s=2e-3, element_length_m=1.0)
    result = simulate(line, Train.single(250 / 3.6, EN50318_PANTOGRAPH), settings)
    stats = evaluate(result, spans_section_m(line, (2, 4)))
    assert abs(stats.mean_n - 120.0) < 5.0
    assert 5.0 < stats.std_n < 40.0 and stats.min_n > 0.0
    assert result.dropper_force_n.shape[0] == 45


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"tension_n": 0.0}, r"stitch_wire\.tension_n"),
        ({"tension_n": -3000.0}, r"stitch_wire\.tension_n"),
        ({"length_m": 0.0}, r"stitch_wire\.length_m"),
        ({"mass_per_length_kg_m": 0.0}, r"stitch_wire\.mass_per_length_kg_m"),
        ({"dropper_positions_m": (-9.5, 4.5)}, r"stitch_wire\.dropper_positions_m\[0\]"),  # outside the stitch
        ({"dropper_positions_m": (-4.5, 0.0)}, r"stitch_wire\.dropper_positions_m\[1\]"),  # at the support
        ({"dropper_positions_m": (4.5, 4.52)}, r"stitch_wire\.dropper_positions_m\[1\]"),  # overlapping
    ],
)
def test_bad_stitch_wires_are_refused_by_name(kwargs: dict[str, object], field: str) -> None:
    base: dict[str, object] = {"length_m": 18.0, "tension_n": 3500.0, "dropper_positions_m": (-4.5, 4.5)}
    with pytest.raises(ValueError, match=field):
        StitchWire(**{**base, **kwargs})  # type: ignore[arg-type]


def test_a_stitch_that_does_not_fit_its_spans_is_refused_by_name() -> None:
    plain, stitched = comparison_lines(3)
    with pytest.raises(ValueError, match=r"stitch_wire\.length_m"):  # longer than a span with two stitches
        dataclasses.replace(stitched, stitch_wire=dataclasses.replace(COMPARISON_STITCH, length_m=70.0))
    with pytest.raises(ValueError, match=r"dropper_positions_m\[8\]: 55.5 m lies under the stitch wire"):
        dataclasses.replace(plain, stitch_wire=COMPARISON_STITCH)
    short = Span(15.0, (7.5,), 0.0)  # the shorter adjacent span cannot hold two 9 m halves
    with pytest.raises(ValueError, match=r"stitch_wire\.length_m"):
        dataclasses.replace(stitched, spans=(Span(60.0, stitched.dropper_positions_m), short))


def test_a_stitch_wire_too_slack_for_its_droppers_is_blamed_on_its_tension() -> None:
    # at 100 N the stitch wire sags some 2.2 m under its dropper's 66 N and 0.3 m under its own
    # weight, so its droppers would need negative lengths: the tension, not system_height_m
    _, stitched = comparison_lines(3)
    slack = dataclasses.replace(stitched, stitch_wire=dataclasses.replace(COMPARISON_STITCH, tension_n=100.0))
    with pytest.raises(ValueError, match=r"^stitch_wire\.tension_n: .*\(span 1\), hanging from it"):
        build_model(slack)
    # a system height too small for the messenger's droppers too is the height's fault, whatever the stitch
    with pytest.raises(ValueError, match=r"^system_height_m: 0\.3 m is too small"):
        build_model(dataclasses.replace(stitched, system_height_m=0.3))


def test_the_multibody_clamps_of_a_stitch_dropper_see_the_stitch_wire() -> None:
    """k = T (1/a + 1/b) with the neighbours on the wire the clamp is on: for a stitch dropper
    the stitch wire's clamp 4.5 m away and the other stitch dropper 9 m away, at T = 3.5 kN."""
    _, line = comparison_lines(3)
    result = simulate(line, Train.single(250 / 3.6, EN50318_PANTOGRAPH), SimulationSettings(5e-3, element_length_m=2.0))
    ids = line_dropper_ids(line)
    idx = [ids.index("2-1"), ids.index("2-2")]
    c = clamp_compliance(line, result, idx)
    assert c.stiffness_n_m[0, 0] == pytest.approx(3500.0 * (1 / 4.5 + 1 / 9.0))
    # the first messenger dropper's neighbours on the messenger: the stitch clamp at 9 m, the next at 16.25 m
    assert c.stiffness_n_m[0, 1] == pytest.approx(16_000.0 * (1 / 0.5 + 1 / 6.75))
    assert c.impedance_n_s_m[0, 0] == pytest.approx(2 * (3500.0 * 0.31) ** 0.5)


def test_an_assessment_runs_on_stitched_and_non_uniform_lines() -> None:
    _, stitched = comparison_lines(4)
    regular = stitched.dropper_positions_m
    layout = (
        Span(60.0, regular),
        Span(55.0, (9.5, 20.0, 27.5, 35.0, 45.5)),
        Span(60.0, regular, 0.03),
        Span(58.0, (29.0,)),
    )
    mixed = dataclasses.replace(stitched, spans=layout)
    assert mixed.droppers_per_span == (9, 7, 9, 3)
    for line, ids in ((stitched, ("2-1", "2-2")), (mixed, ("2-7", "4-2"))):
        a = Assessment(
            line=line,
            traffic=(TrainType("t", Train.single(250 / 3.6, EN50318_PANTOGRAPH), trains_per_day=100),),
            fatigue=FatigueSetup(preset_curve("illustrative-dropper-load-k5")),
            ensemble=Ensemble(members=2, seed=1),
            settings=SimulationSettings(time_step_s=2e-3, element_length_m=1.0),
            dropper_ids=ids,
        )
        r = assess(a, workers=1)
        assert r.ids == ids and np.all(np.isfinite(r.lives.damage_per_year)) and np.all(r.lives.damage_per_year > 0)


def test_a_model_without_an_inner_support_has_nothing_to_stitch() -> None:
    """One span and no anchor spans: both supports are wire ends, so no stitch wire and no stitch
    droppers (the mesh keeps 4 DOFs a node); with two spans the one inner support is stitched."""
    _, stitched = comparison_lines(1)
    lone = dataclasses.replace(stitched, anchor_spans=0)
    assert lone.droppers_per_span == (7,) and build_model(lone, 1.0).mesh.dofs_per_node == 4
    two = dataclasses.replace(lone, n_spans=2)
    assert two.droppers_per_span == (8, 8) and build_model(two, 1.0).mesh.dofs_per_node == 5
