"""EN 50318:2002 validation of the catenary model, and its convergence."""

from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

import numpy as np
import pytest

from models.dynamics import SimulationSettings
from models.en50318 import (
    REFERENCE_RANGES,
    STATISTICS,
    ContactStatistics,
    check_ranges,
    evaluate,
    format_table,
    ideal_lowpass,
    reference_section_m,
    run_reference,
)

CONVERGED = SimulationSettings(time_step_s=0.75e-3, element_length_m=0.5)
"""The settings the benchmark uses; halving either changes every statistic by < 2 %."""


@pytest.mark.parametrize(
    ("signal", "dt_s", "field"),
    [
        (np.ones(10), 0.0, "dt_s"),  # was ZeroDivisionError
        (np.ones(10), "x", "dt_s"),
        (np.ones(10), float("nan"), "dt_s"),  # was an unfiltered answer
        (np.ones((2, 3)), 1e-3, "signal"),  # was IndexError
        (np.array([]), 1e-3, "signal"),
        (np.array([1.0, np.nan]), 1e-3, "signal"),  # was NaN out
    ],
)
def test_a_filter_is_refused_what_is_no_signal_or_step(signal: Any, dt_s: Any, field: str) -> None:
    from models.en50318 import ContactForceFilter

    with pytest.raises(ValueError, match=rf"^{field}: "):
        ContactForceFilter().apply(signal, dt_s)


def contact_record(time_s: Any, position_m: Any, force_n: Any, uplift_m: Any, speed_m_s: float) -> Any:
    """A one-pantograph record of the EN 50318 line's 11 supports and no droppers."""
    from models.dynamics import CatenaryResult

    empty = np.zeros((0, time_s.size))
    return CatenaryResult(
        time_s=time_s,
        pantograph_position_m=position_m[None],
        contact_force_n=force_n[None],
        dropper_x_m=np.zeros(0),
        dropper_span=np.zeros(0, np.int64),
        dropper_length_m=np.zeros(0),
        dropper_static_force_n=np.zeros(0),
        mw_height_m=empty,
        mw_velocity_m_s=empty,
        cw_height_m=empty,
        cw_velocity_m_s=empty,
        dropper_force_n=empty,
        support_x_m=np.arange(11) * 60.0,
        support_uplift_m=uplift_m,
        speed_m_s=speed_m_s,
        time_step_s=float(time_s[1] - time_s[0]),
        static_presag_error_m=0.0,
    )


def test_a_sections_end_samples_count_whatever_the_positions_round_off() -> None:
    """At 300 km/h and 1 ms, v t put the sample at 240 m at 239.99999999999997 and the section
    [240, 360] m left it out: 1440 samples of the 1441 it holds. A force standing out only there
    (no filter) must show in the section's maximum, and both ends must count."""

    from models.en50318 import ContactForceFilter

    dt, v = 1e-3, 300 / 3.6
    t = np.arange(7201) * dt
    pos = v * t
    first = int(np.argmin(np.abs(pos - 240.0)))
    assert pos[first] < 240.0  # the round-off the section has to take
    force = np.full(t.size, 100.0)
    force[first] = 300.0
    res = contact_record(t, pos, force, np.zeros((11, t.size)), v)
    stats = evaluate(res, (240.0, 360.0), force_filter=ContactForceFilter("none"))
    assert stats.max_n == 300.0
    assert stats.mean_n == pytest.approx(100.0 + 200.0 / 1441, rel=1e-12)  # 1441 samples, both ends


@pytest.mark.slow
@pytest.mark.parametrize("speed_kmh", [250, 300])
@pytest.mark.parametrize("settings", [SimulationSettings(), CONVERGED], ids=["default", "converged"])
def test_reference_model_lies_inside_every_en50318_range(speed_kmh: int, settings: SimulationSettings) -> None:
    """One parameter set (the preset) for both speeds; all eight statistics inside the ranges."""
    _, stats = run_reference(speed_kmh, settings)
    ok = check_ranges(stats, speed_kmh)
    assert all(ok.values()), {k: (round(v, 2), REFERENCE_RANGES[speed_kmh][k]) for k, v in stats.as_dict().items()}


