"""Catalogue of catenary wire types: mass per length and bending stiffness, with provenance.

A wire type gives what belongs to the wire: its section, its mass per length m' and its bending
stiffness EI. The tension is not a property of the wire: :meth:`WireType.wire` takes it from the
user (working tensions in use are documented, never imposed).

Contact wires (EN 50149, grooved, solid): m' = A rho with the nominal section A and
rho = 8.89e3 kg/m^3 for copper and its low alloys (Cu, CuAg, CuSn, CuMg: at most about 1 % of
alloying element; EN 50149's mass tolerance band is the same for every material of a section).
Stranded messengers (Bz II, Cu): m' = A rho k, with A the metallic area of the construction
(n wires of diameter d: n pi d^2 / 4) and k the mass increase of concentric-lay stranding (the
wires are longer than the conductor), taken from EN 50182's mass per length of the aluminium
conductors of the same construction. Bending stiffness: an estimate EI = E A^2 / (4 pi) (a solid
round of the same area) with E = 120 GPa, marked illustrative; see :data:`EI_NOTE`.

Sources (public reproductions of the standards' tables; the standards themselves were not read):

* EN 50149:2012 sections and mass tolerance bands and minimum breaking loads: a manufacturer's
  reproduction of the standard's table (tddlcable.com, "Contact Wire (Cu-Ag/Cu-Sn/Cu-Mg Alloy)
  for Electrified Railway");
* EN 50182:2001 masses of AL1 conductors (7 x 3.00 mm: 135.2 kg/km; 19 x 2.80 mm: 321.5 kg/km,
  density 2703 kg/m^3): the Austrian table "Characteristics of aluminium conductors used in
  Austria - Type AL1, technical data according to EN50182/2001" (Issue 2, September 2015);
* constructions and areas of Bz II 50/19, Bz II 70/19 and Cu 50/7, and their weights and
  working tensions in Bane NOR's systems 20, 25 and 35: a public Norwegian overhead-line mast
  calculation module (its wire table, weights given as m' x 10 m/s^2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from .line import Wire, require, require_at_most, require_positive
from .presets import Provenance

RHO_CU_KG_M3 = 8.89e3
"""Density of copper and of the low copper alloys of contact and messenger wires [kg/m^3]
(EN 50149's mass bands are A times this value, within their tolerance)."""
E_CU_PA = 120.0e9
"""Young's modulus assumed for hard-drawn copper and its low alloys [Pa] (an assumption: the
values quoted for such wires lie between about 110 and 130 GPa)."""

RHO_AL1_KG_M3 = 2703.0
"""Density of EN 50182's AL1 aluminium [kg/m^3], to turn its tabulated masses into the
stranding factor."""
_EN50182_AL1_MASS: dict[int, tuple[float, float]] = {7: (3.00e-3, 0.1352), 19: (2.80e-3, 0.3215)}
"""EN 50182:2001 AL1 conductors: wires -> (wire diameter [m], mass per length [kg/m]) of
49-AL1 (7 x 3.00) and 117-AL1 (19 x 2.80)."""


def stranded_area_m2(n_wires: int, wire_diameter_m: float) -> float:
    """Metallic area of a conductor of ``n_wires`` round wires of one diameter, n pi d^2 / 4."""
    return n_wires * math.pi * wire_diameter_m**2 / 4.0


def stranding_mass_factor(n_wires: int) -> float:
    """Mass of a concentric-lay conductor over that of its straight wires, k = m' / (A rho), from
    EN 50182's AL1 masses of the same number of wires (1.0109 for 7 wires, 1.0167 for 19): the
    lay lengthens every wire but the core; the factor is geometric, the same for any metal."""
    require(n_wires in _EN50182_AL1_MASS, "n_wires", f"must be one of {sorted(_EN50182_AL1_MASS)}, got {n_wires}")
    d, mass = _EN50182_AL1_MASS[n_wires]
    return mass / (stranded_area_m2(n_wires, d) * RHO_AL1_KG_M3)


WireKind = Literal["contact", "messenger"]

EI_NOTE = (
    "estimate EI = E A^2 / (4 pi): a solid round of the wire's area, E = 120 GPa assumed; no public "
    "source of a measured EI was found. For the EN 50318:2002 reference model's messenger (1.07 kg/m, "
    "about Bz II 120) it gives 131 N m^2 against the 131.7 used; for its contact wire (1.35 kg/m, about "
    "AC-150) 215 against 195 N m^2 (the grooves); a strand's wires slipping on each other can bend "
    "far more easily (19 wires bending alone: 5 % of this)"
)


@dataclass(frozen=True)
class WireType:
    """A catalogue wire: section, density and stranding; m' and EI follow from them.

    ``min_breaking_load_n`` and ``working_tensions_n`` are documentation: (what, value) pairs.
    """

    name: str
    kind: WireKind
    designation: str
    standard: str
    materials: tuple[str, ...]
    construction: str
    area_m2: float
    density_kg_m3: float = RHO_CU_KG_M3
    stranding_factor: float = 1.0
    youngs_modulus_pa: float = E_CU_PA
    mass_band_kg_m: tuple[float, float] | None = None
    """The standard's tolerance band of the mass per length [kg/m] (contact wires)."""
    min_breaking_load_n: tuple[tuple[str, float], ...] = ()
    working_tensions_n: tuple[tuple[str, float], ...] = ()
    provenance: tuple[tuple[str, Provenance], ...] = ()

    def __post_init__(self) -> None:
        require(self.kind in ("contact", "messenger"), "kind", f"must be 'contact' or 'messenger', got {self.kind!r}")
        for attr in ("area_m2", "density_kg_m3", "youngs_modulus_pa"):
            require_positive(getattr(self, attr), attr)
        require_at_most(self.area_m2, 1e-3, "area_m2", "a catenary wire is below 1000 mm^2; check the units")
        k = self.stranding_factor
        require(1.0 <= k < 1.1, "stranding_factor", f"must be in [1, 1.1), got {k}")
        Wire(1.0, self.mass_per_length_kg_m, self.bending_stiffness_nm2)  # within the model's bounds

    @property
    def mass_per_length_kg_m(self) -> float:
        """m' = A rho k [kg/m] (k = 1 for a solid wire)."""
        return self.area_m2 * self.density_kg_m3 * self.stranding_factor

    @property
    def bending_stiffness_nm2(self) -> float:
        """EI = E A^2 / (4 pi) [N m^2], the solid round of the same area (an estimate, :data:`EI_NOTE`)."""
        return self.youngs_modulus_pa * self.area_m2**2 / (4.0 * math.pi)

    @property
    def provenance_of(self) -> dict[str, Provenance]:
        return dict(self.provenance)

    def wire(
        self,
        tension_n: float,
        mass_per_length_kg_m: float | None = None,
        bending_stiffness_nm2: float | None = None,
    ) -> Wire:
        """The model's :class:`Wire` at the tension given, the catalogue's m' and EI unless overridden."""
        mass = self.mass_per_length_kg_m if mass_per_length_kg_m is None else mass_per_length_kg_m
        ei = self.bending_stiffness_nm2 if bending_stiffness_nm2 is None else bending_stiffness_nm2
        wire = Wire(tension_n=tension_n, mass_per_length_kg_m=mass, bending_stiffness_nm2=ei)
        if self.kind == "contact":
            stress_pa = wire.tension_n / self.area_m2
            loads = ", ".join(f"{what} {value / 1e3:g} kN" for what, value in self.min_breaking_load_n)
            require(
                stress_pa < CONTACT_WIRE_MAX_STRENGTH_PA,
                "tension_n",
                f"{wire.tension_n:g} N stresses the {self.name}'s {self.area_m2 * 1e6:g} mm^2 to "
                f"{stress_pa / 1e6:.0f} MPa, at or above the tensile strength of the strongest contact-wire alloy "
                f"({CONTACT_WIRE_MAX_STRENGTH_PA / 1e6:g} MPa, CuMg): it would break under its static tension "
                f"(EN 50149's minimum breaking loads: {loads})",
            )
        return wire


# --- contact wires, EN 50149 ----------------------------------------------------------------

_EN50149_MASS_BAND_KG_KM = {80: (690, 733), 100: (862, 916), 107: (923, 980), 120: (1035, 1099), 150: (1293, 1374)}
CONTACT_WIRE_MAX_STRENGTH_PA = 520e6
"""The highest tensile strength of a contact-wire alloy [Pa] (CuMg0.2 / CuMg0.5: 420-520 MPa by
diameter; reference-data/fatigue.md): a catalogue contact wire is refused a tension that would
stress it to this, whatever its material (the catalogue's breaking loads are for Cu and CuAg only)."""

_EN50149_BREAKING_KN = {
    80: (27.5, 29.1),
    100: (34.5, 36.4),
    107: (36.3, 37.4),
    120: (38.4, 41.9),
    150: (45.1, 52.2),
}
"""Minimum breaking loads [kN]: normal-strength Cu; high-strength Cu and CuAg0.1."""
_EN50149_SOURCE = "EN 50149:2012 table as reproduced by a manufacturer (tddlcable.com)"
_WORKING = {
    100: (("Bane NOR system 20 (with Bz II 50/19), Ri 100 Cu", 10_000.0), ("Bane NOR system 35, Ri 100 Cu", 7_100.0)),
    120: (("Bane NOR system 25 (with Bz II 70/19), Ri 120 CuAg", 15_000.0),),
}


def _contact(section_mm2: int) -> WireType:
    lo, hi = _EN50149_MASS_BAND_KG_KM[section_mm2]
    cu, cu_ag = _EN50149_BREAKING_KN[section_mm2]
    name = f"AC-{section_mm2}"
    return WireType(
        name=name,
        kind="contact",
        designation=f"{name} grooved contact wire (EN 50149)",
        standard="EN 50149",
        materials=("Cu", "CuAg", "CuSn", "CuMg"),
        construction="solid, grooved",
        area_m2=section_mm2 * 1e-6,
        mass_band_kg_m=(lo / 1000.0, hi / 1000.0),
        min_breaking_load_n=(("Cu (normal strength)", cu * 1e3), ("Cu or CuAg0.1 (high strength)", cu_ag * 1e3)),
        working_tensions_n=_WORKING.get(section_mm2, ()),
        provenance=(
            ("area_m2", Provenance("sourced", f"nominal section {section_mm2} mm^2 ({_EN50149_SOURCE})")),
            (
                "mass_per_length_kg_m",
                Provenance(
                    "sourced",
                    f"A rho = {section_mm2} mm^2 x 8.89e3 kg/m^3 = {section_mm2 * 8.89:.1f} kg/km, inside EN 50149's "
                    f"band {lo}-{hi} kg/km for every material ({_EN50149_SOURCE})",
                ),
            ),
            ("bending_stiffness_nm2", Provenance("illustrative", EI_NOTE)),
            (
                "min_breaking_load_n",
                Provenance("sourced", f"{_EN50149_SOURCE}; CuSn and CuMg rows not read here"),
            ),
            (
                "working_tensions_n",
                Provenance(
                    "sourced",
                    "tensions in use, for orientation only (a public Norwegian mast-calculation module's wire table)",
                )
                if section_mm2 in _WORKING
                else Provenance("illustrative", "no working tension documented here: give the tension of your line"),
            ),
        ),
    )


# --- messengers (stranded) ------------------------------------------------------------------

_MODULE = "a public Norwegian mast-calculation module's wire table"


def _messenger(
    name: str,
    designation: str,
    material: str,
    n_wires: int,
    wire_diameter_mm: float,
    construction_source: Provenance,
    cross_check: str,
    working: tuple[tuple[str, float], ...] = (),
) -> WireType:
    area = stranded_area_m2(n_wires, wire_diameter_mm * 1e-3)
    k = stranding_mass_factor(n_wires)
    return WireType(
        name=name,
        kind="messenger",
        designation=designation,
        standard="DIN 48201 / EN 50182 constructions",
        materials=(material,),
        construction=f"{n_wires} x {wire_diameter_mm:.2f} mm, concentric lay",
        area_m2=area,
        stranding_factor=k,
        working_tensions_n=working,
        provenance=(
            ("area_m2", construction_source),
            (
                "mass_per_length_kg_m",
                Provenance(
                    "reconstructed",
                    f"A rho k = {area * 1e6:.2f} mm^2 x 8.89e3 kg/m^3 x {k:.4f} (stranding factor of EN 50182's "
                    f"{n_wires}-wire AL1 conductor); {cross_check}",
                ),
            ),
            ("bending_stiffness_nm2", Provenance("illustrative", EI_NOTE)),
            ("min_breaking_load_n", Provenance("illustrative", "not documented here")),
            (
                "working_tensions_n",
                Provenance("sourced", f"tensions in use, for orientation only ({_MODULE})")
                if working
                else Provenance("illustrative", "no working tension documented here: give the tension of your line"),
            ),
        ),
    )


def _assumed(n: int, d: float) -> Provenance:
    return Provenance(
        "reconstructed",
        f"{n} x {d:.2f} mm assumed: the construction EN 50182 gives this nominal size (its AL1 table)",
    )


def _module(n: int, d: float, area_mm2: float) -> Provenance:
    return Provenance("sourced", f"{n} x {d:.2f} mm, {area_mm2:g} mm^2 ({_MODULE})")


_MESSENGERS = (
    _messenger(
        "BzII-50",
        "Bz II 50/19 bronze messenger",
        "Bz II",
        19,
        1.80,
        _module(19, 1.80, 48.35),
        f"the module gives 0.437 kg/m ({_MODULE})",
        (("Bane NOR system 20", 10_000.0),),
    ),
    _messenger(
        "BzII-70",
        "Bz II 70/19 bronze messenger",
        "Bz II",
        19,
        2.10,
        _module(19, 2.10, 65.81),
        f"the module gives 0.596 kg/m ({_MODULE})",
        (("Bane NOR system 25", 15_000.0),),
    ),
    _messenger(
        "BzII-95", "Bz II 95/19 bronze messenger", "Bz II", 19, 2.50, _assumed(19, 2.50), "no public value found"
    ),
    _messenger(
        "BzII-120",
        "Bz II 120/19 bronze messenger",
        "Bz II",
        19,
        2.80,
        _assumed(19, 2.80),
        "the EN 50318:2002 reference model's messenger (1.07 kg/m) is 1.2 % heavier",
    ),
    _messenger(
        "Cu-50",
        "Cu 50/7 copper messenger",
        "Cu",
        7,
        3.00,
        _module(7, 3.00, 49.48),
        f"the module gives 0.446 kg/m ({_MODULE})",
        (("Bane NOR system 35", 7_100.0),),
    ),
    _messenger("Cu-70", "Cu 70/19 copper messenger", "Cu", 19, 2.10, _assumed(19, 2.10), "no public value found"),
    _messenger("Cu-120", "Cu 120/19 copper messenger", "Cu", 19, 2.80, _assumed(19, 2.80), "no public value found"),
)

WIRE_TYPES: dict[str, WireType] = {w.name: w for w in (*(_contact(s) for s in (80, 100, 107, 120, 150)), *_MESSENGERS)}
"""The catalogue by name: contact wires AC-80 .. AC-150, messengers BzII-50 .. Cu-120."""


def wire_type(name: str) -> WireType:
    """The catalogue entry ``name``; ``ValueError("type: ...")`` naming the known ones otherwise."""
    require(name in WIRE_TYPES, "type", f"unknown wire type {name!r}; known: {', '.join(WIRE_TYPES)}")
    return WIRE_TYPES[name]
