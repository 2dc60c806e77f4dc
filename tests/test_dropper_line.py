"""Line mode on the EN 50318 reference run at 300 km/h: multibody droppers next to the FEM springs."""

from __future__ import annotations

import dataclasses
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from models.dropper import ChainSettings
from models.dropper_line import (
    LineWindow,
    clamp_compliance,
    compare_with_fem,
    dropper_windows,
    infer_dropper_stiffness_n_m,
    multibody_steps,
    plot_comparison,
    simulate_line,
    spliced_history,
)
from models.dynamics import SimulationSettings, simulate
from models.en50318 import run_reference
from models.pantograph import Train
from models.presets import EN50318_LINE, EN50318_PANTOGRAPH

pytestmark = pytest.mark.slow

SELECTION = [4, 8, 9, 13]
"""Mid-span short droppers of spans 1 and 2 (slack 11-16 ms) and the two 1.01 m droppers next to
the support between spans 1 and 2 (slack 0.17 s and 0.44 s in the FEM)."""


@pytest.fixture(scope="module")
def catenary():
    result, _ = run_reference(300)
    return result


@pytest.fixture(scope="module")
def line_run(catenary):
    return simulate_line(catenary, SELECTION, clamps=EN50318_LINE)


def test_fem_stiffness_and_windows(catenary) -> None:
    assert infer_dropper_stiffness_n_m(catenary) == pytest.approx(EN50318_LINE.dropper_stiffness_n_m, rel=1e-12)
    window = LineWindow()
    start, end = dropper_windows(catenary, np.arange(90), window)
    # every FEM slack sample lies inside its dropper's window, with the lead before and the
    # settling time after; the windows are far shorter than the ringing record
    gap = catenary.mw_height_m - catenary.cw_height_m - catenary.dropper_length_m[:, None]
    t = catenary.time_s
    for d in range(90):
        slack_t = t[gap[d] <= 0]
        assert slack_t.size, d  # every dropper goes slack at 300 km/h
        assert start[d] == pytest.approx(max(slack_t[0] - window.lead_s, 0.0))
        assert end[d] == pytest.approx(min(slack_t[-1] + window.settle_s, t[-1]))
    assert (end - start).max() < 3.0 < t[-1]
    motion = dropper_windows(catenary, np.arange(90), LineWindow(basis="motion"))
    assert (motion[1] - motion[0]).sum() > 2.5 * (end - start).sum()
    k = clamp_compliance(EN50318_LINE, catenary, [4]).impedance_n_s_m[:, 0]
    assert k == pytest.approx([2 * np.sqrt(16000 * 1.07), 2 * np.sqrt(20000 * 1.35)])


def test_statics_match_the_fem_up_to_the_weight(line_run, catenary) -> None:
    res = line_run
    for k, d in enumerate(SELECTION):
        # the FEM spring's force for the clamp positions where the window starts
        t0 = res.time_s[k, 0]
        gap = np.interp(t0, catenary.time_s, catenary.mw_height_m[d] - catenary.cw_height_m[d])
        f0 = EN50318_LINE.dropper_stiffness_n_m * (gap - catenary.dropper_length_m[d])
        weight = 0.0885 * catenary.dropper_length_m[d] * 9.81
        # the chain's mean tension is the FEM force; the rest bow's angles at the fittings, bent
        # straight under tension, take 0.01 N (0 without an imperfection, 7e-11 N)
        assert 0.5 * (res.static_top_force_n[k] + res.static_bottom_force_n[k]) == pytest.approx(f0, abs=0.02)
        assert res.static_top_force_n[k] - res.static_bottom_force_n[k] == pytest.approx(weight * 29 / 30, rel=1e-3)


def test_the_spliced_history_is_continuous_where_the_window_opens(line_run, catenary) -> None:
    """The FEM spring carries the chain's mean tension: outside the window the top force is the
    FEM's plus half the dropper's weight and the bottom's minus half, so the history does not step
    where the chain takes over (the whole weight at the top and none at the bottom stepped by half
    the weight, 0.2-0.4 N, at every edge)."""
    res = line_run
    for k, d in enumerate(SELECTION):
        first, _ = multibody_steps(res, catenary, k)
        half_weight = 0.5 * 0.0885 * catenary.dropper_length_m[d] * 9.81 * 29 / 30
        for end in ("top", "bottom"):
            history = spliced_history(res, catenary, k, f"{end}_force")
            jump = history[first] - history[first - 1]  # the chain's first sample against the FEM's last
            assert abs(jump) < 0.25 * half_weight, (d, end, jump, half_weight)


