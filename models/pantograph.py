"""Lumped-mass pantographs and trains.

A pantograph is a vertical chain of lumped masses, head first: spring ``k[i]`` and damper
``c[i]`` join mass ``i`` to mass ``i + 1``, the last pair joins the lowest mass to the car roof.
The static uplift force is a preload of the chain: with the head at the reference height the
springs hold it against the wire with exactly the static force (for a linear chain this is the
same as the force acting on the lowest mass, EN 50318:2002 eq. 1, with the spring rest lengths
that make that state an equilibrium). The aerodynamic part ``a + b v^2`` is an extra constant
force; where it acts is :attr:`Pantograph.aero_location` (by default on the lowest mass, the
frame).

Reference state (:attr:`Pantograph.force_reference`): by default the springs are such that the
pantograph is in equilibrium with the contact force equal to the static force when its head
touches the contact wire at the wire's design height (0 m); moving the head up by u then lowers
the static force by ``k_roof * u`` (EN 50318:2002 does not say where the frame spring is relaxed;
this moves the mean contact force by about 1.3 N on the reference line, docs/catenary.md). With ``"start"`` the
springs are set so that the static contact force at the pantograph's start, in the coupled
static equilibrium with the wire, is the given static force plus the aerodynamic part.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from .line import require, require_at_most, require_finite, require_non_negative, require_positive

# Upper bounds, each far beyond any pantograph built (heads and frames of 5-20 kg, springs of
# 1e3-1e5 N/m, static forces of 50-150 N, EN 50367's target mean force 0.00097 v^2 + 70 = 169 N
# at 320 km/h): they reject wrong units and keep the arithmetic far from overflow; no case is
# tuned by them.
MAX_MASS_KG = 1000.0
MAX_STIFFNESS_N_M = 1.0e8
MAX_DAMPING_N_S_M = 1.0e6
MAX_UPLIFT_N = 1000.0
"""Largest static force, aerodynamic term or mean uplift (static + aerodynamic) at the speed."""
MAX_SPEED_M_S = 250.0
"""900 km/h: above any train run on a catenary (the record, 574.8 km/h, is 160 m/s)."""
MAX_OFFSET_M = 2000.0
"""The longest distance between two pantographs of one train (a double unit: about 200 m)."""
MIN_SPACING_M = 1.0
"""The least distance between two pantographs of one train [m]: a bound of plausibility, not a
rule of any code. A pantograph's head alone is some 0.5 m along the track (two collector strips)
and its base several metres, so two closer than 1 m are one pantograph given twice or a unit
error (1e-300 m ran as two heads at one point: 144 mm of uplift against 66)."""
PLAUSIBLE = "beyond any pantograph built; check the units"


def _require_numbers(values: object, name: str) -> None:
    """A tuple (or list) of finite real numbers (``True`` and ``"7.2"`` are not numbers)."""
    if not isinstance(values, tuple | list | np.ndarray):
        raise ValueError(f"{name}: must be a tuple of numbers, got {values!r}")
    for i, v in enumerate(values):
        require_finite(v, f"{name}[{i}]")


AeroLocation = Literal["lowest_mass", "head", "split"]
ForceReference = Literal["design_height", "start"]


@dataclass(frozen=True)
class Pantograph:
    """A chain of lumped masses (head first) on springs and dampers, the last one to the roof.

    ``aero_a_n + aero_b_n_s2_m2 * v**2`` is an optional aerodynamic uplift added to the static
    force, acting where :attr:`aero_location` says (by default on the lowest mass).
    """

    masses_kg: tuple[float, ...]
    stiffnesses_n_m: tuple[float, ...]
    dampings_n_s_m: tuple[float, ...]
    static_force_n: float
    aero_a_n: float = 0.0
    aero_b_n_s2_m2: float = 0.0
    name: str = "custom"
    aero_location: AeroLocation = "lowest_mass"
    """Where the aerodynamic force ``a + b v^2`` acts. ``"lowest_mass"`` (default, unchanged): on
    the frame, with the static uplift, as EN 50318:2002 eq. 1 puts the uplift force on the frame
    mass of its 2-mass model. ``"head"``: on the collector head, where lumped models that take
    the aerodynamic force as a contact-force correction put it. ``"split"``: the fractions
    :attr:`aero_split` per mass (head first), for a measured or computed share of the lift of
    head and frame (which codes use which is not recorded in the references here; the option
    makes the choice explicit). At constant speed it is a constant force: it changes the static state (the
    springs' deflection, so the contact force through the roof spring) and nothing else."""
    aero_split: tuple[float, ...] = ()
    """Fractions of the aerodynamic force on each mass, head first (``"split"`` only): one per
    mass, each >= 0, summing to 1 (within 1e-9)."""
    force_reference: ForceReference = "design_height"
    """Where the springs' reference (the state with contact force = the static force) is.
    ``"design_height"`` (default, unchanged): the head at the contact wire's design height (0 m),
    so the static contact force at the start is ``static + aero - k_roof * (head height)``,
    not the force given. ``"start"``: the springs are set so that the contact force in the
    coupled static equilibrium at the pantograph's start equals ``static + aero`` (the uplift
    force at the speed; the static force given, without aerodynamic terms) exactly: the
    convention of codes that start every pantograph in coupled static equilibrium with the wire
    and take the force given as the static contact force there (the pantograph is adjusted to
    a static force on the line; where its springs are relaxed is not part of EN 50318:2002)."""

    def __post_init__(self) -> None:
        for attr in ("masses_kg", "stiffnesses_n_m", "dampings_n_s_m", "aero_split"):
            _require_numbers(getattr(self, attr), attr)
            object.__setattr__(self, attr, tuple(float(v) for v in getattr(self, attr)))
        n = len(self.masses_kg)
        require(n >= 1, "masses_kg", "needs at least one mass (the head)")
        require(
            len(self.stiffnesses_n_m) == n,
            "stiffnesses_n_m",
            f"needs one stiffness per mass ({n}), got {len(self.stiffnesses_n_m)}",
        )
        require(
            len(self.dampings_n_s_m) == n,
            "dampings_n_s_m",
            f"needs one damping per mass ({n}), got {len(self.dampings_n_s_m)}",
        )
        for i, m in enumerate(self.masses_kg):
            require_positive(m, f"masses_kg[{i}]")
            require_at_most(m, MAX_MASS_KG, f"masses_kg[{i}]", PLAUSIBLE)
        for i, k in enumerate(self.stiffnesses_n_m):
            require_non_negative(k, f"stiffnesses_n_m[{i}]")
            require_at_most(k, MAX_STIFFNESS_N_M, f"stiffnesses_n_m[{i}]", PLAUSIBLE)
        for i in range(n - 1):
            require(
                self.stiffnesses_n_m[i] > 0,
                f"stiffnesses_n_m[{i}]",
                "springs between masses must be > 0 (a zero one would detach the masses below)",
            )
        for i, c in enumerate(self.dampings_n_s_m):
            require_non_negative(c, f"dampings_n_s_m[{i}]")
            require_at_most(c, MAX_DAMPING_N_S_M, f"dampings_n_s_m[{i}]", PLAUSIBLE)
        require_positive(self.static_force_n, "static_force_n")
        require_at_most(self.static_force_n, MAX_UPLIFT_N, "static_force_n", PLAUSIBLE)
        require_finite(self.aero_a_n, "aero_a_n")
        require_at_most(abs(self.aero_a_n), MAX_UPLIFT_N, "aero_a_n", PLAUSIBLE + " (in magnitude)")
        require_finite(self.aero_b_n_s2_m2, "aero_b_n_s2_m2")
        require_at_most(
            abs(self.aero_b_n_s2_m2), MAX_UPLIFT_N / 100.0**2, "aero_b_n_s2_m2", PLAUSIBLE + " (in magnitude)"
        )
        require(
            self.aero_location in ("lowest_mass", "head", "split"),
            "aero_location",
            f"must be 'lowest_mass', 'head' or 'split', got {self.aero_location!r}",
        )
        object.__setattr__(self, "aero_split", tuple(float(v) for v in self.aero_split))
        if self.aero_location == "split":
            require(
                len(self.aero_split) == n,
                "aero_split",
                f"needs one fraction per mass ({n}), got {len(self.aero_split)}",
            )
            for i, v in enumerate(self.aero_split):
                require_finite(v, f"aero_split[{i}]")
                require_non_negative(v, f"aero_split[{i}]")
            require(
                abs(sum(self.aero_split) - 1.0) <= 1e-9,
                "aero_split",
                f"the fractions must sum to 1, got {sum(self.aero_split):.12g}",
            )
        else:
            require(
                self.aero_split == (),
                "aero_split",
                "give fractions only with aero_location='split'",
            )
        require(
            self.force_reference in ("design_height", "start"),
            "force_reference",
            f"must be 'design_height' or 'start', got {self.force_reference!r}",
        )

    @property
    def n_masses(self) -> int:
        return len(self.masses_kg)

    def uplift_force_n(self, speed_m_s: float) -> float:
        """Static plus aerodynamic uplift, F0 + a + b v^2 [N]."""
        return self.static_force_n + self.aero_a_n + self.aero_b_n_s2_m2 * speed_m_s**2

    def aero_fractions(self) -> npt.NDArray[np.float64]:
        """Share of the aerodynamic force on each mass, head first (sums to 1)."""
        out = np.zeros(self.n_masses)
        if self.aero_location == "split":
            out[:] = self.aero_split
        elif self.aero_location == "head":
            out[0] = 1.0
        else:
            out[-1] = 1.0
        return out

    @property
    def default_conventions(self) -> bool:
        """Aerodynamic force on the lowest mass and springs referred to the design height."""
        return self.aero_location == "lowest_mass" and self.force_reference == "design_height"

    def matrices(
        self,
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Mass, damping and stiffness matrices of the chain (DOF 0 = head, upward positive)."""
        return (
            np.diag(self.masses_kg),
            _chain_matrix(np.asarray(self.dampings_n_s_m)),
            _chain_matrix(np.asarray(self.stiffnesses_n_m)),
        )


def _chain_matrix(values: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Matrix of elements ``values[i]`` joining DOF i to i+1, the last to ground."""
    n = values.size
    mat = np.diag(values.copy())
    mat[np.arange(1, n), np.arange(1, n)] += values[:-1]
    mat[np.arange(n - 1), np.arange(1, n)] = -values[:-1]
    mat[np.arange(1, n), np.arange(n - 1)] = -values[:-1]
    return mat


@dataclass(frozen=True)
class Train:
    """A train at constant speed with one or more raised pantographs.

    ``pantograph_offsets_m[i]`` is how far pantograph i runs behind the leading one (the first
    offset is 0).
    """

    speed_m_s: float
    pantographs: tuple[Pantograph, ...]
    pantograph_offsets_m: tuple[float, ...] = (0.0,)

    def __post_init__(self) -> None:
        require_positive(self.speed_m_s, "speed_m_s")
        require_at_most(self.speed_m_s, MAX_SPEED_M_S, "speed_m_s", "900 km/h, beyond any train; check the units")
        require(
            isinstance(self.pantographs, tuple | list) and all(isinstance(p, Pantograph) for p in self.pantographs),
            "pantographs",
            f"must be a tuple of Pantograph, got {self.pantographs!r}",
        )
        _require_numbers(self.pantograph_offsets_m, "pantograph_offsets_m")
        object.__setattr__(self, "pantographs", tuple(self.pantographs))
        object.__setattr__(self, "pantograph_offsets_m", tuple(float(o) for o in self.pantograph_offsets_m))
        require(len(self.pantographs) >= 1, "pantographs", "needs at least one pantograph")
        require(
            len(self.pantograph_offsets_m) == len(self.pantographs),
            "pantograph_offsets_m",
            f"needs one offset per pantograph ({len(self.pantographs)}), got {len(self.pantograph_offsets_m)}",
        )
        for i, off in enumerate(self.pantograph_offsets_m):
            require_non_negative(off, f"pantograph_offsets_m[{i}]")
            require_at_most(off, MAX_OFFSET_M, f"pantograph_offsets_m[{i}]", "beyond any train; check the units")
        require(
            self.pantograph_offsets_m[0] == 0.0,
            "pantograph_offsets_m[0]",
            "the leading pantograph's offset must be 0",
        )
        offsets = self.pantograph_offsets_m
        for i in range(1, len(offsets)):
            require(
                offsets[i] >= offsets[i - 1] + MIN_SPACING_M,
                f"pantograph_offsets_m[{i}]",
                f"offsets must increase by at least {MIN_SPACING_M:g} m (pantographs listed front to back; two heads "
                "closer than that are one pantograph given twice or a unit error)",
            )

        for i, p in enumerate(self.pantographs):
            uplift = p.uplift_force_n(self.speed_m_s)
            require(
                0.0 < uplift <= MAX_UPLIFT_N,
                f"pantographs[{i}]",
                f"the mean uplift at {self.speed_m_s * 3.6:.0f} km/h, static + a + b v^2 = {uplift:.1f} N, must be "
                f"in (0, {MAX_UPLIFT_N:g}] N (no pantograph pushes that hard or pulls down)",
            )

    @classmethod
    def single(cls, speed_m_s: float, pantograph: Pantograph) -> Train:
        return cls(speed_m_s=speed_m_s, pantographs=(pantograph,), pantograph_offsets_m=(0.0,))
