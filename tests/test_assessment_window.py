"""The stepping window in assessments (Assessment.stepping_window, options.stepping_window): each
passage steps the documented window at its own drawn speed; where the window is longer than the
line it is the full line; the refusals name the option (docs/catenary.md, "Stepping window")."""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

import numpy as np
import pytest

from fatigue import preset_curve
from models import assessment as assessment_module
from models.assessment import (
    WINDOWED,
    Assessment,
    Ensemble,
    FatigueSetup,
    TrainType,
    member_draws,
    passage_row,
    run_member,
)
from models.dynamics import SimulationSettings, fastest_wave_speed_m_s, simulate, window_lengths_m
from models.elasticity import comparison_lines
from models.line import Wire
from models.pantograph import Train
from models.presets import EN50318_LINE, EN50318_PANTOGRAPH
from service.convert import SpecError, assessment_from_request, simulation_from_request
from service.schemas import EXAMPLE_ASSESSMENT, AssessmentRequest, SimulationRequest

COARSE = SimulationSettings(time_step_s=2e-3, element_length_m=1.0)


def _assessment(n_spans: int, window: bool, speed_kmh: float = 300.0) -> Assessment:
    return Assessment(
        line=dataclasses.replace(EN50318_LINE, n_spans=n_spans),
        traffic=(TrainType("train", Train.single(speed_kmh / 3.6, EN50318_PANTOGRAPH), 120.0),),
        fatigue=FatigueSetup(preset_curve("illustrative-dropper-load-k5")),
        ensemble=Ensemble(members=2),
        settings=COARSE,
        stepping_window=window,
    )


def test_each_passage_steps_the_window_of_its_own_drawn_speed(monkeypatch: pytest.MonkeyPatch) -> None:
    """The members' speeds scatter; each catenary run gets window_lengths_m at its own speed (and
    the assessment's other settings unchanged)."""
    seen: list[SimulationSettings] = []
    real = assessment_module.simulate

    def spy(line: Any, train: Any, settings: SimulationSettings, **kw: Any) -> Any:
        seen.append(settings)
        return real(line, train, settings, **kw)

    monkeypatch.setattr(assessment_module, "simulate", spy)
    a = _assessment(3, True)
    for member in (0, 1):
        run_member(a, 0, member)
        speed = member_draws(a, 0, member).train.speed_m_s
        behind, ahead = window_lengths_m(a.line, speed)
        assert seen[-1] == dataclasses.replace(COARSE, window_behind_m=behind, window_ahead_m=ahead)
    assert seen[0].window_behind_m != seen[1].window_behind_m  # two drawn speeds, two windows


@pytest.mark.slow
def test_on_a_line_shorter_than_the_window_the_assessment_is_the_full_lines() -> None:
    """The 10-span reference line at 250 km/h (window 1004 m each side, longer than the 600 m the
    train runs): the window never cuts, every dropper's damage and force is the full line's."""
    full = run_member(_assessment(10, False, 250.0), 0, 0)
    win = run_member(_assessment(10, True, 250.0), 0, 0)
    np.testing.assert_array_equal(win.damage, full.damage)
    np.testing.assert_array_equal(win.max_force_n, full.max_force_n)


def test_the_window_is_refused_on_a_stitched_line_and_any_run_for_a_train_at_the_wave_speed() -> None:
    """At or above the contact wire's wave speed sqrt(T / rho) the string's response has no bound:
    refused with and without the window (it ran before without it, to 59 % contact loss at 600
    km/h), and so is a timetable speed below it whose members' drawn speeds reach it (at once,
    not in member k); just below it, a run is accepted."""
    _, stitched = comparison_lines(4)
    with pytest.raises(ValueError, match=r"^stepping_window: not available on a line with stitch wires"):
        dataclasses.replace(_assessment(4, True), line=stitched)
    c = EN50318_LINE.contact.wave_speed_m_s
    assert c <= fastest_wave_speed_m_s(EN50318_LINE)
    fast = TrainType("fast", Train.single(1.01 * c, EN50318_PANTOGRAPH), 10.0)
    for window in (True, False):
        with pytest.raises(
            ValueError, match=r"^traffic\[0\]\.train\.speed_m_s: train type 'fast' runs at 442\.6 km/h .* 438\.2 km/h"
        ):
            dataclasses.replace(_assessment(4, window), traffic=(fast,))
    with pytest.raises(ValueError, match=r"^speed_m_s: the train runs at .* % of the contact wire's wave speed"):
        simulate(EN50318_LINE, fast.train)
    close = TrainType("close", Train.single(0.99 * c, EN50318_PANTOGRAPH), 10.0, speed_sigma_m_s=0.05 * c)
    with pytest.raises(ValueError, match=r"^traffic\[0\]\.speed_sigma_m_s: member \d+ of train type 'close'"):
        dataclasses.replace(_assessment(4, True), traffic=(close,), ensemble=Ensemble(members=32))
    below = TrainType("below", Train.single(0.99 * c, EN50318_PANTOGRAPH), 10.0, speed_sigma_m_s=0.0)
    dataclasses.replace(_assessment(4, False), traffic=(below,))