def test_multibody_agrees_while_taut_and_differs_at_retightening(line_run, catenary, tmp_path: Path) -> None:
    rows = {int(r["dropper"]): r for r in compare_with_fem(line_run, catenary)}
    for d in SELECTION:
        r = rows[d]
        assert r["correlation_taut"] > 0.95, r
        assert r["correlation"] > 0.9, r
        assert r["rms_diff_taut_n"] < 10.0, r
        # the difference sits at re-tightening: per unit time it is far denser there than elsewhere
        assert r["retightenings"] >= 1
        if d in (8, 9):  # the long droppers' slack episodes: 0.17 s and 0.44 s
            near = r["share_near_retightening"] / r["share_time_near_retightening"]
            far = (1 - r["share_near_retightening"]) / (1 - r["share_time_near_retightening"])
            assert near > 4 * far, r
        assert r["rms_diff_retightening_n"] > 3 * r["rms_diff_taut_n"], r
        # slack and re-tightening: dynamic-buckling compression and snap loads the spring lacks
        assert r["min_multibody_n"] < -10.0
    # the long droppers next to the support bow and swing sideways by centimetres
    assert rows[8]["max_lateral_mm"] > 20 and rows[9]["max_lateral_mm"] > 20
    assert rows[4]["max_lateral_mm"] < 10 and rows[13]["max_lateral_mm"] < 10
    assert rows[9]["peak_multibody_n"] > rows[9]["peak_fem_n"]
    plot_comparison(line_run, catenary, SELECTION.index(9), tmp_path / "cmp.png", (0.5, 2.0))
    assert (tmp_path / "cmp.png").stat().st_size > 10_000


def test_rigid_clamps_pump_the_tension(catenary) -> None:
    """Without the wires' compliance the persistent sideways swing stretches the dropper."""
    short = _shortened(catenary, 2.5)
    settings = ChainSettings(output_step_s=5e-4, record_lateral=False)
    rigid = simulate_line(short, [9], settings=settings, clamps="rigid")
    compliant = simulate_line(short, [9], settings=settings, clamps=EN50318_LINE)
    t = rigid.time_s[0]
    late = t > 1.5
    fem = np.interp(t, short.time_s, short.dropper_force_n[9])
    mean_rigid = 0.5 * (rigid.top_force_n[0] + rigid.bottom_force_n[0])
    mean_comp = 0.5 * (compliant.top_force_n[0] + compliant.bottom_force_n[0])
    assert np.mean(mean_rigid[late]) > 1.5 * np.mean(fem[late])
    assert abs(np.mean(mean_comp[late]) / np.mean(fem[late]) - 1.0) < 0.1


@pytest.mark.parametrize("line", [EN50318_LINE, "rigid"], ids=["compliant-clamps", "rigid-clamps"])
def test_a_dropper_alone_equals_the_same_dropper_in_any_batch(catenary, line) -> None:
    """Bit for bit: a dropper's result depends on nothing but its own inputs, not on the droppers
    simulated with it nor on how they are shared among workers (each chain runs on its own, at
    its own stability limit). With rigid clamps a batch step once moved long droppers' damage
    by 20-33 %."""
    short = _shortened(catenary, 1.2)
    sel = [0, 4, 8, 9, 17, 22]
    batch = simulate_line(short, sel, clamps=line)
    two = simulate_line(short, sel, clamps=line, workers=2)
    for name in ("top_force_extremes_n", "bottom_moment_extremes_nm", "lateral_m", "time_s"):
        assert np.array_equal(getattr(batch, name), getattr(two, name), equal_nan=True), name
    for k, d in enumerate(sel):
        alone = simulate_line(short, [d], clamps=line)
        n = int(alone.n_samples[0])
        assert int(batch.n_samples[k]) == n and batch.time_step_s[k] == alone.time_step_s[0]
        for name in ("top_force_extremes_n", "bottom_force_extremes_n", "top_moment_extremes_nm", "top_height_m"):
            assert np.array_equal(getattr(batch, name)[k, :n], getattr(alone, name)[0, :n]), (d, name)
        # the sideways record: the dropper's own samples, and their times, NaN past them (in a
        # batch the arrays are as wide as its longest window)
        n_lat = alone.lateral_time_s.shape[1]
        assert np.array_equal(batch.lateral_time_s[k, :n_lat], alone.lateral_time_s[0]), d
        assert np.array_equal(batch.lateral_m[k, :n_lat], alone.lateral_m[0]), d
        assert np.all(np.isnan(batch.lateral_time_s[k, n_lat:])) and np.all(np.isnan(batch.lateral_m[k, n_lat:])), d
    assert np.unique(batch.time_step_s).size > 1  # droppers of different lengths step differently


