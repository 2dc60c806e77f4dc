"""Presets with provenance: the EN 50318:2002 reference line and pantograph, and others.

Every value of the EN 50318:2002 reference model says where it comes from, following
``../shared/reference-data/en50318-2002.md``: *sourced* (stated by the seed paper,
Zdziebko et al., "Finite element analysis of pantograph-catenary dynamic interaction", or the
standard's ranges), *reconstructed* (the best public knowledge, widely used, not confirmed
against the standard's annex) or *customary* (a modelling choice, not part of the standard).
"""

from __future__ import annotations

from dataclasses import dataclass

from .line import Line, SteadyArm, Wire
from .pantograph import Pantograph


@dataclass(frozen=True)
class Provenance:
    status: str
    """'sourced', 'reconstructed', 'customary' or 'illustrative'."""
    note: str


EN50318_LINE = Line(
    n_spans=10,
    span_length_m=60.0,
    dropper_positions_m=tuple(4.5 + 6.375 * i for i in range(9)),
    system_height_m=1.2,
    messenger=Wire(tension_n=16_000.0, mass_per_length_kg_m=1.07, bending_stiffness_nm2=131.7),
    contact=Wire(tension_n=20_000.0, mass_per_length_kg_m=1.35, bending_stiffness_nm2=195.0),
    contact_wire_presag_m=0.0,
    dropper_stiffness_n_m=100_000.0,
    dropper_clamp_mass_mw_kg=0.195,
    dropper_clamp_mass_cw_kg=0.165,
    steady_arm=SteadyArm(mass_kg=1.0, vertical_stiffness_n_m=0.0),
    mw_support_stiffness_n_m=None,
    anchor_spans=1,
    end_condition="pinned",
    rayleigh_alpha_1_s=0.0125,
    rayleigh_beta_s=1.0e-4,
)

EN50318_LINE_PROVENANCE: dict[str, Provenance] = {
    "n_spans": Provenance("sourced", "10 spans of simple catenary (seed paper, section 2)"),
    "span_length_m": Provenance("sourced", "60 m spans (seed paper)"),
    "dropper_positions_m": Provenance(
        "reconstructed",
        "9 droppers per span (sourced), 4.5 m from each support and 6.375 m apart (widely quoted)",
    ),
    "system_height_m": Provenance("reconstructed", "1.2 m at the supports"),
    "messenger": Provenance("reconstructed", "16 kN, 1.07 kg/m, EI 131.7 N m^2 (public implementations agree)"),
    "contact": Provenance("reconstructed", "20 kN, 1.35 kg/m, EI 195 N m^2 (public implementations agree)"),
    "contact_wire_presag_m": Provenance("sourced", "0 mm pre-sag (seed paper)"),
    "dropper_stiffness_n_m": Provenance(
        "reconstructed",
        "tension-only spring, 100 kN/m stretched, 0 compressed (slackening sourced)",
    ),
    "dropper_clamp_mass_mw_kg": Provenance("reconstructed", "0.195 kg clamp on the messenger wire"),
    "dropper_clamp_mass_cw_kg": Provenance("reconstructed", "0.165 kg clamp on the contact wire"),
    "steady_arm": Provenance("reconstructed", "hinged arm: 1.0 kg point mass at the CW support point, no spring"),
    "mw_support_stiffness_n_m": Provenance("reconstructed", "messenger wire held rigidly at the supports"),
    "anchor_spans": Provenance(
        "customary", "one extra span with droppers beyond each end before both wires are pinned"
    ),
    "end_condition": Provenance("customary", "wires pinned past the anchor spans"),
    "rayleigh_alpha_1_s": Provenance("reconstructed", "Rayleigh alpha = 0.0125 1/s"),
    "rayleigh_beta_s": Provenance("reconstructed", "Rayleigh beta = 1e-4 s (applied to the wires' stiffness)"),
}

EN50318_PANTOGRAPH = Pantograph(
    masses_kg=(7.2, 15.0),
    stiffnesses_n_m=(4200.0, 50.0),
    dampings_n_s_m=(10.0, 90.0),
    static_force_n=120.0,
    name="en50318-2002",
)

EN50318_PANTOGRAPH_PROVENANCE: dict[str, Provenance] = {
    "masses_kg": Provenance(
        "reconstructed",
        "head 7.2 kg, frame 15.0 kg (one public implementation labels these EN 50318:2002)",
    ),
    "stiffnesses_n_m": Provenance("reconstructed", "head-frame 4200 N/m, frame-roof 50 N/m"),
    "dampings_n_s_m": Provenance("reconstructed", "head-frame 10 N s/m, frame-roof 90 N s/m"),
    "static_force_n": Provenance("sourced", "120 N static contact force, no aerodynamic force (seed paper)"),
}

ILLUSTRATIVE_3MASS_PANTOGRAPH = Pantograph(
    masses_kg=(7.12, 6.0, 5.8),
    stiffnesses_n_m=(9430.0, 14100.0, 0.1),
    dampings_n_s_m=(0.0, 0.0, 70.0),
    static_force_n=120.0,
    name="illustrative-3-mass",
)

ILLUSTRATIVE_3MASS_PANTOGRAPH_PROVENANCE: dict[str, Provenance] = {
    "all": Provenance(
        "illustrative",
        "a 3-mass set of the kind quoted in the literature for a high-speed pantograph "
        "(DSA 380 type); "
        "not verified against a source here: use it to exercise the 3-mass model, not for design",
    )
}
