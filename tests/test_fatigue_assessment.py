"""Load to stress, safety factors, traffic and life, presets, additivity, serialisation."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from pydantic import TypeAdapter

from fatigue import (
    PRESET_CURVES,
    Cycles,
    FatigueAssessment,
    MeanStressCorrection,
    RainflowCounter,
    Section,
    SNCurve,
    Traffic,
    assess_cycles,
    assess_history,
    count_cycles,
    miner_damage,
    preset_curve,
)
from models.dropper_wire import PAPER_EI_NM2

STRESS_CURVE = SNCurve("t-mpa", 100.0, 1e6, 5.0, miner="elementary", amplitude_unit="MPa")
LOAD_CURVE = SNCurve("t-n", 100.0, 1e6, 5.0, miner="elementary", amplitude_unit="N")


# --- load to stress -----------------------------------------------------------------------------


def test_section_conversion_by_hand() -> None:
    s = Section(area_m2=1e-5, stress_concentration=1.5, bending_pa_per_nm=2e8)
    assert s.axial_stress_mpa(100.0) == pytest.approx(15.0, rel=1e-14)  # 1.5 * 100 / 1e-5 / 1e6
    assert s.bending_stress_mpa(0.05) == pytest.approx(15.0, rel=1e-14)  # 1.5 * 2e8 * 0.05 / 1e6
    fib = s.fibre_stresses_mpa([100.0, 0.0], [0.05, -0.05])
    np.testing.assert_allclose(fib["axial+bending"], [30.0, -15.0], rtol=1e-14)
    np.testing.assert_allclose(fib["axial-bending"], [0.0, 15.0], atol=1e-12)
    assert list(s.fibre_stresses_mpa([100.0])) == ["axial"]


def test_solid_round_by_hand() -> None:
    s = Section.solid_round(4e-3)
    assert s.area_m2 == pytest.approx(1.2566370614e-5, rel=1e-9)  # pi (4 mm)^2 / 4
    assert s.bending_pa_per_nm == pytest.approx(1.5915494309e8, rel=1e-9)  # 32 / (pi (4 mm)^3)
    assert s.stress_concentration == 1.0


def test_stranded_wire_defaults_by_hand() -> None:
    s = Section.stranded_wire()
    assert s.area_m2 == 9.6e-6
    # EI_eff = k_T l0 = 0.01112 N m/deg * 180 / pi * 0.0357 m = 0.0227455 N m^2 (the chain's);
    # E_w d_w / (2 EI_eff) = 110e9 * 0.5e-3 / (2 * 0.0227455)
    assert s.bending_pa_per_nm == pytest.approx(1.20903e9, rel=1e-5)
    # 80 N static -> 8.333 MPa; 0.01 N m -> 12.09 MPa in a strand wire
    assert s.axial_stress_mpa(80.0) == pytest.approx(8.3333333333, rel=1e-9)
    assert s.bending_stress_mpa(0.01) == pytest.approx(12.0903, rel=1e-5)
    assert Section.stranded_wire().bending_pa_per_nm * PAPER_EI_NM2 == pytest.approx(110e9 * 0.5e-3 / 2, rel=1e-15)
    k = Section.stranded_wire(wire_diameter_m=0.4e-3, wire_modulus_pa=120e9, stress_concentration=2)
    assert k.bending_pa_per_nm == pytest.approx(120e9 * 0.4e-3 / (2 * 0.0227455), rel=1e-5)
    assert k.stress_concentration == 2.0


def test_critical_fibre_is_the_more_damaged_one() -> None:
    t = np.arange(0, 20 * 64 + 1) / 64
    force = 100.0 + 50.0 * np.cos(2 * np.pi * t)
    moment = 0.01 * np.cos(2 * np.pi * t)
    s = Section(area_m2=1e-6, bending_pa_per_nm=1e9)  # 1 N -> 1 MPa, 0.01 N m -> 10 MPa
    plus = assess_history(force, moment, curve=STRESS_CURVE, section=s)
    assert plus.critical_fibre == "axial+bending"
    assert set(plus.damage_by_fibre) == {"axial+bending", "axial-bending"}
    # + fibre: amplitude 60 MPa; - fibre: 40 MPa (elementary, 20 cycles)
    assert plus.damage_per_passage == pytest.approx(20 * 0.6**5 / 1e6, rel=1e-9)
    assert plus.damage_by_fibre["axial-bending"] == pytest.approx(20 * 0.4**5 / 1e6, rel=1e-9)
    assert plus.cycles.ranges.max() == pytest.approx(120.0, rel=1e-12)
    minus = assess_history(force, -moment, curve=STRESS_CURVE, section=s)
    assert minus.critical_fibre == "axial-bending"
    assert minus.damage_per_passage == pytest.approx(plus.damage_per_passage, rel=1e-12)
    axial = assess_history(force, curve=STRESS_CURVE, section=s)
    assert axial.critical_fibre == "axial"
    assert axial.damage_per_passage == pytest.approx(20 * 0.5**5 / 1e6, rel=1e-9)


# --- safety factors, traffic, life ---------------------------------------------------------------


def test_safety_factor_on_load_scales_the_history() -> None:
    x = np.cumsum(np.random.default_rng(2).standard_normal(2000)) * 30.0 + 100.0
    base = assess_history(x, curve=LOAD_CURVE)
    scaled = assess_history(x, curve=LOAD_CURVE, safety_factor_load=1.2)
    # elementary Basquin without mean-stress correction: D ~ S^k
    assert scaled.damage_per_passage == pytest.approx(base.damage_per_passage * 1.2**5, rel=1e-12)
    # it is the same as scaling the history itself, with a mean-stress correction too
    ms = MeanStressCorrection("goodman", ultimate=5000.0)
    a = assess_history(x, curve=LOAD_CURVE, mean_stress=ms, safety_factor_load=1.3)
    b = assess_history(1.3 * x, curve=LOAD_CURVE, mean_stress=ms)
    assert a.damage_per_passage == pytest.approx(b.damage_per_passage, rel=1e-12)
    np.testing.assert_array_equal(a.cycles.ranges, base.cycles.ranges)  # reported as counted


def test_safety_factor_on_life_divides_the_life() -> None:
    x = [0.0, 300.0, -100.0, 250.0, 0.0]
    base = assess_history(x, curve=LOAD_CURVE)
    life2 = assess_history(x, curve=LOAD_CURVE, safety_factor_life=2.0)
    assert life2.damage_per_passage == base.damage_per_passage
    assert life2.passages_to_failure == pytest.approx(base.passages_to_failure / 2.0, rel=1e-15)
    assert life2.safety_factor_life == 2.0


def test_traffic_to_years_by_hand() -> None:
    traffic = Traffic(trains_per_day=120, pantographs_per_train=2, days_per_year=360)
    assert traffic.passages_per_year == 86_400.0  # 120 * 2 * 360
    # one closed cycle of amplitude 100 N per passage on N = 1e6 (S/100)^-5: D = 1e-6
    res = assess_cycles([200.0], [0.0], [1.0], curve=LOAD_CURVE, traffic=traffic)
    assert res.damage_per_passage == pytest.approx(1e-6, rel=1e-15)
    assert res.passages_to_failure == pytest.approx(1e6, rel=1e-15)
    assert res.years_to_failure == pytest.approx(1e6 / 86_400.0, rel=1e-15)  # 11.574 years
    with_sf = assess_cycles([200.0], None, [1.0], curve=LOAD_CURVE, traffic=traffic, safety_factor_life=10.0)
    assert with_sf.years_to_failure == pytest.approx(1e5 / 86_400.0, rel=1e-15)
    assert assess_cycles([200.0], [0.0], [1.0], curve=LOAD_CURVE).years_to_failure is None
    assert Traffic(50).passages_per_year == 50 * 365


def test_no_damage_gives_infinite_life() -> None:
    orig = LOAD_CURVE.with_miner("original")
    res = assess_cycles([100.0], [0.0], [3.0], curve=orig, traffic=Traffic(100))
    assert res.damage_per_passage == 0.0
    assert math.isinf(res.passages_to_failure) and math.isinf(res.years_to_failure or 0.0)
    assert res.infinite_life
    assert not assess_cycles([300.0], [0.0], [1.0], curve=orig).infinite_life
    assert any("below the knee" in n for n in res.notes)


# --- additivity ---------------------------------------------------------------------------------


def test_damage_is_additive_over_blocks() -> None:
    rng = np.random.default_rng(4)
    blocks = [count_cycles(np.cumsum(rng.standard_normal(300)) * 40, "repeat") for _ in range(4)]
    total = miner_damage(Cycles.concatenate(blocks), LOAD_CURVE)
    assert total == pytest.approx(sum(miner_damage(b, LOAD_CURVE) for b in blocks), rel=1e-12)


def test_damage_does_not_depend_on_chunking() -> None:
    rng = np.random.default_rng(10)
    x = 100.0 + np.cumsum(rng.standard_normal(20_000)) * 5.0
    for residue in ("half", "repeat"):
        whole = miner_damage(count_cycles(x, residue), LOAD_CURVE)
        for _ in range(5):
            counter = RainflowCounter()
            cuts = np.sort(rng.integers(0, x.size, int(rng.integers(1, 50))))
            for part in np.split(x, cuts):
                counter.feed(part)
            streamed = miner_damage(counter.cycles(residue), LOAD_CURVE)
            assert streamed == pytest.approx(whole, rel=1e-12)


def test_assess_cycles_equals_assess_history() -> None:
    x = 80.0 + np.cumsum(np.random.default_rng(12).standard_normal(1000)) * 10.0
    ms = MeanStressCorrection("swt")
    h = assess_history(x, curve=LOAD_CURVE, mean_stress=ms, residue="half")
    c = count_cycles(x, "half")
    g = assess_cycles(c.ranges, c.means, c.counts, curve=LOAD_CURVE, mean_stress=ms)
    assert g.damage_per_passage == pytest.approx(h.damage_per_passage, rel=1e-14)
    assert (g.critical_fibre, g.residue, h.residue) == ("given", "user", "half")


# --- presets and what a result says -------------------------------------------------------------


def test_presets_are_labelled_illustrative() -> None:
    units = set()
    for name, curve in PRESET_CURVES.items():
        assert name == curve.name and name.startswith("illustrative-")
        assert curve.illustrative
        assert "NOT MEASURED" in curve.provenance and "2e6" in curve.provenance
        assert curve.knee_cycles == 2e6 and curve.k1 == 5.0
        units.add(curve.amplitude_unit)
    assert units == {"MPa", "N"}


def test_result_names_curve_miner_and_mean_stress() -> None:
    x = 80.0 + 60.0 * np.cos(np.linspace(0, 40 * np.pi, 4001))
    res = assess_history(
        x,
        0.004 * np.cos(np.linspace(0, 40 * np.pi, 4001)),
        curve="illustrative-dropper-wire-stress-k5",
        section=Section.stranded_wire(),
        mean_stress="swt",
        traffic=Traffic(trains_per_day=100),
    )
    assert res.curve_name == "illustrative-dropper-wire-stress-k5" and res.illustrative
    assert res.miner == "haibach" and res.mean_stress.method == "swt"
    assert res.amplitude_unit == "MPa" and res.residue == "repeat"
    assert any("ILLUSTRATIVE" in n for n in res.notes)
    own = assess_history(x, curve=LOAD_CURVE)
    assert not own.illustrative and not any("ILLUSTRATIVE" in n for n in own.notes)
    assert preset_curve("illustrative-dropper-load-k5").amplitude_unit == "N"


def test_results_serialise_with_pydantic() -> None:
    x = 80.0 + 60.0 * np.cos(np.linspace(0, 10 * np.pi, 501))
    res = assess_history(x, curve="illustrative-dropper-load-k5", traffic=Traffic(80, 2))
    adapter = TypeAdapter(FatigueAssessment)
    data = adapter.dump_python(res, mode="json")
    assert data["curve_name"] == "illustrative-dropper-load-k5" and data["illustrative"] is True
    assert isinstance(data["cycles"]["ranges"], list) and data["traffic"]["pantographs_per_train"] == 2
    back = adapter.validate_json(adapter.dump_json(res))
    assert back.damage_per_passage == res.damage_per_passage
    np.testing.assert_array_equal(back.cycles.ranges, res.cycles.ranges)
    # an infinite life (JSON null) reads back as inf; years stay None only without traffic
    for traffic, years in ((Traffic(80, 2), math.inf), (None, None)):
        none = assess_history(np.full(10, 5.0), curve="illustrative-dropper-load-k5", traffic=traffic)
        again = adapter.validate_json(adapter.dump_json(none))
        assert again.infinite_life and again.passages_to_failure == math.inf and again.years_to_failure == years
    # parameter objects validate through pydantic (ValidationError is a ValueError)
    curve = TypeAdapter(SNCurve).validate_python(
        {"name": "x", "knee_amplitude": 60, "knee_cycles": 2e6, "k1": 5, "miner": "original"}
    )
    assert curve.slope_below_knee == math.inf
    with pytest.raises(ValueError, match="k1"):
        TypeAdapter(SNCurve).validate_python({"name": "x", "knee_amplitude": 60, "knee_cycles": 2e6, "k1": 0.5})


def test_library_does_not_import_service_layers() -> None:
    code = (
        "import sys, fatigue; bad = [m for m in sys.modules if m.split('.')[0] in "
        "('fastapi', 'starlette', 'service', 'models')]; print(bad); sys.exit(1 if bad else 0)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stdout + out.stderr
