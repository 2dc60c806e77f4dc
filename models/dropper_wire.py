"""Dropper wire: physical properties, damping, end fittings and the rest-bow imperfection.

The parameters of the multibody dropper (:mod:`models.dropper`; docs/dropper.md has the
derivations, the defaults and the evidence), and the geometry of the bow family of shapes the
rest state and the slack initial states are taken from.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from .line import require, require_finite, require_non_negative, require_positive

FloatArray = npt.NDArray[np.float64]
ComplexArray = npt.NDArray[np.complex128]
IntArray = npt.NDArray[np.int64]

PAPER_EI_NM2 = 0.01112 * 180.0 / math.pi * 0.0357
"""EI = k_T l0 of the paper's Table II: 0.01112 N m/deg = 0.6371 N m/rad times 0.0357 m."""

PAPER_FITTING_STIFFNESS_NM_RAD = 2.0 * 0.01112 * 180.0 / math.pi
"""Rotational stiffness k_f of an end fitting that makes the paper's model exact: its T(0) = T(n)
= k_T (0.6371 N m/rad) at 35.7 mm segments is k_f in series with the half segment next to the
fitting, 1 / k_T = l0 / (2 EI) + 1 / k_f with EI = k_T l0, so k_f = 2 k_T = 1.274 N m/rad."""

EN50318_DROPPER_STIFFNESS_N_M = 100_000.0
"""Axial stiffness of a whole dropper in the EN 50318 reference model."""

REFERENCE_DROPPER_LENGTH_M = 1.0
"""The EN-type dropper at which the default axial damping ratio is stated."""


def _require_int(value: object, name: str, minimum: int) -> None:
    require(
        isinstance(value, int) and not isinstance(value, bool) and value >= minimum,
        name,
        f"must be an integer >= {minimum}, got {value!r}",
    )


def _default_axial_retardation_s() -> float:
    """tau_a giving 1 % of critical damping at the first axial mode of a 1 m, 100 kN/m dropper."""
    omega1 = math.pi * math.sqrt(EN50318_DROPPER_STIFFNESS_N_M / (0.0885 * REFERENCE_DROPPER_LENGTH_M))
    return 2.0 * 0.01 / omega1


@dataclass(frozen=True)
class DropperWire:
    """Physical properties of the dropper wire, its imperfection and its damping (SI units).

    Defaults: the paper's dropper (Table II: 3.16 g per 35.7 mm, k_T = 0.01112 N m/deg at
    35.7 mm, so EI = 0.0227 N m^2), the EN 50318 axial stiffness of a whole dropper, a 4.5 mm
    wire in still air. ``axial_rigidity_n`` (EA), when given, replaces ``axial_stiffness_n_m``
    by EA / L for every dropper.

    Damping (docs/dropper.md): ``axial_retardation_s`` is the Kelvin-Voigt retardation time of
    the strand's internal friction in stretching (default: 1 % of critical at the first axial
    mode, 531 Hz, of a 1 m EN-type dropper); ``bending_retardation_s`` the same in bending
    (kept small: hinge damping that resists fast bending inflates the dynamic-buckling
    compression); air drag C_d rho_air d / 2 |v_n| v_n per length on the cross-flow velocity.
    """

    mass_per_length_kg_m: float = 0.0885
    bending_stiffness_nm2: float = PAPER_EI_NM2
    axial_stiffness_n_m: float = EN50318_DROPPER_STIFFNESS_N_M
    axial_rigidity_n: float | None = None
    axial_retardation_s: float = field(default_factory=_default_axial_retardation_s)
    bending_retardation_s: float = 2.0e-5
    diameter_m: float = 4.5e-3
    drag_coefficient: float = 1.2
    air_density_kg_m3: float = 1.2
    bow_ratio: float = 1.0 / 500.0
    """Stress-free mid-offset of the rest shape divided by the length (the imperfection)."""
    fitting_stiffness_nm_rad: float | None = PAPER_FITTING_STIFFNESS_NM_RAD
    """Rotational stiffness k_f of each end fitting [N m/rad] (the same at both ends and for every
    segment count); None clamps the wire rigidly. Default: the value implied by the paper's T(0)
    (:data:`PAPER_FITTING_STIFFNESS_NM_RAD`); the paper gives no measurement of it."""

    def __post_init__(self) -> None:
        require_positive(self.mass_per_length_kg_m, "mass_per_length_kg_m")
        require_positive(self.bending_stiffness_nm2, "bending_stiffness_nm2")
        require_positive(self.axial_stiffness_n_m, "axial_stiffness_n_m")
        if self.axial_rigidity_n is not None:
            require_positive(self.axial_rigidity_n, "axial_rigidity_n")
        require_non_negative(self.axial_retardation_s, "axial_retardation_s")
        require_non_negative(self.bending_retardation_s, "bending_retardation_s")
        require_positive(self.diameter_m, "diameter_m")
        require_non_negative(self.drag_coefficient, "drag_coefficient")
        require_non_negative(self.air_density_kg_m3, "air_density_kg_m3")
        require_finite(self.bow_ratio, "bow_ratio")
        require(
            0.0 <= self.bow_ratio < 0.5,
            "bow_ratio",
            f"the mid offset must be in [0, L/2): bow_ratio in [0, 0.5), got {self.bow_ratio}",
        )
        if self.fitting_stiffness_nm_rad is not None:
            require_positive(self.fitting_stiffness_nm_rad, "fitting_stiffness_nm_rad")
        require(
            self.bow_ratio <= MAX_BOW_RATIO,
            "bow_ratio",
            f"at most {MAX_BOW_RATIO:.3f} for the bow shape family (ends turning to horizontal), got {self.bow_ratio}",
        )

    def axial_stiffness_for(self, length_m: FloatArray) -> FloatArray:
        """Axial stiffness of whole droppers of the given lengths [N/m]."""
        length = np.asarray(length_m, dtype=float)
        if self.axial_rigidity_n is not None:
            return self.axial_rigidity_n / length
        return np.full(length.shape, self.axial_stiffness_n_m)

    @property
    def drag_n_s2_m3(self) -> float:
        """Quadratic drag per length and per squared cross-flow velocity, C_d rho d / 2."""
        return 0.5 * self.drag_coefficient * self.air_density_kg_m3 * self.diameter_m


