"""The paper's drop rig: tightening, sideways swings, settling; convergence in n and dt."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from fatigue import count_cycles
from models.dropper import Chain, ChainSettings, DropperWire
from models.dropper_rig import (
    RIG_SETTINGS,
    RigParameters,
    free_fall_estimate,
    large_swings,
    main,
    rig_summary,
    simulate_rig,
)
from models.line import GRAVITY_M_S2


@pytest.fixture(scope="module")
def default_rig():
    return simulate_rig(RigParameters(duration_s=3.0))


def test_rig_static_states(default_rig) -> None:
    _, state = default_rig
    m_dropper = 0.0885 * 1.070
    assert state.sensor_static_n == pytest.approx((0.55 + m_dropper + 3.5 + 5.0) * GRAVITY_M_S2, rel=1e-12)
    assert state.sensor_static_n == pytest.approx(89.709, abs=0.01)
    # lifted by h: the chord is h shorter (less the top's rise on k1 now that it carries less)
    gap = (state.top_start_m - state.bottom_start_m) - (state.top_static_m - state.bottom_static_m)
    rise = state.top_start_m - state.top_static_m
    assert gap == pytest.approx(-0.070 + rise, abs=1e-12)
    assert 0.003 < rise < 0.005  # (m_c1 + m_c2) g / k1 = 4.1 mm, less the slack dropper's pull
    # released at rest from a bowed slack shape whose arc length is the dropper's
    lifted = state.lifted[0]
    arc = np.sum(np.abs(np.diff(lifted)))
    assert arc == pytest.approx(1.070, abs=1e-3)
    assert np.max(np.abs(lifted.real)) > 0.1


def test_rig_tightens_swings_and_settles(default_rig) -> None:
    result, state = default_rig
    s = rig_summary(result, state)
    # m_c1 falls faster than g (k2 keeps its static stretch): tightening well before the
    # free fall's sqrt(2 h / g) = 0.119 s, close to the 1-D estimate with a rigid top
    slack = (state.bottom_start_m - state.bottom_static_m) - (state.top_start_m - state.top_static_m)
    t_1d = free_fall_estimate(RigParameters(), slack)
    assert 0.07 < s["first_tightening_s"] < 0.10
    assert abs(s["first_tightening_s"] - t_1d) < 0.015
    # the chain tightens while still bowed and swinging: softer than a massless 1-D dropper (448 N),
    # near the independent implementation's 325 N (reference data, dropper-model.md; here 289 N)
    assert 250.0 < s["first_sensor_peak_n"] < 400.0
    # left and right several times with large amplitude after it tightened
    assert s["max_lateral_after_tightening_m"] > 0.01
    assert s["mid_swings_over_10mm_after_tightening"] >= 4
    # with the default rig damping the dropper stays tight after the first snap (as in the lab)
    assert s["slack_events_after_tightening"] == 0
    # and the sensor settles to the static weight it carries
    assert abs(s["final_sensor_mean_n"] / state.sensor_static_n - 1.0) < 0.005


def test_rig_without_damping_rebounds() -> None:
    """No damping of the rig's springs: m_c1 bounces, the dropper goes slack and snaps again."""
    result, state = simulate_rig(RigParameters(duration_s=0.6, k1_damping_ratio=0.0, k2_damping_ratio=0.0))
    s = rig_summary(result, state)
    assert s["slack_events_after_tightening"] >= 3
    assert s["min_end_force_after_tightening_n"] < 0.0


def test_large_swings_counts_half_swings() -> None:
    lobe = np.sin(np.linspace(0, np.pi, 50))[1:-1]
    amplitudes_mm = [15, 5, 12, 20, 3, 11]
    x = np.concatenate([(-1) ** i * a * 1e-3 * lobe for i, a in enumerate(amplitudes_mm)])
    assert large_swings(x, 0.01) == 4
    assert large_swings(x, 0.001) == 6


def _run(n: int, factor: float) -> dict[str, tuple[float, float]]:
    chain = Chain([1.07], DropperWire(), n)
    dt = factor * 0.9 * float(chain.stable_time_step().min())
    settings = ChainSettings(n_segments=n, time_step_s=dt, output_step_s=1e-4, lateral_step_s=1e-3)
    result, _ = simulate_rig(RigParameters(duration_s=1.0), settings=settings)
    out = {}
    for name in ("top_force", "bottom_force", "sensor_force"):
        history = result.peak_history(name)
        cycles = count_cycles(history, residue="half")
        out[name] = (float(history.max()), float(np.sum(cycles.counts * cycles.ranges**5)))
    return out


@pytest.mark.slow
def test_rig_converges_in_step_and_segments() -> None:
    """Peak and sum(range^5) of both end forces and the sensor: dt -> dt/2 and n = 30 -> 60 (and
    60 -> 120) each change them by less than 3 % (docs/dropper.md, "Convergence")."""
    base = _run(30, 1.0)
    half = _run(30, 0.5)
    fine = _run(60, 1.0)
    finer = _run(120, 1.0)
    for name in base:
        for coarse, refined in ((base, half), (base, fine), (fine, finer)):
            peak, damage = coarse[name]
            assert abs(refined[name][0] / peak - 1) < 0.03, (name, coarse[name], refined[name])
            assert abs(refined[name][1] / damage - 1) < 0.03, (name, coarse[name], refined[name])
        # what the model reaches: step halving 0.1 %; the segment count converges at second
        # order (measured -1.9 / -0.3 % on the end-force damage for 30 -> 60 -> 120)
        assert abs(half[name][1] / base[name][1] - 1) < 0.005
        assert abs(finer[name][1] / fine[name][1] - 1) < 0.5 * abs(fine[name][1] / base[name][1] - 1)


def test_rig_command_writes_pngs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--out", str(tmp_path), "--duration", "0.3"]) == 0
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert names == ["rig_displacements.png", "rig_lateral_surface.png", "rig_sensor_force.png"]
    assert all((tmp_path / n).stat().st_size > 10_000 for n in names)
    assert "first_tightening_s" in capsys.readouterr().out


@pytest.mark.parametrize("stiff", [{"k1_n_m": 1e10}, {"k2_n_m": 1e10}, {"k1_damping_ratio": 1000.0}])
def test_stiff_rig_springs_shorten_the_step_instead_of_blowing_up(stiff: dict[str, float]) -> None:
    """The rig's own masses on k1 and k2 bound the explicit step too (rig_stable_time_step): a
    top made 'rigid' by k1 = 1e10 N/m (or k2, or a heavily damped k1) ran to 1e71 N and NaN on
    the chain's step; now the step is shortened and the drop stays bounded (a few hundred N, as
    the paper's rig gives 324 N), while the paper's rig keeps the chain's own step, bit for bit."""
    paper, _ = simulate_rig(RigParameters(duration_s=0.3))
    assert paper.time_step_s[0] == Chain([RigParameters().length_m], DropperWire(), RIG_SETTINGS.n_segments).time_step(
        RIG_SETTINGS
    )
    res, _ = simulate_rig(RigParameters(duration_s=0.3, **stiff))
    assert res.time_step_s[0] < paper.time_step_s[0]
    assert np.isfinite(res.top_force_n).all() and 200.0 < float(np.nanmax(res.top_force_n)) < 2000.0
    with pytest.raises(ValueError, match=r"^time_step_s: .* of the rig's masses on k1 and k2"):
        simulate_rig(
            RigParameters(duration_s=0.01, **stiff), settings=dataclasses.replace(RIG_SETTINGS, time_step_s=2e-5)
        )