def _relative_changes(a: dict[str, float], b: dict[str, float]) -> dict[str, float]:
    out = {}
    for k in STATISTICS:
        if k == "contact_loss_pct":
            out[k] = abs(a[k] - b[k])  # 0 % in both: compared absolutely
        else:
            out[k] = abs(a[k] - b[k]) / abs(a[k])
    return out


@pytest.mark.slow
@pytest.mark.parametrize("speed_kmh", [250, 300])
def test_halving_the_step_and_the_elements_changes_every_statistic_by_less_than_2_percent(
    speed_kmh: int,
) -> None:
    base = run_reference(speed_kmh, CONVERGED)[1].as_dict()
    half_dt = run_reference(speed_kmh, SimulationSettings(time_step_s=CONVERGED.time_step_s / 2))[1].as_dict()
    half_h = run_reference(
        speed_kmh,
        SimulationSettings(time_step_s=CONVERGED.time_step_s, element_length_m=CONVERGED.element_length_m / 2),
    )[1].as_dict()
    for name, other in (("time step", half_dt), ("element length", half_h)):
        changes = _relative_changes(base, other)
        assert max(changes.values()) < 0.02, (
            name,
            {k: round(100 * v, 2) for k, v in changes.items()},
        )


def test_ideal_lowpass_keeps_what_is_below_the_cutoff_and_removes_what_is_above() -> None:
    dt = 1e-3
    t = np.arange(8000) * dt
    low = 3.0 * np.sin(2 * np.pi * 5.0 * t)
    high = 2.0 * np.sin(2 * np.pi * 45.0 * t)
    out = ideal_lowpass(low + high, dt, 20.0)
    np.testing.assert_allclose(out, low, atol=1e-9)


def test_evaluation_on_a_synthetic_record_gives_the_textbook_statistics() -> None:
    """Mean 115, sinus amplitude 30 below the cut-off: sigma = 30 / sqrt(2), extremes 85 / 145."""

    dt = 1e-3
    t = np.arange(10_000) * dt
    pos = 60.0 * t  # 60 m/s: 10 s spans 0..600 m; 2 Hz sine -> integer periods over spans 5-6
    force = 115.0 + 30.0 * np.sin(2 * np.pi * 2.0 * t)
    uplift = np.zeros((11, t.size))
    uplift[5, 5000] = 0.052
    res = contact_record(t, pos, force, uplift, 60.0)
    stats = evaluate(res, reference_section_m())
    assert stats.mean_n == pytest.approx(115.0, abs=0.05)
    assert stats.std_n == pytest.approx(30.0 / np.sqrt(2), rel=2e-3)
    assert stats.max_n == pytest.approx(145.0, abs=0.05)
    assert stats.min_n == pytest.approx(85.0, abs=0.05)
    assert stats.uplift_max_mm == pytest.approx(52.0)
    assert stats.contact_loss_pct == 0.0
    # a pantograph the record does not have, or a section that is not (start, end), names the field
    for bad in (-1, 1, True):  # -1 was the trailing pantograph's statistics, 1 an IndexError
        with pytest.raises(ValueError, match=r"^pantograph: must be a pantograph index in 0\.\.0"):
            evaluate(res, reference_section_m(), pantograph=bad)
    with pytest.raises(ValueError, match=r"^section_m: must be \(start, end\)"):
        evaluate(res, (60.0, 120.0, 180.0))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^speed_kmh: must be > 0 km/h, got -5"):  # was speed_m_s ... -1.39
        run_reference(-5)


@pytest.mark.slow
def test_command_prints_one_json_object_with_the_promised_keys() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "models.en50318", "--speed", "300", "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    rep = json.loads(out.stdout)
    assert rep["speed_kmh"] == 300
    assert set(rep["statistics"]) == set(STATISTICS) == set(rep["ranges"])
    assert rep["pass"] is True
    assert rep["wall_s"] > 0
    assert rep["ranges"]["std_n"] == [32.0, 40.0]


@pytest.mark.slow
def test_command_prints_a_readable_table() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "models.en50318", "--speed", "250"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "standard deviation" in out.stdout and "PASS" in out.stdout


