"""Load to stress at the dropper end fitting: axial stress, bending stress, stress concentration.

Local stress at an outer fibre (MPa), with F the axial force (N), M the end bending moment (N m)::

    sigma = Kt * (F / A  +/-  W_b * M) / 1e6

``A`` (m^2) is the load-bearing area, ``W_b`` (Pa per N m) the bending factor (stress per unit
moment, the inverse of a section modulus), ``Kt >= 1`` a stress-concentration factor at the end
fitting (crimp, clip, thimble), applied to the sum. Both outer fibres (+ and -) are evaluated
when a moment history is given; the damage is reported for the more damaged one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validation import as_float_1d, check_at_least, check_positive

__all__ = [
    "ASSUMED_STRAND_WIRE_DIAMETER_M",
    "ASSUMED_STRAND_WIRE_MODULUS_PA",
    "DROPPER_WIRE_AREA_M2",
    "DROPPER_WIRE_EI_EFF_NM2",
    "Section",
]

#: Bz II 10 mm^2 dropper wire (10/49): metallic area 9.6 mm^2 (public Norwegian OCL module, see
#: the project's reference data).
DROPPER_WIRE_AREA_M2 = 9.6e-6
#: Effective bending stiffness of that wire, EI = k_T * l0 = 0.01112 N m/deg (0.6371 N m/rad) *
#: 0.0357 m = 0.022745 N m^2 (dropper multibody paper, Table II): computed as the dropper chain
#: (``models.dropper_wire.PAPER_EI_NM2``) computes it, so that the strand's curvature M / EI_eff
#: is the chain's own (0.0227, its rounding, made bending stresses 0.2 % high).
DROPPER_WIRE_EI_EFF_NM2 = 0.01112 * 180.0 / math.pi * 0.0357
#: ASSUMED diameter of one strand wire: 49 wires sharing 9.6 mm^2 is 0.196 mm^2 each, d = 0.50 mm.
ASSUMED_STRAND_WIRE_DIAMETER_M = 0.5e-3
#: ASSUMED Young's modulus of a bronze strand wire (typical handbook order for Cu-Sn/Cu-Mg
#: alloys, 110-120 GPa); not a measured property of the dropper wire.
ASSUMED_STRAND_WIRE_MODULUS_PA = 110e9


@dataclass(frozen=True)
class Section:
    """Cross-section data that turns force (N) and end moment (N m) into local stress (MPa).

    Use :meth:`solid_round` or :meth:`stranded_wire` rather than the raw fields when possible.
    """

    area_m2: float
    stress_concentration: float = 1.0
    bending_pa_per_nm: float = 0.0
    description: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "area_m2", check_positive("area_m2", self.area_m2))
        object.__setattr__(
            self,
            "stress_concentration",
            check_at_least("stress_concentration", self.stress_concentration, 1.0),
        )
        object.__setattr__(
            self,
            "bending_pa_per_nm",
            check_at_least("bending_pa_per_nm", self.bending_pa_per_nm, 0.0),
        )
        if not isinstance(self.description, str):
            raise ValueError("description: must be a string")

    @classmethod
    def solid_round(cls, diameter_m: float, *, stress_concentration: float = 1.0) -> Section:
        """Solid round bar: A = pi d^2 / 4, sigma_b = 32 M / (pi d^3) (elementary beam theory)."""
        d = check_positive("diameter_m", diameter_m)
        return cls(
            area_m2=math.pi * d**2 / 4.0,
            stress_concentration=stress_concentration,
            bending_pa_per_nm=32.0 / (math.pi * d**3),
            description=f"solid round, d = {d * 1e3:g} mm",
        )

    @classmethod
    def stranded_wire(
        cls,
        *,
        area_m2: float = DROPPER_WIRE_AREA_M2,
        ei_eff_nm2: float = DROPPER_WIRE_EI_EFF_NM2,
        wire_diameter_m: float = ASSUMED_STRAND_WIRE_DIAMETER_M,
        wire_modulus_pa: float = ASSUMED_STRAND_WIRE_MODULUS_PA,
        stress_concentration: float = 1.0,
    ) -> Section:
        """Stranded wire: bending stress in one strand wire from the curvature of the strand.

        The strand bends with curvature kappa = M / EI_eff (its measured/effective stiffness, far
        below a solid rod's because the wires slide); a wire of diameter d_w at that curvature
        carries sigma_b = E_w * kappa * d_w / 2, i.e. W_b = E_w d_w / (2 EI_eff). The defaults
        are the Bz II 10 mm^2 dropper wire (A, EI_eff from the reference data) with an ASSUMED
        strand-wire diameter of 0.5 mm and an ASSUMED bronze modulus of 110 GPa.
        """
        a = check_positive("area_m2", area_m2)
        ei = check_positive("ei_eff_nm2", ei_eff_nm2)
        dw = check_positive("wire_diameter_m", wire_diameter_m)
        ew = check_positive("wire_modulus_pa", wire_modulus_pa)
        return cls(
            area_m2=a,
            stress_concentration=stress_concentration,
            bending_pa_per_nm=ew * dw / (2.0 * ei),
            description=(
                f"stranded wire, A = {a * 1e6:g} mm^2, EI_eff = {ei:g} N m^2, "
                f"strand wire d = {dw * 1e3:g} mm, E = {ew / 1e9:g} GPa"
            ),
        )

    def axial_stress_mpa(self, force_n: ArrayLike) -> NDArray[np.float64]:
        """Kt * F / A, in MPa."""
        f = np.asarray(force_n, dtype=np.float64)
        return self.stress_concentration * f / self.area_m2 / 1e6

    def bending_stress_mpa(self, moment_nm: ArrayLike) -> NDArray[np.float64]:
        """Kt * W_b * M, in MPa (outer fibre, sign of M)."""
        m = np.asarray(moment_nm, dtype=np.float64)
        return self.stress_concentration * self.bending_pa_per_nm * m / 1e6

    def fibre_stresses_mpa(
        self, force_n: ArrayLike, moment_nm: ArrayLike | None = None
    ) -> dict[str, NDArray[np.float64]]:
        """Stress histories (MPa) at the fibres to check.

        Without a moment: ``{"axial": ...}``. With one: ``{"axial+bending": ...,
        "axial-bending": ...}`` (the two outer fibres in the bending plane).
        """
        f = as_float_1d("force_n", force_n)
        axial = self.axial_stress_mpa(f)
        if moment_nm is None:
            return {"axial": axial}
        m = as_float_1d("moment_nm", moment_nm)
        if m.shape != f.shape:
            raise ValueError(f"moment_nm: length {m.size} differs from force_n length {f.size}")
        bending = self.bending_stress_mpa(m)
        return {"axial+bending": axial + bending, "axial-bending": axial - bending}