@pytest.mark.parametrize("workers", [1, 2])
def test_progress_is_reported_and_a_raising_callback_stops_the_run(catenary, workers: int) -> None:
    short = _shortened(catenary, 1.5)
    sel = list(range(12))
    seen: list[float] = []
    res = simulate_line(short, sel, clamps=EN50318_LINE, workers=workers, progress=seen.append)
    # in the caller: once per dropper; with workers: as the caller polls them (every 0.1 s)
    assert len(seen) == len(sel) if workers == 1 else len(seen) >= 2
    assert all(0.0 <= f <= 1.0 for f in seen) and seen == sorted(seen)
    assert seen[-1] == pytest.approx(1.0)
    plain = simulate_line(short, sel, clamps=EN50318_LINE, workers=workers)
    assert np.array_equal(res.top_force_n, plain.top_force_n, equal_nan=True)  # watching changes nothing

    class Cancelled(Exception):
        pass

    calls: list[float] = []

    def cancel_early(fraction: float) -> None:
        calls.append(fraction)
        if fraction > 0.1:
            raise Cancelled

    # cancelled on every dropper of the whole passage: a run of many polls (about 1.4 s with two
    # workers), so a poll the machine's load delays cannot land after the end (the 12 droppers of
    # the short record take about three polls, and a late one had seen 1.0)
    with pytest.raises(Cancelled):
        simulate_line(catenary, None, clamps=EN50318_LINE, workers=workers, progress=cancel_early)
    assert calls[-1] < 1.0  # it stopped before the end


def _shortened(catenary, t_end: float):
    keep = catenary.time_s <= t_end
    return replace(
        catenary,
        time_s=catenary.time_s[keep],
        mw_height_m=catenary.mw_height_m[:, keep],
        mw_velocity_m_s=catenary.mw_velocity_m_s[:, keep],
        cw_height_m=catenary.cw_height_m[:, keep],
        cw_velocity_m_s=catenary.cw_velocity_m_s[:, keep],
        dropper_force_n=catenary.dropper_force_n[:, keep],
    )


def test_line_mode_converges_with_the_step(catenary) -> None:
    """Halving the step: peak end force and sum(range^5) of the droppers that go slack."""
    from fatigue import count_cycles
    from models.dropper import Chain, DropperWire

    short = _shortened(catenary, 2.0)
    sel = [8, 9]
    chain = Chain(catenary.dropper_length_m[sel], DropperWire(), 30)
    out = 2.5e-4
    dt = out / np.ceil(out / (0.9 * float(chain.stable_time_step().min())))
    measures = []
    for factor in (1.0, 0.5):
        settings = ChainSettings(time_step_s=dt * factor, output_step_s=out, record_lateral=False)
        res = simulate_line(short, sel, settings=settings, clamps=EN50318_LINE)
        row = []
        for k in range(len(sel)):
            history = res.top_force_extremes_n[k, : res.n_samples[k]].reshape(-1)
            cycles = count_cycles(history, residue="half")
            row.append((history.max(), np.sum(cycles.counts * cycles.ranges**5)))
        measures.append(row)
    for (p1, d1), (p2, d2) in zip(measures[0], measures[1], strict=True):
        assert abs(p2 / p1 - 1) < 0.03
        assert abs(d2 / d1 - 1) < 0.03


