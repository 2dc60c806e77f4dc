"""Conventions as explicit options: each one tested where it cannot fake (issue item 2)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.signal as sps

from models.catenary import build_model
from models.catenary_stepper import _static_contact_force, _Stepper
from models.dynamics import (
    CatenaryResult,
    SimulationSettings,
    _initial_static,
    cached_model,
    section_settings,
    simulate,
)
from models.en50318 import ContactForceFilter, evaluate, reference_section_m, run_reference
from models.pantograph import Pantograph, Train
from models.presets import EN50318_LINE, EN50318_PANTOGRAPH, ILLUSTRATIVE_3MASS_PANTOGRAPH
from tests.test_catenary_dynamics import reference_run

# --- the contact-force filter -----------------------------------------------------------------

DT_S = 1.0e-3
TIME_S = np.arange(4000) * DT_S
LOW_HZ, HIGH_HZ = 5.0, 45.0
SIGNAL_N = 120.0 + 30.0 * np.sin(2 * np.pi * LOW_HZ * TIME_S) + 10.0 * np.sin(2 * np.pi * HIGH_HZ * TIME_S + 0.3)


def _butterworth_gain(f_hz: float, cutoff_hz: float, order: int, dt_s: float) -> float:
    """|H| of the digital Butterworth (bilinear transform, pre-warped at the cut-off), closed form."""
    ratio = np.tan(np.pi * f_hz * dt_s) / np.tan(np.pi * cutoff_hz * dt_s)
    return float(1.0 / np.sqrt(1.0 + ratio ** (2 * order)))


@pytest.mark.parametrize("order", [2, 4])
def test_zero_phase_butterworth_matches_scipy_and_the_closed_form_gain(order: int) -> None:
    filt = ContactForceFilter(kind="butterworth", cutoff_hz=20.0, order=order, phase="zero")
    out = filt.apply(SIGNAL_N, DT_S)
    sos = sps.butter(order, 20.0, fs=1.0 / DT_S, output="sos")
    assert np.max(np.abs(out - sps.sosfiltfilt(sos, SIGNAL_N))) < 1e-12
    # away from the ends, each sinusoid comes out in phase, scaled by |H|^2 (forward + backward)
    g_lo, g_hi = (_butterworth_gain(f, 20.0, order, DT_S) ** 2 for f in (LOW_HZ, HIGH_HZ))
    expected = 120.0 + g_lo * 30.0 * np.sin(2 * np.pi * LOW_HZ * TIME_S)
    expected += g_hi * 10.0 * np.sin(2 * np.pi * HIGH_HZ * TIME_S + 0.3)
    inner = slice(1000, 3000)
    assert np.max(np.abs(out[inner] - expected[inner])) < 1e-6


def test_causal_butterworth_matches_scipy_and_lags_by_its_phase() -> None:
    filt = ContactForceFilter(kind="butterworth", cutoff_hz=20.0, order=4, phase="causal")
    out = filt.apply(SIGNAL_N, DT_S)
    sos = sps.butter(4, 20.0, fs=1.0 / DT_S, output="sos")
    ref = sps.sosfilt(sos, SIGNAL_N, zi=sps.sosfilt_zi(sos) * SIGNAL_N[0])[0]
    assert np.max(np.abs(out - ref)) < 1e-12
    _, h = sps.sosfreqz(sos, worN=[LOW_HZ, HIGH_HZ], fs=1.0 / DT_S)
    expected = 120.0 + np.abs(h[0]) * 30.0 * np.sin(2 * np.pi * LOW_HZ * TIME_S + np.angle(h[0]))
    expected += np.abs(h[1]) * 10.0 * np.sin(2 * np.pi * HIGH_HZ * TIME_S + 0.3 + np.angle(h[1]))
    assert abs(np.abs(h[0]) - _butterworth_gain(LOW_HZ, 20.0, 4, DT_S)) < 1e-12
    inner = slice(1000, 4000)
    assert np.max(np.abs(out[inner] - expected[inner])) < 1e-6


def test_no_filter_returns_the_signal_and_the_ideal_one_is_the_default() -> None:
    assert np.array_equal(ContactForceFilter(kind="none").apply(SIGNAL_N, DT_S), SIGNAL_N)
    ideal = ContactForceFilter().apply(SIGNAL_N, DT_S)
    expected = 120.0 + 30.0 * np.sin(2 * np.pi * LOW_HZ * TIME_S)  # 45 Hz removed exactly (whole periods)
    assert np.max(np.abs(ideal - expected)) < 1e-9


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"kind": "bessel"}, "kind"),
        ({"cutoff_hz": 0.0}, "cutoff_hz"),
        ({"cutoff_hz": float("nan")}, "cutoff_hz"),
        ({"order": 0}, "order"),
        ({"order": 2.0}, "order"),
        ({"phase": "reverse"}, "phase"),
        ({"order": 2}, "order"),  # the ideal filter's: it would be ignored (was accepted)
        ({"kind": "none", "phase": "causal"}, "phase"),
    ],
)
def test_bad_filters_are_refused(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(ValueError, match=rf"^{field}: "):
        ContactForceFilter(**kwargs)  # type: ignore[arg-type]


def test_a_butterworth_cutoff_above_nyquist_is_refused() -> None:
    with pytest.raises(ValueError, match=r"^cutoff_hz: "):
        ContactForceFilter(kind="butterworth", cutoff_hz=600.0).apply(SIGNAL_N, DT_S)


# --- evaluation of runs: filters and the uplift of each pantograph ----------------------------


@pytest.fixture(scope="module")
def two_pantograph_run() -> CatenaryResult:
    """Two pantographs 60 m apart on a 5-span line (the second sees the wire the first set moving)."""
    line = dataclasses.replace(EN50318_LINE, n_spans=5)
    train = Train(300 / 3.6, (EN50318_PANTOGRAPH, EN50318_PANTOGRAPH), (0.0, 60.0))
    return simulate(line, train, SimulationSettings())


def test_uplift_per_pantograph_is_taken_over_its_own_passage(two_pantograph_run: CatenaryResult) -> None:
    res = two_pantograph_run
    section = (120.0, 240.0)
    lead, trail = (evaluate(res, section, pantograph=p) for p in (0, 1))
    # the whole-run maximum is the same number for both (its documented meaning)
    assert lead.uplift_max_mm == trail.uplift_max_mm
    # by hand: at each support of the section, while that pantograph is within 30 m of it
    at = np.flatnonzero((res.support_x_m >= 120.0 - 1e-6) & (res.support_x_m <= 240.0 + 1e-6))
    for p, stats in ((0, lead), (1, trail)):
        pos = res.pantograph_position_m[p]
        on = ~np.isnan(res.contact_force_n[p])
        own = max(np.max(res.support_uplift_m[s, on & (np.abs(pos - res.support_x_m[s]) <= 30.0)]) for s in at)
        assert stats.uplift_passage_max_mm == pytest.approx(1000.0 * own, rel=1e-12)
        assert stats.uplift_passage_max_mm <= stats.uplift_max_mm
    # the trailing pantograph lifts the already moving wire further than the leading one
    assert trail.uplift_passage_max_mm > lead.uplift_passage_max_mm
    assert lead.uplift_passage_max_mm < lead.uplift_max_mm


def test_evaluate_takes_a_filter_and_the_ideal_default_is_unchanged(two_pantograph_run: CatenaryResult) -> None:
    res = two_pantograph_run
    section = (120.0, 240.0)
    default = evaluate(res, section)
    assert evaluate(res, section, force_filter=ContactForceFilter()) == default
    raw = evaluate(res, section, force_filter=ContactForceFilter(kind="none"))
    butter = evaluate(res, section, force_filter=ContactForceFilter(kind="butterworth", order=4))
    # filtering removes variance; the mean is kept (the zero-phase pass has DC gain 1: what is
    # left, 0.01 N, is the section's ends, where the filtered and the ideal signal differ)
    assert butter.std_n < raw.std_n and default.std_n < raw.std_n
    assert abs(butter.mean_n - default.mean_n) < 0.05
    assert raw.contact_loss_pct == default.contact_loss_pct  # counted on the unfiltered force
    with pytest.raises(ValueError, match=r"^cutoff_hz: "):
        evaluate(res, section, cutoff_hz=10.0, force_filter=ContactForceFilter())


def test_a_4th_order_zero_phase_butterworth_lowers_sigma_by_about_1_n_on_the_reference_model() -> None:
    """The reference data's independent implementation: sigma about 1 N below the ideal filter's."""
    res, ideal = run_reference(300)
    butter = evaluate(res, reference_section_m(), force_filter=ContactForceFilter(kind="butterworth", order=4))
    assert 0.5 < ideal.std_n - butter.std_n < 2.0  # measured 1.31 N at 300 km/h (0.59 N at 250)


# --- the pantograph: where the aerodynamic force acts, and the springs' reference -------------

SHORT_LINE = dataclasses.replace(EN50318_LINE, n_spans=2)
K_C = SimulationSettings().contact_stiffness_n_m


def _two_mass(**kwargs: object) -> Pantograph:
    """A 2-mass head with a frame spring stiff enough to show the conventions (500 N/m)."""
    base = {
        "masses_kg": (7.2, 15.0),
        "stiffnesses_n_m": (4200.0, 500.0),
        "dampings_n_s_m": (10.0, 90.0),
        "static_force_n": 120.0,
        "aero_a_n": 20.0,
    }
    return Pantograph(**{**base, **kwargs})  # type: ignore[arg-type]


def _start_wire_height(train: Train, start_m: float) -> float:
    """Contact-wire height under the leading pantograph in the coupled static state (the model's)."""
    model = cached_model(SHORT_LINE, SimulationSettings().element_length_m)
    x = _initial_static(model, train, np.array([start_m]), np.array([True]), K_C)
    idx, w = model.contact_vector(start_m)
    return float(w @ x[idx])


def _first_forces(panto: Pantograph, speed_m_s: float = 80.0, start_m: float = 30.0) -> tuple[np.ndarray, Train]:
    train = Train.single(speed_m_s, panto)
    run_m = min(5.0, 0.5 * speed_m_s)  # 0.5 s of run at most (500 steps)
    res = simulate(SHORT_LINE, train, SimulationSettings(run_from_m=start_m, run_to_m=start_m + run_m))
    return res.contact_force_n[0], train


@pytest.mark.parametrize("location", ["lowest_mass", "head"])
def test_the_static_contact_force_follows_the_closed_form_of_where_the_aero_force_acts(location: str) -> None:
    """2 masses, design-height reference: the static force at the start from the chain by hand."""
    panto = _two_mass(aero_location=location)
    forces, train = _first_forces(panto)
    wc = _start_wire_height(train, 30.0)
    k0, k1 = panto.stiffnesses_n_m
    f0, fa = panto.static_force_n, panto.aero_a_n
    if location == "head":  # both springs carry f0 + fa - lam
        s = 1 / k0 + 1 / k1
        lam = (f0 + K_C * s * (f0 + fa) - K_C * wc) / (1 + K_C * s)
    else:  # the frame spring carries f0 + fa - lam, the head spring f0 - lam
        lam = (f0 + K_C * ((f0 + fa) / k1 + f0 / k0 - wc)) / (1 + K_C * (1 / k0 + 1 / k1))
    assert forces[0] == pytest.approx(lam, abs=1e-6)


def test_a_split_of_all_on_the_lowest_mass_is_the_default_to_round_off() -> None:
    default, _ = _first_forces(_two_mass())
    split, _ = _first_forces(_two_mass(aero_location="split", aero_split=(0.0, 1.0)))
    head, _ = _first_forces(_two_mass(aero_location="head"))
    assert np.nanmax(np.abs(split - default)) < 1e-9
    assert np.nanmax(np.abs(head - default)) > 0.1


@pytest.mark.parametrize(
    "panto",
    [
        _two_mass(force_reference="start"),
        _two_mass(force_reference="start", aero_location="head"),
        dataclasses.replace(
            ILLUSTRATIVE_3MASS_PANTOGRAPH, stiffnesses_n_m=(9430.0, 14100.0, 300.0), force_reference="start"
        ),
    ],
    ids=["2-mass", "2-mass-aero-on-head", "3-mass"],
)
def test_with_the_start_reference_the_static_contact_force_at_the_start_is_the_one_given(panto: Pantograph) -> None:
    """Static + aero to 1e-6 N at the start, and the start is an equilibrium of the stepped model."""
    forces, train = _first_forces(panto, speed_m_s=0.1)
    target = panto.uplift_force_n(train.speed_m_s)
    assert abs(forces[0] - target) < 1e-6
    # the start is an equilibrium of the stepped model too: at 0.1 m/s the force drifts by what
    # moving the load along the wire does (< 1e-3 N in 20 ms, as with the default reference);
    # a reference force missing in the stepper would leave k_roof x height unbalanced
    design, _ = _first_forces(dataclasses.replace(panto, force_reference="design_height"), speed_m_s=0.1)
    assert np.max(np.abs(forces[:20] - forces[0])) < 2e-3
    assert np.max(np.abs(design[:20] - design[0])) < 2e-3
    assert abs(design[0] - target) > 1.0  # the default reference: static + aero - k_roof x height


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"aero_location": "roof"}, "aero_location"),
        ({"aero_location": "split"}, "aero_split"),
        ({"aero_location": "split", "aero_split": (0.5, 0.6)}, "aero_split"),
        ({"aero_location": "split", "aero_split": (-0.5, 1.5)}, r"aero_split\[0\]"),
        ({"aero_split": (0.5, 0.5)}, "aero_split"),
        ({"force_reference": "roof"}, "force_reference"),
    ],
)
def test_bad_pantograph_conventions_are_refused(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(ValueError, match=rf"^{field}: "):
        _two_mass(**kwargs)


# --- the Rayleigh stiffness term on the droppers -----------------------------------------------


def test_beta_on_the_droppers_is_the_assembled_matrix_in_the_stepper() -> None:
    """The stepper with beta on the taut droppers equals the brute-force generalized-alpha solve
    whose damping matrix is the assembled one, C = alpha M + beta (K_wires + K_droppers,taut)."""
    line = dataclasses.replace(EN50318_LINE, n_spans=2, rayleigh_beta_on="wires_and_taut_droppers")
    model = build_model(line, element_length_m=1.0)
    c_d = model.dropper_damping_matrix()
    k_all = model.stiffness + line.dropper_stiffness_n_m * (model.dropper_incidence() @ model.dropper_incidence().T)
    diff = (model.damping + c_d) - (line.rayleigh_alpha_1_s * model.mass + line.rayleigh_beta_s * k_all)
    assert abs(diff).max() < 1e-12 * abs(model.damping).max()  # (no end dashpots on pinned ends)
    settings = SimulationSettings(time_step_s=1e-3, element_length_m=1.0, run_from_m=20.0, run_to_m=110.0)
    train = Train.single(300 / 3.6, EN50318_PANTOGRAPH)
    fast = simulate(model, train, settings)
    n_steps = 400
    slow = reference_run(dataclasses.replace(model, damping=(model.damping + c_d).tocsr()), train, settings, n_steps)
    np.testing.assert_allclose(fast.contact_force_n[0, :n_steps], slow, rtol=1e-7, atol=1e-6)
    wires_only = simulate(build_model(dataclasses.replace(line, rayleigh_beta_on="wires"), 1.0), train, settings)
    assert np.max(np.abs(wires_only.contact_force_n[0, :n_steps] - slow)) > 1e-3  # the option shows


def test_the_droppers_damping_power_is_v_c_v_of_the_assembled_dropper_part() -> None:
    """Power dissipated by the droppers' Rayleigh term, v^T C_d v from the assembled matrix, equals
    beta k_d times the squared elongation rates the run records; zero with the default."""
    line = dataclasses.replace(EN50318_LINE, n_spans=3, rayleigh_beta_on="wires_and_taut_droppers")
    model = cached_model(line, 0.5)
    res = simulate(model, Train.single(300 / 3.6, EN50318_PANTOGRAPH), SimulationSettings())
    in_line = np.flatnonzero(model.mesh.dropper_in_line)
    v = np.zeros((model.free.size, res.time_s.size))
    v[model.dropper_mw[in_line]] = res.mw_velocity_m_s
    v[model.dropper_cw[in_line]] = res.cw_velocity_m_s
    c_d = model.dropper_damping_matrix()
    # the matrix's rows of the anchor spans' droppers are left out with their velocities (zero in v)
    power_matrix = np.einsum("it,it->t", v, c_d @ v)
    rate = res.mw_velocity_m_s - res.cw_velocity_m_s
    power_droppers = line.rayleigh_beta_s * line.dropper_stiffness_n_m * np.sum(rate**2, axis=0)
    np.testing.assert_allclose(power_matrix, power_droppers, rtol=1e-12, atol=1e-15)
    energy_j = float(np.sum(power_matrix) * res.time_step_s)
    assert energy_j > 0.5  # 2.79 J over the passage on these 3 spans at 300 km/h
    assert cached_model(dataclasses.replace(line, rayleigh_beta_on="wires"), 0.5).dropper_damping_matrix().nnz == 0


# --- every pantograph on the wire from the start, in coupled static equilibrium ----------------

FOUR_SPANS = dataclasses.replace(EN50318_LINE, n_spans=4)
TWO_PANTOGRAPHS_60_M = (EN50318_PANTOGRAPH, EN50318_PANTOGRAPH), (0.0, 60.0)


def _two(speed_m_s: float) -> Train:
    return Train(speed_m_s, *TWO_PANTOGRAPHS_60_M)


def test_all_on_wire_starts_in_the_coupled_static_equilibrium() -> None:
    """Both contact forces at t = 0 are the static ones with both loads on the wire (solved here
    by the model's nonlinear statics and the pantograph's closed form), and the stepped model
    stays there: at 0.1 m/s the forces drift by < 1e-2 N in 20 steps (3e-3 N measured, the moving
    load's own quasi-static change; entering against a fixed wire would jump by tens of N)."""
    train = _two(1.0)
    settings = SimulationSettings(time_step_s=0.01, run_from_m=90.0, run_to_m=91.0, pantograph_start="all_on_wire")
    res = simulate(FOUR_SPANS, train, settings)
    f0 = res.contact_force_n[:, 0]
    model = cached_model(FOUR_SPANS, settings.element_length_m)
    state = model.static_with_loads([(90.0, float(f0[0])), (30.0, float(f0[1]))])
    x = state.displacement_m[model.free]
    for p, pos in ((0, 90.0), (1, 30.0)):
        idx, w = model.contact_vector(pos)
        assert abs(_static_contact_force(train, p, float(w @ x[idx]), K_C, 1.0) - f0[p]) < 1e-6
    alone = simulate(FOUR_SPANS, Train.single(1.0, EN50318_PANTOGRAPH), settings).contact_force_n[0, 0]
    assert abs(alone - f0[0]) > 1e-3  # the trailing pantograph's load is felt 60 m ahead (coupled)
    # the first 20 steps at 0.1 m/s, stepped as simulate() steps them, from that state
    slow = _two(0.1)
    fine = dataclasses.replace(settings, time_step_s=1e-3)
    n_steps = 20
    positions = np.array([[90.0], [30.0]]) + 0.1 * 1e-3 * np.arange(n_steps)[None, :]
    on_wire = np.ones_like(positions, dtype=bool)
    x0 = _initial_static(model, slow, positions[:, 0], on_wire[:, 0], K_C)
    forces, _ = _Stepper(model, slow, fine).run(x0, positions, on_wire, np.zeros(0, dtype=np.int64))
    assert np.max(np.abs(forces - forces[:, :1])) < 1e-2
    assert np.max(np.abs(forces[:, 0] - f0)) < 1e-6  # the same static state at 0.1 m/s (no aero)


def test_a_coupled_start_equals_a_longer_run_in_which_both_are_already_in_contact() -> None:
    """Start both pantographs on the wire at 120 m / 60 m, or 30 m earlier and let them run there:
    at a quasi-static 1 m/s the forces from there on agree within 1 N (what is left is the longer
    run's ringing, about proportional to the speed); with the old convention the trailing one
    enters from rest against a fixed wire and its force is off by tens of newtons."""
    train = _two(1.0)

    def run(run_from_m: float, start: str) -> CatenaryResult:
        settings = SimulationSettings(time_step_s=0.01, run_from_m=run_from_m, run_to_m=170.0)
        return simulate(FOUR_SPANS, train, dataclasses.replace(settings, pantograph_start=start))  # type: ignore[arg-type]

    long, coupled, entering = run(90.0, "all_on_wire"), run(120.0, "all_on_wire"), run(90.0, "enter_at_run_from")
    for other, bound in ((coupled, 1.0), (entering, None)):
        worst = 0.0
        for p in (0, 1):
            xs, fs = other.pantograph_position_m[p], other.contact_force_n[p]
            sel = (xs >= 120.0 - 60.0 * p) & ~np.isnan(fs) & (other.pantograph_position_m[0] < 169.0)
            xl, fl = long.pantograph_position_m[p], long.contact_force_n[p]
            worst = max(worst, float(np.max(np.abs(fs[sel] - np.interp(xs[sel], xl, fl)))))
        if bound is None:
            assert worst > 10.0
        else:
            assert worst < bound
        print(f"coupled-start check: max |difference| to the longer run {worst:.3f} N")


def test_section_settings_give_every_pantograph_its_run_in_and_run_out() -> None:
    train = _two(300 / 3.6)
    settings = section_settings((120.0, 180.0), run_in_m=60.0, run_out_m=30.0)
    res = simulate(FOUR_SPANS, train, settings)
    for p, offset in enumerate(train.pantograph_offsets_m):
        pos = res.pantograph_position_m[p][~np.isnan(res.contact_force_n[p])]
        assert pos[0] == pytest.approx(60.0 - offset)
        assert pos[-1] >= 210.0 - 300 / 3.6 * settings.time_step_s
    stats = [evaluate(res, (120.0, 180.0), pantograph=p) for p in (0, 1)]
    assert all(np.isfinite(s.std_n) for s in stats)


def test_all_on_wire_needs_the_last_pantograph_on_the_modelled_wire() -> None:
    train = Train(80.0, (EN50318_PANTOGRAPH, EN50318_PANTOGRAPH), (0.0, 200.0))
    with pytest.raises(ValueError, match=r"^run_from_m: "):
        simulate(FOUR_SPANS, train, SimulationSettings(run_from_m=100.0, pantograph_start="all_on_wire"))
    with pytest.raises(ValueError, match=r"^pantograph_start: "):
        SimulationSettings(pantograph_start="behind")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^run_in_m: "):
        section_settings((120.0, 180.0), run_in_m=-1.0, run_out_m=0.0)
