"""Multibody dropper: statics, string frequencies, energy conservation, force consistency."""

from __future__ import annotations

import math

import numpy as np
import pytest

from models.dropper import (
    PAPER_EI_NM2,
    PAPER_FITTING_STIFFNESS_NM_RAD,
    Chain,
    ChainKernel,
    ChainSettings,
    DropperWire,
    end_hinge_stiffness,
)
from models.line import GRAVITY_M_S2

UNDAMPED = DropperWire(axial_retardation_s=0.0, bending_retardation_s=0.0, drag_coefficient=0.0)


def run_fixed_ends(
    kernel: ChainKernel, n_steps: int, every: int = 1, energy: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Leapfrog with both end nodes held; returns sideways positions (and total energies)."""
    chain = kernel.chain
    z, u, du = kernel.z, kernel.u, kernel.du
    zi, ui, dui = z[:, 1:-1], u[:, 1:-1], du[:, 1:-1]
    kernel.forces()
    xs, es = [], []
    for k in range(n_steps):
        u_old = u.copy() if energy else None
        np.add(ui, dui, out=ui)
        if energy:
            assert u_old is not None
            v = 0.5 * (u_old + u) / kernel.dt  # velocity at step k
            kin = 0.5 * np.sum(chain.node_mass * (v.real**2 + v.imag**2), axis=1)
            es.append(kin + chain.potential_energy(z.copy()))
        np.add(zi, ui, out=zi)
        kernel.forces()
        kernel.drag_impulse()
        if k % every == 0:
            xs.append(z.real.copy())
    return np.array(xs), np.array(es)


def test_hanging_dropper_tension_equals_weight_below() -> None:
    wire = DropperWire()
    n, length, load = 30, 1.07, 83.385  # (m_c1 + m_c2) g of the rig
    chain = Chain([length], wire, n)
    z = chain.equilibrium(0j, -1j * length, bottom_load_n=load)
    state = chain.segment_state(z)
    # segment s carries the load and the nodes below it: half a segment at the bottom node
    s = np.arange(n)
    weight_below = load + wire.mass_per_length_kg_m * GRAVITY_M_S2 * (length / n) * (n - s - 0.5)
    rel = np.abs(state["tension_n"][0] / weight_below - 1.0)
    assert rel.max() < 1e-3
    assert rel.max() < 1e-5  # what the model actually reaches (Newton to round-off)
    # the dynamic kernel sees the same equilibrium: no acceleration of any interior node
    ker = ChainKernel(chain, 1e-5)
    ker.set_state(z)
    ker.forces()
    accel = np.abs(ker.du[:, 1:-1]) / ker.dt**2
    assert accel.max() < 1e-6 * GRAVITY_M_S2


def test_kernel_force_is_minus_energy_gradient() -> None:
    chain = Chain([1.07, 0.52], DropperWire(bow_ratio=0.01), 8)
    rng = np.random.default_rng(3)
    top, bot = np.array([0j, 0j]), np.array([-1.06j, -0.5j])
    z = chain.rest_shape(top, bot) + 0.01 * (rng.normal(size=(2, 9)) + 1j * rng.normal(size=(2, 9)))
    h = 1e-7
    grad = np.zeros_like(z)
    for k in range(9):
        for c in (1.0, 1j):
            zp, zm = z.copy(), z.copy()
            zp[:, k] += c * h
            zm[:, k] -= c * h
            grad[:, k] += c * (chain.potential_energy(zp) - chain.potential_energy(zm)) / (2 * h)
    force = chain.internal_force(z) - 1j * GRAVITY_M_S2 * chain.node_mass
    assert np.abs(force + grad).max() < 1e-6 * np.abs(force).max()
    ker = ChainKernel(chain, 1e-6)
    ker.set_state(z)
    ker.forces()
    expected = chain.internal_force(z)[:, 1:-1] * (ker.dt**2 / chain.m_seg[:, None]) + 1j * ker.g_dt2
    assert np.abs(ker.du[:, 1:-1] - expected).max() < 1e-12 * np.abs(expected).max()


def test_sideways_modes_of_a_taut_dropper_are_string_modes() -> None:
    """f_k = (k / 2L) sqrt(T / mu) for k = 1, 2, 3 within 2 % (T L^2 / EI = 9e4)."""
    length, tension, n = 1.0, 2000.0, 30
    wire = DropperWire(axial_rigidity_n=1.0e6, axial_retardation_s=0.0, bending_retardation_s=0.0, drag_coefficient=0.0)
    chain = Chain([length] * 3, wire, n)
    span = length + tension / 1.0e6
    z0 = chain.equilibrium(np.zeros(3), -1j * span * np.ones(3))
    t_static = chain.segment_state(z0)["tension_n"].mean(axis=1)
    mu = wire.mass_per_length_kg_m * length / span  # the stretched wire's line density
    s = np.arange(n + 1) / n
    modes = np.arange(1, 4)
    shapes = np.sin(np.pi * modes[:, None] * s[None, :])
    z = z0 + 5e-4 * shapes
    dt = 0.9 * float(chain.stable_time_step().min())
    f_string = modes / (2 * span) * np.sqrt(t_static / mu)
    n_steps = int(12 / f_string[0] / dt)
    ker = ChainKernel(chain, dt)
    ker.set_state(z)
    xs, _ = run_fixed_ends(ker, n_steps)
    t = (np.arange(n_steps) + 1) * dt
    for k in range(3):
        q = xs[:, k, :] @ shapes[k]  # modal coordinate of mode k in dropper k
        sign = np.signbit(q)
        idx = np.flatnonzero(sign[1:] != sign[:-1])
        tc = t[idx] - q[idx] * dt / (q[idx + 1] - q[idx])  # interpolated zero crossings
        f = (tc.size - 1) / (2 * (tc[-1] - tc[0]))
        err = f / f_string[k] - 1.0
        assert abs(err) < 0.02, (k + 1, f, f_string[k])
        # bending and the clamped ends raise the modes slightly; the beaded chain lowers them
        assert -0.005 < err < 0.015


def test_end_springs_are_the_fitting_in_series_with_half_a_segment() -> None:
    k_t = 0.01112 * 180.0 / math.pi  # the paper's Table II, N m/rad
    # the paper's model exactly: T(0) = T(n) = k_T at its 35.7 mm segments
    paper = Chain([30 * 0.0357], DropperWire(), 30)
    assert paper.hinge_stiffness[0] == pytest.approx(np.full(31, k_t), rel=1e-12)
    assert PAPER_FITTING_STIFFNESS_NM_RAD == pytest.approx(2 * k_t, rel=1e-12)
    # a rigid clamp is twice an interior hinge; finer chains tend to the fitting itself
    l0 = np.array([0.04, 0.004, 4e-6])
    assert end_hinge_stiffness(l0, PAPER_EI_NM2, None) == pytest.approx(2 * PAPER_EI_NM2 / l0, rel=1e-12)
    fine = end_hinge_stiffness(l0, PAPER_EI_NM2, 0.5)
    assert fine[-1] == pytest.approx(0.5, rel=1e-4)
    assert np.all(np.diff(fine) > 0) and np.all(fine < 0.5)


@pytest.mark.parametrize("fitting_nm_rad", [None, PAPER_FITTING_STIFFNESS_NM_RAD, 0.2])
def test_end_moment_converges_to_the_beam_with_elastic_end_restraints(fitting_nm_rad: float | None) -> None:
    """Ends shifted sideways by d, fittings vertical, no tension: M = (6 EI d / L^2) / (1 + 6 EI / (k_f L)).

    The slope-deflection result for a beam whose end tangents turn by M / k_f against the
    fittings (M = 6 EI d / L^2 when clamped). The chain converges to it at second order in the
    segment length, which a fitting spring scaled like an interior hinge (EI / l0) would not.
    """
    length, d = 1.07, 1e-3
    wire = DropperWire(mass_per_length_kg_m=1e-9, bow_ratio=0.0, fitting_stiffness_nm_rad=fitting_nm_rad)
    ei = wire.bending_stiffness_nm2
    flexibility = 0.0 if fitting_nm_rad is None else 6 * ei / (fitting_nm_rad * length)
    exact = 6 * ei * d / length**2 / (1 + flexibility)
    errors = []
    for n in (10, 20, 40):
        chain = Chain([length], wire, n)
        bottom = np.array([d - 1j * length])
        # bottom free vertically and unloaded: no tension, pure bending
        z = chain.equilibrium(0j, bottom, bottom_load_n=0.0, guess=chain.rest_shape(np.zeros(1, complex), bottom))
        moment = chain.segment_state(z)["moment_nm"][0]
        assert -moment[-1] == pytest.approx(moment[0], rel=1e-6)  # double curvature (sign convention)
        errors.append(abs(moment[0]) / exact - 1.0)
    assert abs(errors[1]) < 0.01
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((3.5 < ratios) & (ratios < 4.5)), errors


def test_energy_is_conserved_to_second_order() -> None:
    """No damping: the energy error of the leapfrog shrinks ~4x when the step halves."""
    length = 1.07
    chain = Chain([length], UNDAMPED, 30)
    # a slack, strongly bowed dropper released under gravity between held ends
    z0 = chain.bowed_shape(np.array([0j]), np.array([-0.95j * length]))
    dt0 = 0.9 * float(chain.stable_time_step().min())
    duration = 0.03
    errors = []
    for factor in (1.0, 0.5):
        dt = dt0 * factor
        ker = ChainKernel(chain, dt)
        ker.set_state(z0)
        _, e = run_fixed_ends(ker, int(duration / dt), every=1000, energy=True)
        swing = e.max() - e.min()
        errors.append(np.max(np.abs(e - e[0])))
        rest = chain.equilibrium(0j, -0.95j * length, guess=z0)
        released = abs(chain.potential_energy(z0)[0] - chain.potential_energy(rest)[0])
        assert swing < 1e-3 * released
    ratio = errors[0] / errors[1]
    assert 3.0 < ratio < 5.0, (errors, ratio)


def test_stable_step_estimate_is_sharp_enough() -> None:
    """0.9 of the limit runs; 1.15 of it blows up (the bound is tight within ~15 %)."""
    chain = Chain([0.52], DropperWire(drag_coefficient=0.0), 30)
    z0 = chain.equilibrium(0j, -1j * (0.52 + 80.0 / 1e5))
    limit = float(chain.stable_time_step()[0])
    for factor, stable in ((0.9, True), (1.15, False)):
        ker = ChainKernel(chain, factor * limit)
        ker.set_state(z0)
        ker.z[:, 10:20] += 1e-6  # seed every mode
        with np.errstate(all="ignore"):
            xs, _ = run_fixed_ends(ker, 4000, every=400)
        finite = bool(np.all(np.isfinite(xs))) and float(np.nanmax(np.abs(xs))) < 1.0
        assert finite == stable, factor


def close_the_ends(speed_m_s: float = 1.0, duration_s: float = 0.02) -> tuple[Chain, ChainKernel]:
    """A taut 1 m dropper (30 segments) whose bottom end rises at ``speed_m_s`` for
    ``duration_s``: it goes slack, buckles and swings (no drag impulses)."""
    length = 1.0
    chain = Chain([length], DropperWire(), 30)
    z0 = chain.equilibrium(0j, -1j * (length + 1e-3))
    dt = 0.9 * float(chain.stable_time_step().min())
    ker = ChainKernel(chain, dt)
    ker.set_state(z0)
    z, u, du = ker.z[0], ker.u[0], ker.du[0]
    ker.forces()
    for _ in range(int(duration_s / dt)):
        np.add(u[1:-1], du[1:-1], out=u[1:-1])
        np.add(z[1:-1], u[1:-1], out=z[1:-1])
        z[-1] += 1j * speed_m_s * dt
        u[-1] = 1j * speed_m_s * dt
        ker.forces()
    return chain, ker


def test_slack_chain_buckles_towards_its_rest_bow() -> None:
    """A straight dropper pushed end to end bows sideways in the direction of its imperfection."""
    _, ker = close_the_ends(speed_m_s=1.0, duration_s=0.02)
    mid = ker.z[0, 15].real
    assert math.isfinite(mid)
    assert mid > 0.005  # towards +x (the bow side): about 10 mm after 20 mm of closing in 20 ms


@pytest.mark.parametrize("n", [2, 3, 30])
def test_small_chains_work(n: int) -> None:
    chain = Chain([1.0], DropperWire(), n)
    z = chain.equilibrium(0j, -1.0j, bottom_load_n=50.0)
    t = chain.segment_state(z)["tension_n"][0]
    assert abs(t[-1] / (50.0 + 0.5 * 0.0885 * GRAVITY_M_S2 / n) - 1.0) < 1e-5
    settings = ChainSettings(n_segments=n)
    assert chain.time_step(settings) == pytest.approx(0.9 * float(chain.stable_time_step()[0]))


def test_incremental_hinge_angles_stay_within_round_off_of_atan2() -> None:
    """The stepping tracks each hinge angle by increments; after 20 ms of buckling and swinging
    they equal the angles taken afresh from the positions (atan2) to round-off."""
    chain, ker = close_the_ends(speed_m_s=1.0, duration_s=0.02)
    fresh = chain.segment_state(ker.z)["turn_rad"]
    assert np.abs(fresh).max() > 0.05  # it did bend
    np.testing.assert_allclose(ker.angles_rad(), fresh, rtol=0, atol=1e-13)


def test_the_record_interpolated_from_its_part_around_the_run_is_the_whole_records() -> None:
    """The line-mode chain reads only the samples of the catenary record around its own window:
    cubic Hermite on that part equals it on the whole record bit for bit, inside and (held
    constant) past the record's ends; outside the part it is clamped to the part's ends."""
    from models.dropper_kernel import hermite

    rng = np.random.default_rng(5)
    n, h, t0 = 400, 1e-3, 0.25
    y, v = rng.normal(size=n), rng.normal(size=n)
    first, last = 120, 260
    for t in np.concatenate([rng.uniform(t0 + first * h, t0 + (last - 1) * h, 200), [t0 + first * h]]):
        assert hermite(t, t0, h, y[first:last], v[first:last], first, n) == hermite(t, t0, h, y, v, 0, n)
    for t, part in ((t0 - 0.1, (0, 50)), (t0 + n * h + 0.1, (n - 50, n))):
        a, b = part
        assert hermite(t, t0, h, y[a:b], v[a:b], a, n) == hermite(t, t0, h, y, v, 0, n)
    assert hermite(t0 + 300 * h, t0, h, y[first:last], v[first:last], first, n) == y[last - 1]
    assert hermite(t0 + 100 * h, t0, h, y[first:last], v[first:last], first, n) == y[first]


def test_the_chains_statics_solved_as_a_batch_are_each_chains_alone() -> None:
    """Line mode solves the starting statics of a few droppers as one batch of chains: each
    result is bit for bit the chain's alone (its own Newton iteration, row by row arithmetic),
    for droppers of different lengths, bowed (ends closer than the length) or stretched."""
    wire = DropperWire()
    lengths = np.array([0.52, 1.014, 0.75, 1.3, 0.61])
    gap = np.array([0.999, 1.0004, 0.93, 1.0, 0.97])  # chord / length
    sideways = np.array([0.0, 0.002, -0.004, 0.0, 0.001])
    top = 1j * np.array([1.2, 1.25, 1.18, 1.3, 1.21])
    bottom = top - 1j * lengths * gap + sideways
    batch = Chain(lengths, wire, 30).equilibrium(top, bottom)
    for b in range(lengths.size):
        alone = Chain(lengths[b : b + 1], wire, 30).equilibrium(top[b], bottom[b])[0]
        assert np.array_equal(batch[b], alone), b
