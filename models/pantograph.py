"""Lumped-mass pantographs and trains.

A pantograph is a vertical chain of lumped masses, head first: spring ``k[i]`` and damper
``c[i]`` join mass ``i`` to mass ``i + 1``, the last pair joins the lowest mass to the car roof.
The uplift force acts on the lowest mass (EN 50318:2002 eq. 1 for the 2-mass reference model;
the same arrangement for 3-mass models).

Reference state: the spring rest lengths are such that the pantograph is in equilibrium with the
contact force equal to the static uplift force when its head touches the contact wire at the
wire's design height (0 m). Moving the head up by u then lowers the static force by
``k_roof * u``. This is a modelling assumption (EN 50318:2002 does not say where the frame
spring is relaxed); it moves the mean contact force by about 1 N on the reference line.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .line import require, require_at_most, require_finite, require_non_negative, require_positive

# Upper bounds, each far beyond any pantograph built (heads and frames of 5-20 kg, springs of
# 1e3-1e5 N/m, static forces of 50-150 N, EN 50367's mean force ~ 200 N at 320 km/h): they reject
# wrong units and keep the arithmetic far from overflow; no case is tuned by them.
MAX_MASS_KG = 1000.0
MAX_STIFFNESS_N_M = 1.0e8
MAX_DAMPING_N_S_M = 1.0e6
MAX_UPLIFT_N = 1000.0
"""Largest static force, aerodynamic term or mean uplift (static + aerodynamic) at the speed."""
PLAUSIBLE = "beyond any pantograph built; check the units"


@dataclass(frozen=True)
class Pantograph:
    """A chain of lumped masses (head first) on springs and dampers, the last one to the roof.

    ``aero_a_n + aero_b_n_s2_m2 * v**2`` is an optional aerodynamic uplift added to the static
    force on the lowest mass.
    """

    masses_kg: tuple[float, ...]
    stiffnesses_n_m: tuple[float, ...]
    dampings_n_s_m: tuple[float, ...]
    static_force_n: float
    aero_a_n: float = 0.0
    aero_b_n_s2_m2: float = 0.0
    name: str = "custom"

    def __post_init__(self) -> None:
        for attr in ("masses_kg", "stiffnesses_n_m", "dampings_n_s_m"):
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

    @property
    def n_masses(self) -> int:
        return len(self.masses_kg)

    def uplift_force_n(self, speed_m_s: float) -> float:
        """Static plus aerodynamic uplift, F0 + a + b v^2 [N]."""
        return self.static_force_n + self.aero_a_n + self.aero_b_n_s2_m2 * speed_m_s**2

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
        require(
            self.pantograph_offsets_m[0] == 0.0,
            "pantograph_offsets_m[0]",
            "the leading pantograph's offset must be 0",
        )
        offsets = self.pantograph_offsets_m
        for i in range(1, len(offsets)):
            require(
                offsets[i] > offsets[i - 1],
                f"pantograph_offsets_m[{i}]",
                "offsets must be strictly increasing (pantographs listed front to back)",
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
