"""Statics of the catenary: closed forms, the dropper-length problem and equilibrium checks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from models.catenary import build_model, solve_static
from models.fe import CW, MW, dof
from models.line import GRAVITY_M_S2, Line, Wire
from models.presets import EN50318_LINE


def single_wire_line(span_m: float, bending_stiffness_nm2: float) -> Line:
    """One span, no droppers, wires pinned at both ends: each wire is a lone tensioned beam."""
    return Line(
        n_spans=1,
        span_length_m=span_m,
        dropper_positions_m=(),
        system_height_m=1.2,
        messenger=Wire(16_000.0, 1.07, bending_stiffness_nm2),
        contact=Wire(20_000.0, 1.35, bending_stiffness_nm2),
        anchor_spans=0,
    )


@pytest.mark.parametrize("ei", [0.0, 195.0])
def test_tensioned_wire_sags_as_the_string_parabola(ei: float) -> None:
    """w(x) = -rho g x (L - x) / (2 T) when EI is negligible (EI T^-1 L^-2 ~ 1e-5 here)."""
    span = 60.0
    model = build_model(single_wire_line(span, ei), element_length_m=0.5)
    x = model.mesh.x_m
    w = model.static.displacement_m[dof(np.arange(x.size), CW)]
    exact = -1.35 * GRAVITY_M_S2 * x * (span - x) / (2 * 20_000.0)
    sag = np.abs(exact).max()
    assert np.abs(w - exact).max() <= 0.005 * sag
    mid = np.argmin(np.abs(x - span / 2))
    assert w[mid] == pytest.approx(exact[mid], rel=0.005)
    if ei == 0.0:  # cubic Hermite elements hold the parabola exactly at the nodes
        assert np.abs(w - exact).max() <= 1e-9 * sag


def test_reference_line_static_state_matches_the_independent_implementation() -> None:
    """Figures of the independent implementation in reference-data/en50318-2002.md."""
    model = build_model(EN50318_LINE, element_length_m=0.5)
    inl = model.mesh.dropper_in_line
    lengths = model.design.length_m[inl][36:45]  # span 5, away from the anchor spans
    forces = model.static.dropper_force_n[inl][36:45]
    np.testing.assert_allclose(lengths[:5], [1.014, 0.798, 0.643, 0.551, 0.520], atol=1.5e-3)
    np.testing.assert_allclose(lengths, lengths[::-1], atol=1e-6)  # symmetric span
    assert forces[0] == pytest.approx(73.7, abs=0.2)
    np.testing.assert_allclose(forces[1:8], 86.0, atol=0.3)
    mid = model.mesh.dropper_nodes[inl][40]
    assert -model.static.displacement_m[dof(mid, MW)] == pytest.approx(0.679, abs=0.002)
    assert not model.static.slack.any()


@pytest.mark.parametrize("presag_m", [0.0, 0.06])
def test_dropper_lengths_reproduce_the_requested_presag(presag_m: float) -> None:
    """After dropper-length finding the static CW sits on the requested profile within 1 mm.

    Checked on the full nonlinear static state, recomputed here from scratch, at every node
    where the profile is imposed (droppers and supports), for zero and 1/1000-of-span pre-sag.
    """
    line = dataclasses.replace(EN50318_LINE, contact_wire_presag_m=presag_m)
    model = build_model(line, element_length_m=0.5)
    state = solve_static(model, model.constant_force_n)
    mesh = model.mesh
    nodes = np.concatenate([mesh.dropper_nodes, mesh.support_nodes])
    w = state.displacement_m[dof(nodes, CW)]
    xi = np.mod(mesh.x_m[nodes] / line.span_length_m, 1.0)
    requested = -presag_m * 4 * xi * (1 - xi)
    assert np.abs(w - requested).max() < 1e-3
    assert state.presag_error_m < 1e-3
    if presag_m:
        mid = mesh.dropper_nodes[mesh.dropper_in_line][4]
        assert state.displacement_m[dof(mid, CW)] == pytest.approx(-0.06, abs=1e-3)  # mid-span


def test_static_state_is_in_equilibrium_and_carries_the_weight() -> None:
    """Residual of K x + droppers - f vanishes, and the reactions carry every weight."""
    model = build_model(EN50318_LINE, element_length_m=0.5)
    x = model.static.displacement_m[model.free]
    e = model.dropper_elongation_m(x)
    t = model.dropper_stiffness_n_m * np.maximum(e, 0.0)
    internal = model.stiffness @ x
    np.add.at(internal, model.dropper_mw, t)
    np.add.at(internal, model.dropper_cw, -t)
    residual = internal - model.constant_force_n
    assert np.abs(residual).max() < 1e-8 * np.abs(model.constant_force_n).max()
    # vertical balance of the whole catenary: supports + steady arms + ends = total weight
    line, mesh = model.line, model.mesh
    length = mesh.x_m[-1] - mesh.x_m[0]
    weight = length * (line.messenger.mass_per_length_kg_m + line.contact.mass_per_length_kg_m) * GRAVITY_M_S2
    weight += mesh.dropper_nodes.size * (line.dropper_clamp_mass_mw_kg + line.dropper_clamp_mass_cw_kg) * GRAVITY_M_S2
    weight += mesh.support_nodes.size * line.steady_arm.mass_kg * GRAVITY_M_S2
    d = model.design
    carried = d.cw_support_force_n.sum() + d.mw_support_force_n.sum() + d.end_force_n.sum()
    assert carried == pytest.approx(weight, rel=1e-9)


def test_a_heavy_point_load_slackens_droppers_in_the_static_solution() -> None:
    """Slack droppers are allowed in statics: push the CW up hard near a dropper."""
    model = build_model(EN50318_LINE, element_length_m=0.5)
    x_dropper = float(model.mesh.x_m[model.mesh.dropper_nodes[model.mesh.dropper_in_line][13]])
    state = model.static_with_loads([(x_dropper, 400.0)])
    assert state.slack.any()
    e = model.dropper_elongation_m(state.displacement_m[model.free])
    np.testing.assert_array_equal(state.slack, e <= 0)
    assert np.all(state.dropper_force_n[state.slack] == 0)


def test_system_height_too_small_for_the_sag_is_refused() -> None:
    line = dataclasses.replace(EN50318_LINE, system_height_m=0.5)
    with pytest.raises(ValueError, match="system_height_m"):
        build_model(line)


def test_presag_that_needs_pushing_droppers_is_refused() -> None:
    # the contact wire hanging free sags q L^2 / (8 T) = 13.24 x 3600 / 160 000 = 0.298 m: a pre-sag
    # beyond it needs droppers that push; said at the pre-sag, of a dropper of the line (not of
    # the anchor span the statics meets first)
    line = dataclasses.replace(EN50318_LINE, contact_wire_presag_m=0.35)
    with pytest.raises(ValueError, match=r"^contact_wire_presag_m: the dropper at x = 4\.500 m \(span 1\).* 0\.298 m"):
        build_model(line)
    build_model(dataclasses.replace(EN50318_LINE, contact_wire_presag_m=0.25))  # within it: held


@pytest.mark.parametrize("h", [0.0, -1.0, 100.0])
def test_bad_element_length_is_refused(h: float) -> None:
    with pytest.raises(ValueError, match="element_length_m"):
        build_model(EN50318_LINE, element_length_m=h)


def test_the_reference_lines_elasticity_is_the_published_one() -> None:
    """Static elasticity at 100 N of the EN 50318 line as public implementations give it (reference
    data, en50318-2002.md: 0.23 mm/N at a support, 0.45 mm/N at mid-span), to their two figures."""
    from models.elasticity import elasticity_m_n

    model = build_model(EN50318_LINE)
    support = 4 * EN50318_LINE.span_length_m  # a support in the middle of the line
    at_support, at_mid = 1e3 * elasticity_m_n(model, [support, support + 0.5 * EN50318_LINE.span_length_m], 100.0)
    assert at_support == pytest.approx(0.23, abs=0.005)  # 0.229
    assert at_mid == pytest.approx(0.45, abs=0.005)  # 0.453