@pytest.mark.parametrize(
    ("droppers", "field"),
    [
        ([1.7], r"droppers\[0\]: must be a whole dropper index"),  # was dropper 1
        ([True], r"droppers\[0\]: must be a whole dropper index"),  # was dropper 1
        ([1, 1], "droppers: each dropper at most once"),  # was dropper 1 twice
        ([], "droppers: select at least one dropper"),
        ([90], "droppers: index 90 outside"),
    ],
)
def test_a_bad_dropper_selection_names_the_field(catenary, droppers: list[object], field: str) -> None:
    with pytest.raises(ValueError, match="^" + field):
        simulate_line(catenary, droppers, clamps=EN50318_LINE)  # type: ignore[arg-type]


def test_clamps_from_another_line_than_the_catenary_runs_on_are_refused(catenary) -> None:
    other = dataclasses.replace(EN50318_LINE, n_spans=3)  # 27 droppers against the run's 90
    with pytest.raises(ValueError, match=r"^clamps: the line's droppers \(27\) are not those of the catenary run"):
        simulate_line(catenary, [4], clamps=other)
    moved = dataclasses.replace(
        EN50318_LINE, dropper_positions_m=tuple(p + 0.5 for p in EN50318_LINE.dropper_positions_m)
    )
    with pytest.raises(ValueError, match=r"^clamps"):
        simulate_line(catenary, [4], clamps=moved)


def test_the_stiffness_is_the_fems_with_the_pantograph_on_the_wire_from_the_start() -> None:
    """Force and stretch of one state: with the pantograph pushing at t = 0 the static force of
    the line without it over the first step's stretch was 17 % off on this short line."""
    line = dataclasses.replace(EN50318_LINE, n_spans=1, dropper_positions_m=(20.0, 40.0))
    settings = SimulationSettings(pantograph_start="all_on_wire", run_from_m=30.0)
    cat = simulate(line, Train.single(300 / 3.6, EN50318_PANTOGRAPH), settings)
    assert infer_dropper_stiffness_n_m(cat) == pytest.approx(line.dropper_stiffness_n_m, rel=1e-9)


def test_the_ambient_sideways_state_is_a_first_mode_swing_of_the_taut_dropper() -> None:
    """sideways_m = (a, b): at the window's start the dropper is displaced a sin(pi s / L) and
    moves b omega_1 sin(pi s / L). Against the same run without it (the difference of the two
    is the swing, the motion being linear at 1e-3 m): the start shape is a sin(pi s / L); the
    displaced dropper swings as a cos(omega t), which gives the omega it swings at; the moving
    one starts at b omega and reaches b sin(omega t), so b is the mode's velocity amplitude in
    position units (the velocity term dropped or mis-scaled would fail both)."""
    line = dataclasses.replace(EN50318_LINE, n_spans=3)
    cat = simulate(line, Train.single(250 / 3.6, EN50318_PANTOGRAPH))
    settings = ChainSettings(lateral_step_s=1e-4, output_step_s=1e-4)
    d, a, b, t_end = 9, 1e-3, 1e-3, 5e-3

    def swing(state: list[float]) -> tuple[np.ndarray, np.ndarray]:
        run = simulate_line(cat, [d], clamps=line, settings=settings, sideways_m=[state])
        return run.lateral_time_s[0] - run.lateral_time_s[0, 0], run.lateral_m[0] - rest.lateral_m[0]

    rest = simulate_line(cat, [d], clamps=line, settings=settings)
    t, displaced = swing([a, 0.0])
    n = displaced.shape[1] - 1
    np.testing.assert_allclose(displaced[0], a * np.sin(np.pi * np.arange(n + 1) / n), atol=1e-12)
    mid = n // 2
    omega = float(np.arccos(np.interp(t_end, t, displaced[:, mid]) / a) / t_end)
    assert 40.0 < omega < 120.0  # the first mode of a ~1 m dropper at 35-75 N: 60-90 rad/s
    quarter = t < t_end
    np.testing.assert_allclose(displaced[quarter, mid], a * np.cos(omega * t[quarter]), atol=0.02 * a)
    t, moving = swing([0.0, b])
    assert np.abs(moving[0]).max() < 1e-15
    assert (moving[1, mid] - moving[0, mid]) / t[1] == pytest.approx(b * omega, rel=0.02)
    np.testing.assert_allclose(moving[quarter, mid], b * np.sin(omega * t[quarter]), atol=0.02 * b)