# EN 50318:2002, Table of reference ranges (the seed paper's Table 1), transcribed here from the
# standard's figures, not from models.en50318: rows 250 / 300 km/h
STANDARD_TABLE = """
mean_n           110 120 | 110 120
std_n             26  31 |  32  40
stat_max_n       190 210 | 210 230
stat_min_n        20  40 |  -5  20
max_n            175 210 | 190 225
min_n             50  75 |  30  55
uplift_max_mm     48  55 |  55  65
contact_loss_pct   0   0 |   0   0
"""


def test_the_reference_ranges_are_the_standards() -> None:
    for line in STANDARD_TABLE.strip().splitlines():
        name, rest = line.split(maxsplit=1)
        low250, high250, _, low300, high300 = rest.split()
        assert REFERENCE_RANGES[250][name] == (float(low250), float(high250)), name
        assert REFERENCE_RANGES[300][name] == (float(low300), float(high300)), name
    assert set(REFERENCE_RANGES[250]) == set(REFERENCE_RANGES[300]) == set(STATISTICS)


@pytest.mark.parametrize("speed", [250, 300])
def test_check_ranges_fails_just_outside_each_bound_and_passes_just_inside(speed: int) -> None:
    """The check the validation rests on can fail: each statistic alone a little outside its
    range (by 0.01, or by 1e-9: the check does not round) fails it, and only it."""
    ranges = REFERENCE_RANGES[speed]
    middle = {k: 0.5 * (lo + hi) for k, (lo, hi) in ranges.items()}
    assert all(check_ranges(ContactStatistics(**middle), speed).values())
    for k, (lo, hi) in ranges.items():
        for value, inside in ((lo, True), (hi, True), (lo - 0.01, False), (hi + 0.01, False), (hi + 1e-9, False)):
            got = check_ranges(ContactStatistics(**{**middle, k: value}), speed)
            assert got[k] is inside, (k, value)
            assert all(v for name, v in got.items() if name != k)


def test_the_table_flags_each_statistic_as_the_check_does() -> None:
    """A row's ok flag is the check's verdict on that statistic, not a rounded re-check: sigma
    31.04 N at 250 km/h (range 26-31 N) is flagged NO in its row and fails the result line."""
    ranges = REFERENCE_RANGES[250]
    stats = {k: 0.5 * (lo + hi) for k, (lo, hi) in ranges.items()} | {"std_n": 31.04}
    within = check_ranges(ContactStatistics(**stats), 250)
    rep = {
        "speed_kmh": 250,
        "statistics": stats,
        "ranges": ranges,
        "within": within,
        "pass": all(within.values()),
        "wall_s": 0.1,
    }
    rows = {line[:38].strip(): line.split()[-1] for line in format_table(rep).splitlines()[2:-1]}
    assert rows["standard deviation [N]"] == "NO" and list(rows.values()).count("NO") == 1
    assert format_table(rep).splitlines()[-1].startswith("result: FAIL")


@pytest.mark.parametrize(
    ("module", "argv", "said"),
    [
        ("models.en50318", ["--time-step", "1e-6"], "--time-step: 7200000 steps"),  # was 10 GiB asked for
        ("models.en50318", ["--element-length", "100"], "element_length_m: 100.0 m is longer than a span"),
        ("models.dropper_line", ["--speed", "1", "--out", "x.png"], "--speed 1: below 20 km/h"),  # ran to 2.9 GB
        ("models.dropper_line", ["--dropper", "95", "--out", "x.png"], "--dropper: 0..89"),  # after the passage
        ("models.dropper_line", ["--out", "/nonexistent/x.png"], "must be a .png file in an existing directory"),
        ("models.dropper_line", ["--out", "x.txt"], "must be a .png file"),  # after the passage, a traceback
    ],
)
def test_a_commands_bad_argument_is_a_usage_error_before_any_run(
    module: str, argv: list[str], said: str, capsys: pytest.CaptureFixture[str], tmp_path: Any, monkeypatch: Any
) -> None:
    import importlib

    monkeypatch.chdir(tmp_path)
    main = importlib.import_module(module).main
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2 and said in capsys.readouterr().err