def test_settings_a_stitched_line_or_the_line_cannot_take_are_refused_at_once() -> None:
    _, stitched = comparison_lines(4)
    with pytest.raises(ValueError, match=r"^settings.window_behind_m: not available on a line with stitch wires"):
        dataclasses.replace(_assessment(4, False), line=stitched, settings=SimulationSettings(window_behind_m=100.0))
    with pytest.raises(ValueError, match=r"^settings.run_from_m: must lie on the modelled wire"):
        dataclasses.replace(_assessment(4, False), settings=SimulationSettings(run_from_m=1e4))


def test_the_option_reaches_the_assessment_and_a_stitched_line_is_422_under_it() -> None:
    body: dict[str, Any] = copy.deepcopy(EXAMPLE_ASSESSMENT)
    body.setdefault("options", {})["stepping_window"] = True
    assert assessment_from_request(AssessmentRequest.model_validate(body)).stepping_window
    assert not assessment_from_request(AssessmentRequest.model_validate(EXAMPLE_ASSESSMENT)).stepping_window
    body["line"] = {
        "n_spans": 4,
        "dropper_positions_m": [9.5, 16.25, 23.0, 30.0, 37.0, 43.75, 50.5],
        "stitch_wire": {"length_m": 18.0, "tension_n": 3500.0, "dropper_positions_m": [-4.5, 4.5]},
    }
    with pytest.raises(SpecError) as err:
        assessment_from_request(AssessmentRequest.model_validate(body))
    assert err.value.loc == ("options", "stepping_window")


def test_a_passage_counts_its_droppers_in_groups_bit_for_bit(monkeypatch: pytest.MonkeyPatch) -> None:
    """run_member simulates and counts the droppers DROPPER_GROUP at a time (their histories are
    dropped once counted); the member, and the histories the representative one keeps, are the
    same as with all of them in one group, bit for bit (the samples each dropper has)."""
    a = _assessment(3, False)
    assert assessment_module.DROPPER_GROUP >= 27  # the 3-span line's droppers: one group
    whole = run_member(a, 0, 1, keep_histories=True)
    monkeypatch.setattr(assessment_module, "DROPPER_GROUP", 4)
    stages: list[str] = []
    grouped = run_member(a, 0, 1, keep_histories=True, report=lambda stage, fraction: stages.append(stage))
    assert grouped.damage.size == whole.damage.size > 2 * 4 * 2
    for name in ("damage", "max_force_n", "min_force_n", "fem_max_force_n", "fem_min_force_n", "slack_time_s"):
        np.testing.assert_array_equal(getattr(grouped, name), getattr(whole, name), err_msg=name)
    switches = [s for i, s in enumerate(stages) if i == 0 or s != stages[i - 1]]
    assert switches[:5] == ["catenary", "droppers", "fatigue", "droppers", "fatigue"]
    h, g = whole.histories, grouped.histories
    assert h is not None and g is not None and list(g) == list(h)
    np.testing.assert_array_equal(g["mb_samples"], h["mb_samples"])
    for j, n in enumerate(h["mb_samples"]):
        for key in ("mb_time_s", "mb_top_force_n", "mb_bottom_force_n", "mb_top_moment_nm", "mb_bottom_moment_nm"):
            np.testing.assert_array_equal(g[key][j, :n], h[key][j, :n], err_msg=key)
        valid = ~np.isnan(h["lateral_m"][j, :, 0])
        np.testing.assert_array_equal(g["lateral_m"][j][valid], h["lateral_m"][j][valid])
    windowed = [f"{name}_{part}" for name in WINDOWED for part in ("window", "first_step", "samples")]
    for key in (*windowed, "node_arc_m", "cycle_ranges", "cycle_counts", "cycle_offsets", "critical_end"):
        np.testing.assert_array_equal(g[key], h[key], err_msg=key)


