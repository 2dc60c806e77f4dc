"""Dynamics of the catenary: wave speed, an independent step-by-step formulation, trains."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from models.catenary import CatenaryModel, build_model
from models.catenary_kernel import solve_local
from models.catenary_stepper import _Stepper
from models.dynamics import SimulationSettings, simulate, stepped_signal_speed_m_s
from models.fe import CW, dof
from models.integrators import GeneralizedAlpha
from models.line import Line, Wire
from models.pantograph import Train
from models.presets import EN50318_LINE, EN50318_PANTOGRAPH


def test_pulse_on_the_contact_wire_travels_at_the_string_wave_speed() -> None:
    """A bump on the CW splits in two halves running at c = sqrt(T / rho) (within 1 %)."""
    line = Line(
        n_spans=1,
        span_length_m=300.0,
        dropper_positions_m=(),
        system_height_m=1.2,
        messenger=Wire(16_000.0, 1.07, 131.7),
        contact=Wire(20_000.0, 1.35, 195.0),
        anchor_spans=0,
    )
    model = build_model(line, element_length_m=0.25)
    settings = SimulationSettings(time_step_s=2.5e-4)
    stepper = _Stepper(model, Train.single(1.0, EN50318_PANTOGRAPH), settings)
    x_nodes = model.mesh.x_m
    cw_w = model.to_free(dof(np.arange(1, x_nodes.size - 1), CW))
    bump = 0.01 * np.exp(-0.5 * ((x_nodes[1:-1] - 100.0) / 2.0) ** 2)
    x0 = model.static.displacement_m[model.free].copy()
    x0[cw_w] += bump
    # consistent initial acceleration: M a0 = f - K x0 (no droppers in this line)
    a0 = spla.spsolve(model.mass.tocsc(), model.constant_force_n - model.stiffness @ x0)
    n_steps = 2400  # 0.6 s
    _, rec = stepper.run(x0, np.zeros((0, n_steps)), np.zeros((0, n_steps), bool), cw_w, a0=a0)
    disp = rec[:, 0, :] - model.static.displacement_m[model.free][cw_w]
    times = np.arange(n_steps) * settings.time_step_s
    right = x_nodes[1:-1] > 100.0
    sel = (times >= 0.1) & (times <= 0.6)
    peaks = x_nodes[1:-1][right][np.argmax(disp[sel][:, right], axis=1)]
    speed = np.polyfit(times[sel], peaks, 1)[0]
    assert speed == pytest.approx(line.contact.wave_speed_m_s, rel=0.01)


# --- an independent formulation: the full nonlinear system solved at every step --------------


def reference_run(model: CatenaryModel, train: Train, settings: SimulationSettings, n_steps: int) -> np.ndarray:
    """Generalized-alpha in residual form on all DOFs (catenary + pantograph), semismooth Newton.

    Nothing of the production stepper is reused but the model's matrices: no Woodbury update, no
    windows, no Schur complement; every step assembles the tangent and solves it with SuperLU.
    The start state is the production one (its static solution with the pantograph, through
    ``_initial_static`` and the pantograph's static force), so step 0 agrees by construction: a
    wrong start is not found here but by the statics tests (test_catenary_statics.py).
    """
    ga = GeneralizedAlpha(settings.spectral_radius)
    am, af, beta, gamma = ga.alpha_m, ga.alpha_f, ga.beta, ga.gamma
    dt = settings.time_step_s
    k_c, k_d = settings.contact_stiffness_n_m, model.dropper_stiffness_n_m
    panto = train.pantographs[0]
    mp, cp, kp = panto.matrices()
    nf, npm = model.free.size, panto.n_masses
    n = nf + npm
    big_m = sp.block_diag([model.mass, sp.csr_matrix(mp)]).tocsr()
    big_c = sp.block_diag([model.damping, sp.csr_matrix(cp)]).tocsr()
    big_k = sp.block_diag([model.stiffness, sp.csr_matrix(kp)]).tocsr()
    f_const = np.concatenate([model.constant_force_n, np.zeros(npm)])
    f_const[nf] += panto.static_force_n  # head: the reference-state preload, see pantograph.py
    f_const[nf + npm - 1] += panto.uplift_force_n(train.speed_m_s) - panto.static_force_n
    mw, cw = model.dropper_mw, model.dropper_cw
    e0 = model.dropper_rest_elongation_m
    start = settings.run_window_m(model.line)[0]

    def contact(x_all: np.ndarray, pos: float) -> tuple[np.ndarray, np.ndarray, float]:
        idx, w = model.contact_vector(pos)
        pen = x_all[nf] + panto.static_force_n / k_c - float(w @ x_all[idx])
        return idx, w, pen

    def forces(x_all: np.ndarray, pos: float) -> np.ndarray:
        """Nonlinear forces (droppers, contact) on all DOFs."""
        f = np.zeros(n)
        t = k_d * np.maximum(e0 + x_all[mw] - x_all[cw], 0.0)
        np.add.at(f, mw, -t)
        np.add.at(f, cw, t)
        idx, w, pen = contact(x_all, pos)
        lam = k_c * max(pen, 0.0)
        f[idx] += lam * w
        f[nf] -= lam
        return f

    def tangent(x_all: np.ndarray, pos: float) -> sp.csr_matrix:
        rows, cols, vals = [], [], []
        taut = (e0 + x_all[mw] - x_all[cw]) > 0
        for i, j in zip(mw[taut], cw[taut], strict=True):
            rows += [i, i, j, j]
            cols += [i, j, i, j]
            vals += [k_d, -k_d, -k_d, k_d]
        idx, w, pen = contact(x_all, pos)
        if pen > 0:
            g = np.zeros(n)
            g[idx] = -w
            g[nf] = 1.0
            nz = np.flatnonzero(g)
            for a in nz:
                for b in nz:
                    rows.append(a)
                    cols.append(b)
                    vals.append(k_c * g[a] * g[b])
        return sp.csr_matrix((vals, (rows, cols)), shape=(n, n))

    x = np.zeros(n)
    x[:nf] = model.static.displacement_m[model.free]
    # pantograph static against the static wire, as the production code does
    from models.catenary_stepper import _pantograph_static, _static_contact_force
    from models.dynamics import _initial_static

    x[:nf] = _initial_static(model, train, np.array([start]), np.array([True]), k_c)
    idx, w = model.contact_vector(start)
    wc = float(w @ x[idx])
    lam0 = _static_contact_force(train, 0, wc, k_c, train.speed_m_s)
    x[nf:] = _pantograph_static(train, 0, lam0, wc + lam0 / k_c, k_c)
    v = np.zeros(n)
    a = np.zeros(n)
    out = np.empty(n_steps)
    out[0] = lam0
    for step in range(1, n_steps):
        pos_old, pos = (
            start + train.speed_m_s * (step - 1) * dt,
            start + train.speed_m_s * step * dt,
        )
        f_old = forces(x, pos_old)
        old_part = am * (big_m @ a) + af * (big_c @ v + big_k @ x - f_old)
        x_new = x.copy()
        for _ in range(50):
            a_new = (x_new - x - dt * v - dt * dt * (0.5 - beta) * a) / (beta * dt * dt)
            v_new = v + dt * ((1 - gamma) * a + gamma * a_new)
            res = (1 - am) * (big_m @ a_new) + (1 - af) * (big_c @ v_new + big_k @ x_new - forces(x_new, pos))
            res += old_part - f_const
            jac = (
                (1 - am) / (beta * dt * dt) * big_m
                + (1 - af) * gamma / (beta * dt) * big_c
                + (1 - af) * (big_k + tangent(x_new, pos))
            )
            dx = spla.spsolve(jac.tocsc(), -res)
            x_new += dx
            if np.abs(dx).max() < 1e-13:
                break
        a_new = (x_new - x - dt * v - dt * dt * (0.5 - beta) * a) / (beta * dt * dt)
        v = v + dt * ((1 - gamma) * a + gamma * a_new)
        a, x = a_new, x_new
        out[step] = k_c * max(contact(x, pos)[2], 0.0)
    return out


def test_stepper_agrees_with_the_full_nonlinear_solve_step_by_step() -> None:
    """Contact force of the fast stepper equals the brute-force formulation to round-off."""
    line = dataclasses.replace(EN50318_LINE, n_spans=2)
    model = build_model(line, element_length_m=1.0)
    settings = SimulationSettings(time_step_s=1e-3, element_length_m=1.0, run_from_m=20.0, run_to_m=110.0)
    train = Train.single(300 / 3.6, EN50318_PANTOGRAPH)
    fast = simulate(model, train, settings)
    n_steps = 400
    slow = reference_run(model, train, settings, n_steps)
    assert np.any(fast.dropper_force_n[:, :n_steps] == 0.0), "the run should slacken some droppers"
    np.testing.assert_allclose(fast.contact_force_n[0, :n_steps], slow, rtol=1e-7, atol=1e-6)


@pytest.mark.parametrize("n_contacts", [1, 2])
def test_the_local_solution_satisfies_the_one_sided_laws_exactly(n_contacts: int) -> None:
    """The active-set solution solves the piecewise-linear step equations to round-off.

    e = e_free + gf (G q + B lam), delta = delta_free - gf (H lam + B^T q), q = k_d min(0, e),
    lam = k_c max(0, delta), with the stepper's own G and the B, H of real contact elements.
    """
    model = build_model(dataclasses.replace(EN50318_LINE, n_spans=2), element_length_m=1.0)
    stepper = _Stepper(model, Train.single(80.0, EN50318_PANTOGRAPH), SimulationSettings())
    elements = np.array([30, 31, 57])
    table = stepper.element_table(elements)
    rng = np.random.default_rng(3)
    gf, k_d, k_c = stepper.gf, stepper.k_d, stepper.k_c
    for trial in range(20):
        rows = [int(table.row_of[elements[(trial + i) % 3]]) for i in range(n_contacts)]
        wts = [rng.uniform(0.0, 1.0, 4) * (np.arange(4) < table.k[r]) for r in rows]
        b_mat = np.stack([table.dcols[r] @ w for r, w in zip(rows, wts, strict=True)], axis=1)
        h_mat = np.empty((n_contacts, n_contacts))
        for i, (ri, wi) in enumerate(zip(rows, wts, strict=True)):
            col = np.zeros(model.free.size)  # S^-1 c_i from its windowed columns
            vals = table.values[table.off[ri] : table.off[ri] + 4 * (table.hi[ri] - table.lo[ri])].reshape(-1, 4)
            col[table.lo[ri] : table.hi[ri]] = vals @ wi
            for j, (rj, wj) in enumerate(zip(rows, wts, strict=True)):
                h_mat[j, i] = wj[: table.k[rj]] @ col[table.idx[rj, : table.k[rj]]]
        h_mat += np.diag(np.full(n_contacts, 1e-4))
        e_free = rng.normal(2e-4, 4e-4, model.dropper_mw.size)
        delta_free = rng.normal(1e-3, 2e-3, n_contacts)
        guess = rng.random(model.dropper_mw.size) < 0.05
        d, q, lam, e = solve_local(e_free, delta_free, b_mat, h_mat, stepper.g_mat, gf, k_d, k_c, guess)
        q_all = np.zeros(e_free.size)
        q_all[d] = q
        np.testing.assert_allclose(e, e_free + gf * (stepper.g_mat @ q_all + b_mat @ lam), rtol=0, atol=1e-15)
        np.testing.assert_allclose(q_all, k_d * np.minimum(e, 0.0), rtol=1e-9, atol=1e-12)
        delta = delta_free - gf * (h_mat @ lam + b_mat.T @ q_all)
        np.testing.assert_allclose(lam, k_c * np.maximum(delta, 0.0), rtol=1e-9, atol=1e-12)
        assert np.all(e[d] < 0) and np.all(np.delete(e, d) >= 0)


def test_the_dropper_columns_from_windows_of_the_band_equal_the_full_solve() -> None:
    """S^-1 a_j and G = A^T S^-1 A solved on windows of the band (cost linear in the line) equal
    the dense solve with the whole band's factor to round-off, on windows the same."""
    from scipy.linalg import lapack

    model = build_model(dataclasses.replace(EN50318_LINE, n_spans=6))
    stepper = _Stepper(model, Train.single(80.0, EN50318_PANTOGRAPH), SimulationSettings())
    mw, cw, nf = model.dropper_mw, model.dropper_cw, model.free.size
    a_dense = np.zeros((nf, mw.size))
    a_dense[mw, np.arange(mw.size)] = 1.0
    a_dense[cw, np.arange(mw.size)] = -1.0
    z, info = lapack.dpbtrs(stepper.factor, a_dense)
    assert info == 0
    g = z[mw] - z[cw]
    np.testing.assert_allclose(stepper.g_mat, g, rtol=0, atol=1e-15 * np.abs(g).max())
    np.testing.assert_allclose(stepper.g_mat, stepper.g_mat.T, rtol=0, atol=1e-15 * np.abs(g).max())
    for j in range(mw.size):
        lo, hi = int(stepper.d_lo[j]), int(stepper.d_hi[j])
        peak = np.abs(z[:, j]).max()
        assert np.abs(np.delete(z[:, j], np.arange(lo, hi))).max(initial=0.0) <= 1e-16 * peak
        vals = stepper.d_values[stepper.d_off[j] : stepper.d_off[j] + hi - lo]
        np.testing.assert_allclose(vals, z[lo:hi, j], rtol=0, atol=1e-15 * peak)


def test_the_droppers_near_a_window_by_bisection_are_those_of_the_pass_over_every_dropper() -> None:
    """A^T on windowed columns (:func:`models.catenary_stepper._on_droppers`): with ascending clamp DOFs
    the droppers near a window are found by bisection; the rows equal the general pass's bit for
    bit, for windows inside, across, before and past the line's droppers."""
    from models.catenary_stepper import _on_droppers

    model = build_model(dataclasses.replace(EN50318_LINE, n_spans=4))
    mw, cw = model.dropper_mw, model.dropper_cw
    assert np.all(np.diff(mw) > 0) and np.all(np.diff(cw) > 0)  # the reference line's clamps ascend
    rng = np.random.default_rng(7)
    nf = model.free.size
    for lo, width in [(0, 40), (int(mw[3]) - 5, 300), (int(cw[10]), 1), (nf - 30, 30), (0, nf), (int(mw[0]) - 9, 8)]:
        cols = rng.normal(size=(width, 4))
        general = _on_droppers(cols, lo, mw, cw)
        fast = _on_droppers(cols, lo, mw, cw, sorted_clamps=True)
        assert general[0] == fast[0] and np.array_equal(general[1], fast[1])


def test_a_trailing_pantograph_does_not_disturb_the_leader_before_it_arrives() -> None:
    """Causality: until the second pantograph is on the wire the run equals the single one."""
    model = build_model(EN50318_LINE)
    settings = SimulationSettings(run_to_m=200.0)
    single = simulate(model, Train.single(250 / 3.6, EN50318_PANTOGRAPH), settings)
    two = simulate(
        model,
        Train(250 / 3.6, (EN50318_PANTOGRAPH, EN50318_PANTOGRAPH), (0.0, 150.0)),
        settings,
    )
    enters = int(np.argmax(~np.isnan(two.contact_force_n[1])))
    assert enters > 0
    np.testing.assert_allclose(two.contact_force_n[0, :enters], single.contact_force_n[0, :enters], rtol=1e-12)
    later = two.contact_force_n[1, enters + 500 :]
    later = later[~np.isnan(later)]
    assert later.size and 60 < later.mean() < 180  # the trailing pantograph runs in contact


def test_outputs_are_consistent_with_each_other() -> None:
    model = build_model(EN50318_LINE)
    res = simulate(model, Train.single(300 / 3.6, EN50318_PANTOGRAPH), SimulationSettings(run_to_m=180.0))
    elong = res.mw_height_m - res.cw_height_m - res.dropper_length_m[:, None]
    np.testing.assert_allclose(res.dropper_force_n, 1e5 * np.maximum(elong, 0.0), atol=1e-6)
    # velocities are the derivatives of the heights: each step's rise is the step times the mean
    # of its two velocities (the trapezoid rule, second order like generalized-alpha): 0.11 % of
    # dt max|v| here, against 0.87 % for velocities 1 % off and 4.8 % for 5 % off
    z, v, dt = np.asarray(res.cw_height_m), np.asarray(res.cw_velocity_m_s), res.time_step_s
    rise = np.diff(z, axis=1)
    trapezoid = dt * 0.5 * (v[:, 1:] + v[:, :-1])
    assert np.abs(rise - trapezoid)[:, 5:].max() < 0.003 * dt * np.abs(v).max()
    # uplift is from the wire's static position without the pantograph (EN 50318): at t = 0 the
    # pantograph presses at the first support, which stands up by its static force times the
    # elasticity there; supports three spans on do not feel it
    from models.elasticity import elasticity_m_n

    f0 = float(res.contact_force_n[0, 0])
    assert res.support_uplift_m[0, 0] == pytest.approx(f0 * elasticity_m_n(model, [0.0], f0)[0], rel=1e-9)
    np.testing.assert_allclose(res.support_uplift_m[3:, 0], 0.0, atol=1e-5)
    # at t = 0 the pantograph presses at x = 0: only the droppers of the first spans feel it
    np.testing.assert_allclose(res.dropper_force_n[27:, 0], res.dropper_static_force_n[27:], rtol=1e-3)
    assert res.dropper_force_n[0, 0] < 0.5 * res.dropper_static_force_n[0]
    assert res.dropper_x_m.size == 90 and res.support_x_m.size == 11


def test_same_input_gives_the_same_output() -> None:
    settings = SimulationSettings(run_to_m=100.0)
    train = Train.single(300 / 3.6, EN50318_PANTOGRAPH)
    a = simulate(EN50318_LINE, train, settings)
    b = simulate(EN50318_LINE, train, settings)
    np.testing.assert_array_equal(a.contact_force_n, b.contact_force_n)
    np.testing.assert_array_equal(a.dropper_force_n, b.dropper_force_n)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"time_step_s": 0.0}, "time_step_s"),
        ({"time_step_s": 0.1}, "time_step_s"),
        ({"spectral_radius": 1.5}, "spectral_radius"),
        ({"element_length_m": -0.5}, "element_length_m"),
        ({"contact_stiffness_n_m": 0.0}, "contact_stiffness_n_m"),
        ({"contact_stiffness_n_m": 1e308}, "contact_stiffness_n_m"),  # was a RuntimeError mid-run
    ],
)
def test_bad_settings_are_refused(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ValueError, match=field):
        SimulationSettings(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"run_from_m": -100.0}, "run_from_m"), ({"run_from_m": 50.0, "run_to_m": 40.0}, "run_to_m")],
)
def test_run_window_must_lie_on_the_wire(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ValueError, match=field):
        simulate(EN50318_LINE, Train.single(80.0, EN50318_PANTOGRAPH), SimulationSettings(**kwargs))


