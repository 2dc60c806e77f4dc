"""The wire catalogue (models.wires): m' from the section and density, the standards' figures, provenance."""

from __future__ import annotations

import math

import pytest

from models.line import Wire
from models.presets import EN50318_LINE
from models.wires import RHO_CU_KG_M3, WIRE_TYPES, stranded_area_m2, stranding_mass_factor, wire_type

CONTACT = ("AC-80", "AC-100", "AC-107", "AC-120", "AC-150")
MESSENGERS = ("BzII-50", "BzII-70", "BzII-95", "BzII-120", "Cu-50", "Cu-70", "Cu-120")
STATUSES = {"sourced", "reconstructed", "customary", "illustrative"}


def test_the_catalogue_holds_the_en50149_sections_and_the_messengers() -> None:
    assert tuple(WIRE_TYPES) == CONTACT + MESSENGERS
    for name in CONTACT:
        assert WIRE_TYPES[name].area_m2 == pytest.approx(int(name[3:]) * 1e-6, rel=1e-12)
        assert WIRE_TYPES[name].materials == ("Cu", "CuAg", "CuSn", "CuMg")


@pytest.mark.parametrize("name", CONTACT)
def test_a_contact_wires_mass_is_its_section_times_the_density(name: str) -> None:
    w = WIRE_TYPES[name]
    assert RHO_CU_KG_M3 == 8.89e3 and w.stranding_factor == 1.0
    assert w.mass_per_length_kg_m == pytest.approx(w.area_m2 * 8.89e3, rel=1e-9)
    assert w.mass_band_kg_m is not None
    lo, hi = w.mass_band_kg_m  # EN 50149's tolerance band holds A rho
    assert lo < w.mass_per_length_kg_m < hi
    assert abs(w.mass_per_length_kg_m - (lo + hi) / 2) / w.mass_per_length_kg_m < 0.002


@pytest.mark.parametrize("name", MESSENGERS)
def test_a_messengers_mass_is_its_metallic_area_times_density_and_stranding(name: str) -> None:
    w = WIRE_TYPES[name]
    n = 7 if name == "Cu-50" else 19
    assert w.stranding_factor == stranding_mass_factor(n)
    assert w.mass_per_length_kg_m == pytest.approx(w.area_m2 * 8.89e3 * w.stranding_factor, rel=1e-9)
    d_mm = float(w.construction.split(" x ")[1].split(" ")[0])
    assert w.area_m2 == pytest.approx(stranded_area_m2(n, d_mm * 1e-3), rel=1e-12)


def test_the_stranding_factors_reproduce_en50182_and_the_public_figures() -> None:
    assert stranding_mass_factor(7) == pytest.approx(1.0109, abs=1e-4)
    assert stranding_mass_factor(19) == pytest.approx(1.0167, abs=1e-4)
    # the Norwegian module's weights (m' x 10 m/s^2): within 0.3 %
    for name, published in (("BzII-50", 0.437), ("BzII-70", 0.596), ("Cu-50", 0.446)):
        assert WIRE_TYPES[name].mass_per_length_kg_m == pytest.approx(published, rel=3e-3)
    assert WIRE_TYPES["BzII-50"].area_m2 * 1e6 == pytest.approx(48.35, abs=0.01)
    assert WIRE_TYPES["BzII-70"].area_m2 * 1e6 == pytest.approx(65.81, abs=0.01)
    assert WIRE_TYPES["Cu-50"].area_m2 * 1e6 == pytest.approx(49.48, abs=0.01)
    # the EN 50318:2002 reference messenger (1.07 kg/m, EI 131.7 N m^2) is about a Bz II 120
    bz120 = WIRE_TYPES["BzII-120"]
    assert bz120.mass_per_length_kg_m == pytest.approx(EN50318_LINE.messenger.mass_per_length_kg_m, rel=0.015)
    assert bz120.bending_stiffness_nm2 == pytest.approx(EN50318_LINE.messenger.bending_stiffness_nm2, rel=0.01)


@pytest.mark.parametrize("name", CONTACT + MESSENGERS)
def test_each_preset_makes_a_valid_wire_at_the_tension_given_with_its_provenance(name: str) -> None:
    w = WIRE_TYPES[name]
    wire = w.wire(15_000.0)
    assert wire == Wire(15_000.0, w.mass_per_length_kg_m, w.bending_stiffness_nm2)
    assert w.bending_stiffness_nm2 == pytest.approx(120e9 * w.area_m2**2 / (4 * math.pi), rel=1e-12)
    assert w.wire(9_000.0, mass_per_length_kg_m=1.2).mass_per_length_kg_m == 1.2
    assert w.wire(9_000.0, bending_stiffness_nm2=0.0).bending_stiffness_nm2 == 0.0
    prov = w.provenance_of
    assert set(prov) == {
        "area_m2",
        "mass_per_length_kg_m",
        "bending_stiffness_nm2",
        "min_breaking_load_n",
        "working_tensions_n",
    }
    assert all(p.status in STATUSES and p.note for p in prov.values())
    assert prov["bending_stiffness_nm2"].status == "illustrative"  # an estimate, said so
    for what, tension in w.working_tensions_n:  # documented, well below the breaking load
        assert what and 1_000.0 < tension < 40_000.0
    with pytest.raises(ValueError, match=r"^tension_n: "):
        w.wire(0.0)


@pytest.mark.parametrize("name", CONTACT)
def test_a_contact_wire_is_refused_a_tension_that_would_break_it(name: str) -> None:
    # at the strongest alloy's 520 MPa (CuMg) it breaks, whatever its material; just below it
    # (above Cu's and CuAg's breaking loads, which a CuMg wire exceeds) it is taken
    w = WIRE_TYPES[name]
    with pytest.raises(ValueError, match=r"^tension_n: .*\(520 MPa, CuMg\)"):
        w.wire(1.001 * 520e6 * w.area_m2)
    assert w.wire(0.99 * 520e6 * w.area_m2).tension_n > max(v for _, v in w.min_breaking_load_n)


def test_an_unknown_type_names_the_known_ones() -> None:
    with pytest.raises(ValueError, match=r"^type: unknown wire type 'AC-999'; known: AC-80, "):
        wire_type("AC-999")
    assert wire_type("AC-120") is WIRE_TYPES["AC-120"]