def test_the_representative_passage_keeps_histories_that_grow_with_the_line() -> None:
    """With the window, each dropper's FEM force and each support's uplift are kept over their
    moving steps only: on 48 spans (coarse steps, four droppers spread along) no wider than the
    time the block holds a point, (behind + ahead) / v plus a move of the block at each end,
    whatever the line's length (the dense rows were the whole passage). Each whole row read back
    has the passage's steps and the member's FEM extremes (found from the record, not from these
    arrays); results stored with the dense rows read as they did."""
    n = 48
    ids = ("2-5", f"{n // 2}-1", f"{n // 2}-5", f"{n - 1}-9")
    a = dataclasses.replace(_assessment(n, True), dropper_ids=ids)
    m = run_member(a, 0, 0, keep_histories=True)
    h = m.histories
    assert h is not None and not set(WINDOWED) & set(h)
    behind, ahead = window_lengths_m(a.line, m.speed_m_s)
    held = (behind + ahead) / m.speed_m_s / COARSE.time_step_s + 2 * 512
    for name in WINDOWED:
        assert h[f"{name}_window"].shape[1] <= held < 0.6 * h["time_s"].size, name
    assert h["support_uplift_m_window"].shape[0] == n + 1 and h["fem_force_n_window"].shape[0] == len(ids)
    for j in range(len(ids)):
        row = passage_row(h, "fem_force_n", j)
        assert row.shape == h["time_s"].shape and row.dtype == np.float32
        assert row.max() == np.float32(m.fem_max_force_n[j]) and row.min() == np.float32(m.fem_min_force_n[j])
        np.testing.assert_array_equal(
            passage_row({"fem_force_n": row[None, :].repeat(j + 1, 0)}, "fem_force_n", j), row
        )
    uplift = passage_row(h, "support_uplift_m", n // 2)
    assert uplift.shape == h["time_s"].shape and uplift[0] == 0.0 < uplift.max()  # static, then lifted


def test_the_window_is_refused_on_a_wire_too_stiff_in_bending_for_its_edges() -> None:
    """The window's edges are string dashpots: a contact wire of EI 1e5 N m^2 (bending length
    sqrt(EI / T) 2.2 m) made the window's contact force differ from the full line's by 22 N at a
    step (2e-8 N with the catalogue wire's 195 N m^2): refused wherever a window is asked for,
    naming the field; a wire within the limit (EI 1e4, 0.71 m: 0.02 N) is taken."""
    stiff = dataclasses.replace(EN50318_LINE, n_spans=4, contact=Wire(20_000.0, 1.35, 1e5))
    train = Train.single(300 / 3.6, EN50318_PANTOGRAPH)
    reason = r"the stepping window's edges absorb string waves only; the contact wire's bending length"
    with pytest.raises(ValueError, match=r"^line: " + reason):
        window_lengths_m(stiff, train.speed_m_s)
    with pytest.raises(ValueError, match=r"^window_behind_m: " + reason):
        simulate(stiff, train, SimulationSettings(window_behind_m=300.0, window_ahead_m=300.0))
    with pytest.raises(ValueError, match=r"^stepping_window: " + reason):
        dataclasses.replace(_assessment(4, True), line=stiff)
    with pytest.raises(ValueError, match=r"^window_ahead_m: " + reason):  # the field the caller set
        simulate(stiff, train, SimulationSettings(window_ahead_m=300.0))
    with pytest.raises(ValueError, match=r"^settings\.window_behind_m: " + reason):  # at once, not in the run
        dataclasses.replace(_assessment(4, False), line=stiff, settings=SimulationSettings(window_behind_m=300.0))
    dataclasses.replace(_assessment(4, False), line=stiff)  # the whole line: taken
    window_lengths_m(dataclasses.replace(stiff, contact=Wire(20_000.0, 1.35, 1e4)), train.speed_m_s)
    body = {
        "line": {
            "preset": "en50318-2002",
            "contact": {"tension_n": 20000, "mass_per_length_kg_m": 1.35, "bending_stiffness_nm2": 1e5},
        },
        "train": {"speed_kmh": 300},
        "options": {"stepping_window": True},
    }
    with pytest.raises(SpecError) as err:
        simulation_from_request(SimulationRequest.model_validate(body))
    assert err.value.loc == ("options", "stepping_window") and "bending length" in err.value.msg