def test_not_stepping_the_quiet_wire_changes_nothing_above_round_off() -> None:
    """The wire ahead of the waves is at rest; leaving it out of the steps is exact to round-off."""
    model = build_model(EN50318_LINE)
    train = Train.single(300 / 3.6, EN50318_PANTOGRAPH)
    full = simulate(model, train, SimulationSettings(run_to_m=300.0, skip_quiet_wire=False))
    fast = simulate(model, train, SimulationSettings(run_to_m=300.0, skip_quiet_wire=True))
    np.testing.assert_allclose(fast.contact_force_n, full.contact_force_n, rtol=0, atol=1e-6)
    np.testing.assert_allclose(fast.cw_height_m, full.cw_height_m, rtol=0, atol=1e-10)
    np.testing.assert_allclose(fast.mw_height_m, full.mw_height_m, rtol=0, atol=1e-10)
    np.testing.assert_allclose(fast.dropper_force_n, full.dropper_force_n, rtol=0, atol=1e-5)


@pytest.mark.parametrize("bending_stiffness_nm2", [1e4, 1e5, 1e6])
def test_the_quiet_wire_is_left_out_exactly_on_a_stiff_wire_too(bending_stiffness_nm2: float) -> None:
    """A stiff contact wire's bending waves outrun the strings' (EI = 1e5 N m^2: about 830 m/s as
    a 0.5 m mesh and a 1 ms step carry them, against 1.5 sqrt(T / rho) = 183 m/s): the front
    follows them (stepped_signal_speed_m_s), so leaving the wire beyond it out is still exact to
    round-off. With the strings' front alone the contact force moved by 7.6e-4 / 0.27 / 3.3 N."""
    line = dataclasses.replace(EN50318_LINE, n_spans=4, contact=Wire(20_000.0, 1.35, bending_stiffness_nm2))
    train = Train.single(300 / 3.6, EN50318_PANTOGRAPH)
    full = simulate(line, train, SimulationSettings(skip_quiet_wire=False))
    fast = simulate(line, train)
    np.testing.assert_allclose(fast.contact_force_n, full.contact_force_n, rtol=0, atol=1e-6)
    np.testing.assert_allclose(fast.dropper_force_n, full.dropper_force_n, rtol=0, atol=1e-5)
    assert stepped_signal_speed_m_s(line.contact, 0.5, 1e-3) > 1.5 * line.contact.wave_speed_m_s
    strings = 1.5 * max(EN50318_LINE.messenger.wave_speed_m_s, EN50318_LINE.contact.wave_speed_m_s)
    for h, dt in ((0.5, 1e-3), (0.5, 0.75e-3)):  # the default and converged settings: the strings' front
        assert 1.1 * max(stepped_signal_speed_m_s(w, h, dt) for w in (line.messenger, EN50318_LINE.contact)) < strings