def end_hinge_stiffness(
    segment_length_m: npt.ArrayLike, bending_stiffness_nm2: float, fitting_stiffness_nm_rad: float | None
) -> FloatArray:
    """Torsion spring between an end segment and its fitting [N m/rad], the paper's T(0) and T(n).

    An interior hinge k_T = EI / l0 carries the curvature of one segment length; at an end the
    angle theta between the end segment and the fitting turns over half a segment (from the
    fitting to the segment's middle, curvature 2 theta / l0), so a rigid clamp is 2 EI / l0 (the
    mirror-image condition of a clamped beam). A fitting that itself turns under a moment, with
    stiffness k_f, sits in series: 1 / (l0 / (2 EI) + 1 / k_f). k_f is a property of the fitting,
    so the chain converges to one continuum (a beam with elastic end restraints) as n grows.
    Scaling the end springs like the interior ones (EI / l0) instead changes the restraint with
    n and converges only to first order (docs/dropper.md, "Convergence").
    """
    half = 2.0 * bending_stiffness_nm2 / np.asarray(segment_length_m, dtype=float)
    if fitting_stiffness_nm_rad is None:
        return half
    return 1.0 / (1.0 / half + 1.0 / fitting_stiffness_nm_rad)


MAX_BOW_RATIO = 0.39
"""Largest mid offset / length of the bow family psi(s) = psi_max cos(pi s / L) with
psi_max <= pi/2 (0.3985 for the continuous curve; the discrete chains stay above 0.39)."""


# --------------------------------------------------------------------------------------------
# Geometry of the rest shape


def _bow_psi(n: int, psi_max: float) -> FloatArray:
    """Segment angles from the downward vertical of the bow family: psi_max cos(pi s_mid / L)."""
    s_mid = (np.arange(n) + 0.5) / n
    return psi_max * np.cos(np.pi * s_mid)


def _bow_offset(n: int, psi_max: float) -> float:
    """Sideways offset of the mid point of a unit-length bow (half the sum for an odd middle)."""
    s = np.sin(_bow_psi(n, psi_max)) / n
    half = n // 2
    return float(np.sum(s[:half]) + (0.5 * s[half] if n % 2 else 0.0))


def _solve_monotone(fn: Callable[[float], float], target: float, lo: float, hi: float) -> float:
    """Bisection for an increasing function (80 halvings: to round-off)."""
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if fn(mid) < target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def bow_segment_angles(n: int, bow_ratio: float) -> FloatArray:
    """Rest angles of the n segments from the downward vertical for a mid offset bow_ratio L."""
    if bow_ratio == 0.0:
        return np.zeros(n)
    top = _bow_offset(n, 0.5 * np.pi)
    require(bow_ratio <= top, "bow_ratio", f"at most {top:.4f} with {n} segments, got {bow_ratio}")
    psi_max = _solve_monotone(lambda p: _bow_offset(n, p), bow_ratio, 0.0, 0.5 * np.pi)
    return _bow_psi(n, psi_max)


def _slack_segment_angles(n: int, chord_ratio: float, sign: float = 1.0) -> FloatArray:
    """Segment angles of the bow family whose vertical chord is chord_ratio times the length."""
    require(
        0.0 < chord_ratio <= 1.0,
        "chord",
        f"the ends must be closer than the length, got {chord_ratio}",
    )

    def shortening(p: float) -> float:
        return 1.0 - float(np.mean(np.cos(_bow_psi(n, p))))

    psi_max = _solve_monotone(shortening, 1.0 - chord_ratio, 0.0, 0.5 * np.pi)
    return sign * _bow_psi(n, psi_max)


__all__ = [
    "MAX_BOW_RATIO",
    "PAPER_EI_NM2",
    "PAPER_FITTING_STIFFNESS_NM_RAD",
    "DropperWire",
    "bow_segment_angles",
    "end_hinge_stiffness",
]
