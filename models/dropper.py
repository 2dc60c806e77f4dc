"""Multibody dropper: a planar chain that bows and swings sideways when slack and snaps taut again.

Model (docs/dropper.md has the derivations, defaults and the evidence)
----------------------------------------------------------------------
A dropper of unstretched length L is a planar chain (x sideways, y up) of n segments, nodes
0..n (0 = the top clamp on the messenger wire, n = the bottom clamp on the contact wire):

* every segment is an axial spring of stiffness n k_axial (the whole dropper has k_axial: the
  100,000 N/m of EN 50318, or EA/L), rest length l0 = L/n, with Kelvin-Voigt internal friction
  (retardation time tau_a); its mass mu l0 is lumped half to each end node;
* a torsion spring k_T = EI / l0 (EI held fixed as n changes) at every interior node acts on the
  turning angle between neighbouring segments; two more, the paper's T(0) and T(n), act on the
  angle between an end segment and its (vertical) fitting: the fitting's own rotational
  stiffness k_f in series with the half segment of wire next to it, 1 / (l0 / (2 EI) + 1 / k_f)
  (:func:`end_hinge_stiffness`; k_f held fixed as n changes, 2 EI / l0 for a rigid clamp). Each
  has a small Kelvin-Voigt term (tau_b) and a stress-free rest angle: the rest shape is a shallow
  bow (mid offset ``bow_ratio`` L, default L/500), the stated imperfection that lets sideways
  motion start;
* gravity, and quadratic air drag on the cross-flow velocity of every segment.

Tension-only behaviour and bowing are not imposed: a chain whose ends come closer than its length
buckles sideways at the Euler load of the wire (pi^2 EI / L^2 = 0.2 N for 1.07 m), and snaps
taut through its axial springs, so the snap load is bounded by the axial wave impedance.

Forces vectorise over (segment, dropper): positions are complex numbers x + i y held as arrays of
shape (node, dropper); a segment angle has the gradient i / conj(d), so the force that segment s
exerts on its top node is F_s = (T_s l_s + i (M_s - M_{s+1})) / conj(d_s) (T: tension, M: hinge
moments), and no Python loop runs over segments or droppers inside the time loop.

Integrator: explicit central differences (leapfrog, symplectic, second order) at a step set from
the stability limit of the stiffest element (:func:`stable_time_step`); the docs say why.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from .line import GRAVITY_M_S2, require, require_finite, require_non_negative, require_positive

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


@dataclass(frozen=True)
class ChainSettings:
    """Numerical settings of the multibody dropper.

    ``time_step_s`` None sets the step from the stability limit of the stiffest element times
    ``safety_factor`` (:func:`stable_time_step`); a given step must not exceed that limit.
    The end forces and moments are reported every ``output_step_s`` (rounded to a whole number
    of steps) as a sample plus the two extremes of the interval in their order, so no peak is
    lost; the sideways shape every ``lateral_step_s`` (a whole number of output steps).
    """

    n_segments: int = 30
    safety_factor: float = 0.9
    time_step_s: float | None = None
    output_step_s: float = 2.5e-4
    lateral_step_s: float = 1.0e-3
    record_lateral: bool = True

    def __post_init__(self) -> None:
        _require_int(self.n_segments, "n_segments", 2)
        require_finite(self.safety_factor, "safety_factor")
        require(
            0.0 < self.safety_factor <= 1.0,
            "safety_factor",
            f"must be in (0, 1], got {self.safety_factor}",
        )
        if self.time_step_s is not None:
            require_positive(self.time_step_s, "time_step_s")
        require_positive(self.output_step_s, "output_step_s")
        require_positive(self.lateral_step_s, "lateral_step_s")


@dataclass(frozen=True)
class DropperResult:
    """Histories of a batch of multibody droppers (SI units, heights up, x sideways).

    Every array has the droppers first. Sampled series are on ``time_s`` (absolute time of the
    driving record); ``*_extremes_*`` hold, for the output interval ending at each sample, the
    two extremes (maximum and minimum) in the order they occurred, over every integration step,
    so ``x.reshape(n_droppers, -1)`` is a peak-preserving history for rainflow counting.

    Forces are the axial force (tension positive, Kelvin-Voigt part included) of the end
    segments; moments the torsion-spring moments at the end fittings (counter-clockwise turning
    from the fitting to the segment at the top, and from the segment to the fitting at the
    bottom, positive).
    """

    time_s: FloatArray
    """(n_droppers, n_out) absolute time of each sample."""
    top_force_n: FloatArray
    bottom_force_n: FloatArray
    top_moment_nm: FloatArray
    bottom_moment_nm: FloatArray
    top_force_extremes_n: FloatArray
    """(n_droppers, n_out, 2)."""
    bottom_force_extremes_n: FloatArray
    top_moment_extremes_nm: FloatArray
    bottom_moment_extremes_nm: FloatArray
    top_height_m: FloatArray
    """(n_droppers, n_out) height of the top node (the messenger-wire clamp)."""
    bottom_height_m: FloatArray
    lateral_time_s: FloatArray
    """(n_droppers, n_lateral)."""
    lateral_m: FloatArray
    """(n_droppers, n_lateral, n_segments + 1) sideways displacement of every node."""
    node_arc_m: FloatArray
    """(n_droppers, n_segments + 1) unstretched arc length of every node from the top."""
    length_m: FloatArray
    static_top_force_n: FloatArray
    static_bottom_force_n: FloatArray
    time_step_s: FloatArray
    """(n_droppers,) integration step of each dropper's batch."""
    n_steps: IntArray
    """(n_droppers,) steps taken by each dropper."""
    n_samples: IntArray
    """(n_droppers,) valid samples of each dropper (later ones are NaN)."""
    n_segments: int
    dropper_index: IntArray
    wall_s: float
    sensor_force_n: FloatArray | None = None
    """Rig mode: force between m_s1 and m_s2, (1, n_out)."""
    sensor_force_extremes_n: FloatArray | None = None
    mass2_height_m: FloatArray | None = None
    """Rig mode: height of m_c2."""
    notes: tuple[str, ...] = ()

    @property
    def n_droppers(self) -> int:
        return int(self.time_s.shape[0])

    @property
    def output_step_s(self) -> float:
        return float(self.time_s[0, 1] - self.time_s[0, 0]) if self.time_s.shape[1] > 1 else 0.0

    def peak_history(self, name: str, dropper: int = 0) -> FloatArray:
        """Peak-preserving history of one quantity over the dropper's window, e.g.
        ``peak_history("top_force")`` (top_force, bottom_force, top_moment, bottom_moment,
        sensor_force): the extremes of every output interval in their order."""
        extremes = getattr(self, f"{name}_extremes_n" if "force" in name else f"{name}_extremes_nm", None)
        require(isinstance(extremes, np.ndarray), "name", f"{name} was not recorded")
        assert isinstance(extremes, np.ndarray)
        return np.asarray(extremes[dropper, : int(self.n_samples[dropper])]).reshape(-1)

    def peak_force_n(self) -> FloatArray:
        """Largest axial force at either end of every dropper over every step."""
        top = np.nanmax(self.top_force_extremes_n, axis=(1, 2))
        return np.maximum(top, np.nanmax(self.bottom_force_extremes_n, axis=(1, 2)))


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


# --------------------------------------------------------------------------------------------
# Time step


def stable_time_step(
    segment_stiffness_n_m: FloatArray,
    node_mass_kg: FloatArray,
    hinge_stiffness_nm: FloatArray,
    segment_length_m: FloatArray,
    axial_retardation_s: float,
    bending_retardation_s: float,
) -> FloatArray:
    """Stability limit of the central-difference step for each chain [s].

    omega_max^2 <= (4 k_seg + 16 k_T / l0^2) / m (Gershgorin bound: axial springs on both sides
    of a node; a node's sideways move turns three hinges by 1, 2, 1 times 1/l0; the end hinges,
    at most 2 k_T, keep the nodes next to the fittings within the bound). Stiffness-
    proportional damping with ratio zeta = omega tau / 2 lowers the limit of the scheme with
    lagged velocities to (2 / omega) (sqrt(1 + zeta^2) - zeta): tau_a at omega_max, tau_b at
    the highest bending frequency 4 sqrt(k_T / m) / l0; the smaller limit is returned. The
    geometric stiffness of the tension, 4 T / (l0 m), is below 1 % of the axial term for
    T < 1 kN and is covered by the safety factor.
    """
    m = np.asarray(node_mass_kg, dtype=float)
    w2_axial = 4.0 * np.asarray(segment_stiffness_n_m, dtype=float) / m
    w2_bend = 16.0 * np.asarray(hinge_stiffness_nm) / np.asarray(segment_length_m) ** 2 / m

    def limit(omega: FloatArray, tau: float) -> FloatArray:
        zeta = 0.5 * omega * tau
        return 2.0 / omega * (np.sqrt(1.0 + zeta * zeta) - zeta)

    # the highest mode is axial (damped by tau_a); the bending modes are far lower (tau_b)
    return np.minimum(
        limit(np.sqrt(w2_axial + w2_bend), axial_retardation_s),
        limit(np.sqrt(w2_bend), bending_retardation_s),
    )


# --------------------------------------------------------------------------------------------
# The chain


class Chain:
    """A batch of dropper chains sharing a wire and a segment count (low-level interface).

    Arrays of positions are complex (x + i y): (n_droppers, n + 1) in the statics, (n + 1,
    n_droppers) in the stepping. Only the physics lives here; line and rig drivers use it.
    """

    def __init__(self, lengths_m: npt.ArrayLike, wire: DropperWire, n_segments: int) -> None:
        lengths = np.atleast_1d(np.asarray(lengths_m, dtype=float))
        require(lengths.ndim == 1 and lengths.size >= 1, "lengths_m", "must be a non-empty 1-D array")
        for i, length in enumerate(lengths):
            require(
                math.isfinite(length) and length > 0,
                f"lengths_m[{i}]",
                f"must be > 0, got {length}",
            )
        _require_int(n_segments, "n_segments", 2)
        self.wire = wire
        self.n = n = n_segments
        self.length_m = lengths
        self.n_droppers = lengths.size
        self.l0 = lengths / n
        self.k_axial = wire.axial_stiffness_for(lengths)
        self.k_seg = n * self.k_axial
        self.k_t = wire.bending_stiffness_nm2 / self.l0
        self.hinge_stiffness = np.repeat(self.k_t[:, None], n + 1, axis=1)
        """(n_droppers, n + 1) torsion springs: k_T inside, :func:`end_hinge_stiffness` at the ends."""
        end = end_hinge_stiffness(self.l0, wire.bending_stiffness_nm2, wire.fitting_stiffness_nm_rad)
        self.hinge_stiffness[:, 0] = end
        self.hinge_stiffness[:, n] = end
        self.m_seg = wire.mass_per_length_kg_m * self.l0
        self.node_mass = np.empty((self.n_droppers, n + 1))
        self.node_mass[:] = self.m_seg[:, None]
        self.node_mass[:, [0, n]] *= 0.5
        psi = bow_segment_angles(n, wire.bow_ratio)
        self.rest_psi = psi
        phi0 = np.diff(np.concatenate([[0.0], psi, [0.0]]))
        self.rest_turn = np.broadcast_to(phi0, (self.n_droppers, n + 1)).copy()
        """Stress-free turning angle of every hinge (0 = top fitting), counter-clockwise."""
        self.node_arc_m = self.l0[:, None] * np.arange(n + 1)[None, :]

    def subset(self, index: npt.ArrayLike) -> Chain:
        """The chains ``index`` of this batch (same wire and segment count)."""
        return Chain(self.length_m[np.asarray(index)], self.wire, self.n)

    # ---------------------------------------------------------------------------- time step
    def stable_time_step(self) -> FloatArray:
        return stable_time_step(
            self.k_seg,
            self.m_seg,
            self.k_t,
            self.l0,
            self.wire.axial_retardation_s,
            self.wire.bending_retardation_s,
        )

    def time_step(self, settings: ChainSettings) -> float:
        limit = float(self.stable_time_step().min())
        if settings.time_step_s is None:
            return settings.safety_factor * limit
        require(
            settings.time_step_s <= limit,
            "time_step_s",
            f"{settings.time_step_s:.3e} s exceeds the stability limit {limit:.3e} s of the stiffest chain",
        )
        return float(settings.time_step_s)

    # ---------------------------------------------------------------------------- geometry
    def rest_shape(self, top: ComplexArray, bottom: ComplexArray) -> ComplexArray:
        """Nodes of the rest bow laid between top and bottom (stretched or shortened uniformly)."""
        n = self.n
        steps = np.concatenate([[0.0], np.cumsum(np.sin(self.rest_psi))]) / n
        down = np.concatenate([[0.0], np.cumsum(np.cos(self.rest_psi))]) / n
        down = down / down[-1]
        top = np.asarray(top, dtype=complex)[:, None]
        chord = np.asarray(bottom, dtype=complex)[:, None] - top
        return top + chord * down[None, :] + self.length_m[:, None] * steps[None, :]

    def bowed_shape(self, top: ComplexArray, bottom: ComplexArray, sign: float = 1.0) -> ComplexArray:
        """Slack shape of the bow family with the chain's arc length spanning top to bottom."""
        top = np.asarray(top, dtype=complex)
        bottom = np.asarray(bottom, dtype=complex)
        out = np.empty((self.n_droppers, self.n + 1), dtype=complex)
        for b in range(self.n_droppers):
            chord = abs(bottom[b] - top[b])
            psi = _slack_segment_angles(self.n, min(chord / self.length_m[b], 1.0), sign)
            seg = self.l0[b] * (np.sin(psi) - 1j * np.cos(psi))
            nodes = np.concatenate([[0.0], np.cumsum(seg)])
            # rotate so that the chord runs from top to bottom
            rot = (bottom[b] - top[b]) / nodes[-1] if abs(nodes[-1]) > 0 else 1.0
            out[b] = top[b] + nodes * rot / abs(rot)
        return out

    # ---------------------------------------------------------------------------- statics
    def segment_state(self, z: ComplexArray) -> dict[str, FloatArray]:
        """Elastic state of positions z (n_droppers, n + 1): tensions, moments, turning angles."""
        d = np.diff(z, axis=1)
        length = np.abs(d)
        pad = np.full((z.shape[0], 1), -1j)
        dp = np.concatenate([pad, d, pad], axis=1)
        turn = np.angle(dp[:, 1:] * np.conj(dp[:, :-1]) * np.exp(-1j * self.rest_turn))
        return {
            "tension_n": self.k_seg[:, None] * (length - self.l0[:, None]),
            "moment_nm": self.hinge_stiffness * turn,
            "length_m": length,
            "turn_rad": turn,
        }

    def potential_energy(self, z: ComplexArray) -> FloatArray:
        """Springs plus gravity of the chain (without any damping) [J]."""
        st = self.segment_state(z)
        axial = 0.5 * self.k_seg * np.sum((st["length_m"] - self.l0[:, None]) ** 2, axis=1)
        bend = 0.5 * np.sum(self.hinge_stiffness * st["turn_rad"] ** 2, axis=1)
        grav = GRAVITY_M_S2 * np.sum(self.node_mass * z.imag, axis=1)
        return axial + bend + grav

    def internal_force(self, z: ComplexArray) -> ComplexArray:
        """Force of the springs on every node (complex, n_droppers x (n + 1)), no gravity."""
        st = self.segment_state(z)
        d = np.diff(z, axis=1)
        g = st["moment_nm"][:, :-1] - st["moment_nm"][:, 1:]
        f_seg = (st["tension_n"] * st["length_m"] + 1j * g) / np.conj(d)
        out = np.zeros_like(z)
        out[:, :-1] += f_seg
        out[:, 1:] -= f_seg
        return out

    def _hessian(self, z: ComplexArray) -> FloatArray:
        """Analytic Hessian of the elastic energy w.r.t. [x0, y0, x1, y1, ...] (B, 2N, 2N)."""
        b_count, n = z.shape[0], self.n
        d = np.diff(z, axis=1)
        dx, dy = d.real, d.imag
        l2 = dx * dx + dy * dy
        length = np.sqrt(l2)
        st = self.segment_state(z)
        ux, uy = dx / length, dy / length
        k = self.k_seg[:, None]
        t_over_l = st["tension_n"] / length
        hd = np.zeros((b_count, n, n, 2, 2))
        idx = np.arange(n)
        # axial: k u u^T + T/l (I - u u^T)
        uu = np.stack([np.stack([ux * ux, ux * uy], -1), np.stack([uy * ux, uy * uy], -1)], -2)
        eye = np.eye(2)[None, None]
        hd[:, idx, idx] += k[..., None, None] * uu + t_over_l[..., None, None] * (eye - uu)
        # bending: J^T K_theta J + sum G_s H_theta_s
        gx, gy = -dy / l2, dx / l2
        gvec = np.stack([gx, gy], -1)  # (B, n, 2)
        hinge = self.hinge_stiffness
        diag = hinge[:, :-1] + hinge[:, 1:]  # hinges s and s + 1 around segment s
        outer = gvec[..., :, None] * gvec[..., None, :]
        hd[:, idx, idx] += diag[..., None, None] * outer
        off = -hinge[:, 1:-1]
        cross = gvec[:, :-1, :, None] * gvec[:, 1:, None, :]
        hd[:, idx[:-1], idx[1:]] += off[..., None, None] * cross
        hd[:, idx[1:], idx[:-1]] += off[..., None, None] * np.swapaxes(cross, -1, -2)
        m = st["moment_nm"]
        gs = m[:, :-1] - m[:, 1:]
        l4 = l2 * l2
        h_theta = (
            np.stack(
                [
                    np.stack([2 * dx * dy, dy * dy - dx * dx], -1),
                    np.stack([dy * dy - dx * dx, -2 * dx * dy], -1),
                ],
                -2,
            )
            / l4[..., None, None]
        )
        hd[:, idx, idx] += gs[..., None, None] * h_theta
        hd2 = hd.transpose(0, 1, 3, 2, 4).reshape(b_count, 2 * n, 2 * n)
        a = np.zeros((2 * n, 2 * (n + 1)))
        r = np.arange(2 * n)
        a[r, r + 2] = 1.0
        a[r, r] = -1.0
        return a.T @ hd2 @ a

    def equilibrium(
        self,
        top: npt.ArrayLike,
        bottom: npt.ArrayLike,
        bottom_load_n: npt.ArrayLike | None = None,
        guess: ComplexArray | None = None,
        tol_n: float = 1e-9,
        max_iterations: int = 200,
    ) -> ComplexArray:
        """Static equilibrium (Newton on the potential energy, analytic tangent).

        Both ends are held at ``top`` and ``bottom`` (complex positions), or, with
        ``bottom_load_n``, the bottom node is free vertically and carries that downward force
        (its x stays at Re(bottom)). The tangent is made positive definite by flooring its
        eigenvalues (a modified Newton method), with a backtracking line search on the energy.
        """
        bsz, n = self.n_droppers, self.n
        top_c = np.broadcast_to(np.asarray(top, dtype=complex), (bsz,))
        bot_c = np.broadcast_to(np.asarray(bottom, dtype=complex), (bsz,))
        z = self.rest_shape(top_c, bot_c) if guess is None else np.array(guess, dtype=complex)
        z[:, 0], z[:, n] = top_c, bot_c
        free = np.ones(2 * (n + 1), dtype=bool)
        free[[0, 1, 2 * n]] = False
        load = np.zeros(bsz)
        if bottom_load_n is None:
            free[2 * n + 1] = False
        else:
            load = np.broadcast_to(np.asarray(bottom_load_n, dtype=float), (bsz,)).copy()
            if guess is None:  # pre-stretch so Newton starts near the taut state
                stretch = (load + 0.5 * self.wire.mass_per_length_kg_m * self.length_m * GRAVITY_M_S2) / self.k_axial
                z = self.rest_shape(top_c, top_c - 1j * (self.length_m + stretch))
        fi = np.flatnonzero(free)

        def total(zz: ComplexArray) -> FloatArray:
            return self.potential_energy(zz) + load * zz[:, n].imag

        def grad(zz: ComplexArray) -> FloatArray:
            f = self.internal_force(zz)
            g = np.empty((bsz, 2 * (n + 1)))
            g[:, 0::2] = -f.real
            g[:, 1::2] = -f.imag + GRAVITY_M_S2 * self.node_mass
            g[:, 2 * n + 1] += load
            return g

        scale = max(float(np.max(load)) if load.size else 0.0, 1.0)
        # round-off floor of the residual: spring forces are differences of k_seg * positions
        size = float(np.max(np.abs(z)))
        scale = max(scale, 100.0 * np.finfo(float).eps * float(np.max(self.k_seg)) * size / tol_n)
        energy = total(z)
        for _ in range(max_iterations):
            g = grad(z)[:, fi]
            if float(np.max(np.abs(g))) < tol_n * scale:
                return z
            h = self._hessian(z)[:, fi][:, :, fi]
            w, v = np.linalg.eigh(h)
            floor = 1e-10 * np.max(np.abs(w), axis=1, keepdims=True)
            w = np.maximum(np.abs(w), floor)
            step = -np.einsum("bij,bj->bi", v, np.einsum("bji,bj->bi", v, g) / w)
            slope = np.sum(g * step, axis=1)
            alpha = np.ones(bsz)
            for _ls in range(40):
                trial = z.copy()
                sv = np.zeros((bsz, 2 * (n + 1)))
                sv[:, fi] = alpha[:, None] * step
                trial += sv[:, 0::2] + 1j * sv[:, 1::2]
                e_trial = total(trial)
                ok = e_trial <= energy + 1e-4 * alpha * slope + 1e-13 * np.abs(energy)
                if ok.all():
                    break
                alpha = np.where(ok, alpha, 0.5 * alpha)
            z, energy = trial, e_trial
        g = grad(z)[:, fi]
        raise RuntimeError(f"static equilibrium did not converge: residual {np.max(np.abs(g)):.3e} N")

    # ---------------------------------------------------------------------------- dynamics
    def kernel(self, dt: float) -> ChainKernel:
        return ChainKernel(self, dt)


class ChainKernel:
    """Buffers and the force evaluation of one time step (layout (node, dropper), complex).

    The state is z (positions at step k) and u (= v dt at step k - 1/2, the leapfrog velocity
    times the step). :meth:`forces` turns it into ``self.du``, the velocity increment times dt
    of the interior nodes from the springs, their Kelvin-Voigt terms (evaluated on the lagged
    velocity u_{k-1/2}, as explicit codes do) and gravity; it leaves the segment tensions in
    ``self.tension``, the hinge moments in ``self.moment`` and the force of segment s on its top
    node in ``self.fpad[s + 1]``. Air drag is a slow, weak force: :meth:`drag_impulse` adds it
    to u every ``drag_every`` steps (``drag_every`` times the per-step increment).

    Cost per step: about 35 numpy calls on (n, n_droppers) arrays; the complex divisions of the
    textbook form are replaced by products with conj(d) and 1 / l^2, the arctangent gets
    contiguous inputs, real factors that scale complex arrays are stored as complex.
    """

    def __init__(self, chain: Chain, dt: float) -> None:
        self.chain = chain
        self.dt = dt
        n, bsz = chain.n, chain.n_droppers
        self.n = n
        wire = chain.wire
        cplx, real = np.complex128, np.float64
        self.z = np.zeros((n + 1, bsz), dtype=cplx)
        self.u = np.zeros((n + 1, bsz), dtype=cplx)
        self.d = np.full((n + 2, bsz), -1j, dtype=cplx)  # pads: the fittings (unit, downwards)
        self.dc = np.empty((n + 2, bsz), dtype=cplx)
        self.dv = np.empty((n, bsz), dtype=cplx)
        self.p = np.empty((n, bsz), dtype=cplx)
        self.w = np.empty((n + 1, bsz), dtype=cplx)
        self.wr = np.empty((n + 1, bsz), dtype=real)
        self.wi = np.empty((n + 1, bsz), dtype=real)
        self.q0 = np.ascontiguousarray(np.exp(-1j * chain.rest_turn).T)
        self.phi = np.empty((n + 1, bsz), dtype=real)
        self.th = np.zeros((n + 2, bsz), dtype=real)  # segment angular rate times dt (pads 0)
        self.pd = np.empty((n + 1, bsz), dtype=real)
        self.moment = np.empty((n + 1, bsz), dtype=real)
        self.length = np.empty((n, bsz), dtype=real)
        self.il = np.empty((n, bsz), dtype=real)
        self.il2 = np.empty((n, bsz), dtype=real)
        self.tmp = np.empty((n, bsz), dtype=real)
        self.tension = np.empty((n, bsz), dtype=real)
        self.cc = np.empty((n, bsz), dtype=cplx)
        self.fpad = np.zeros((n + 2, bsz), dtype=cplx)
        self.du = np.empty((n - 1, bsz), dtype=cplx)

        # coefficients broadcast to full, contiguous shape: numpy's broadcasting of a (B,) row
        # over the nodes costs about twice a same-shape operation on these small arrays
        def full(values: npt.ArrayLike, rows: int, dtype: type = real) -> npt.NDArray[np.generic]:
            return np.ascontiguousarray(np.broadcast_to(np.asarray(values).astype(dtype), (rows, bsz)))

        self.l0 = full(chain.l0, n)
        self.k_seg = full(chain.k_seg, n)
        self.k_t = np.ascontiguousarray(chain.hinge_stiffness.T)
        self.ca = wire.axial_retardation_s / dt
        self.cb = wire.bending_retardation_s / dt
        self.cm = full(dt * dt / chain.m_seg, n - 1, cplx)  # interior node masses
        self.g_dt2 = -1j * GRAVITY_M_S2 * dt * dt
        drag = wire.drag_n_s2_m3
        self.drag = drag > 0.0
        self.drag_every = max(1, round(2.5e-4 / dt))
        """Steps between drag impulses (about 0.25 ms, a hundredth of a sideways period or less)."""
        if self.drag:
            self.um = np.empty((n, bsz), dtype=cplx)
            self.qc = np.empty((n, bsz), dtype=cplx)
            self.aq = np.empty((n, bsz), dtype=real)
            self.ppad = np.zeros((n + 2, bsz), dtype=cplx)
            self.dsum = np.empty((n - 1, bsz), dtype=cplx)
            # per node and step: du = -(drag / m) (|q| q / l^2) i d / 8 summed over the two
            # neighbouring segments, q = Im((u_s + u_{s+1}) conj d) (twice the mid velocity)
            self.drag_c = full(-1j * drag / 8.0 / chain.m_seg * self.drag_every, n - 1, cplx)
        self._forces = self._make_forces()
        self._drag = self._make_drag()

    def set_state(self, z: ComplexArray, u: ComplexArray | None = None) -> None:
        """z, u in statics layout (n_droppers, n + 1)."""
        self.z[:] = np.asarray(z).T
        self.u[:] = 0.0 if u is None else np.asarray(u).T

    def first(self, count: int) -> ChainKernel:
        """A kernel for the first ``count`` droppers, carrying their state on (forces() redone)."""
        ker = ChainKernel(self.chain.subset(np.arange(count)), self.dt)
        ker.z[:] = self.z[:, :count]
        ker.u[:] = self.u[:, :count]
        ker.forces()
        return ker

    def forces(self) -> None:
        """Fill self.du (interior nodes), tensions, moments and segment forces from z, u."""
        self._forces()

    def drag_impulse(self) -> None:
        """Add ``drag_every`` steps' worth of air drag to the interior velocities (after forces())."""
        self._drag()

    def _make_forces(self) -> Callable[[], None]:
        """The step's force evaluation as a closure over pre-made views (no slicing per call)."""
        sub, mul, add, conj, atan2, copyto = np.subtract, np.multiply, np.add, np.conjugate, np.arctan2, np.copyto
        z, u, d, dc, dv, p, w = self.z, self.u, self.d, self.dc, self.dv, self.p, self.w
        z1, z0, u1, u0 = z[1:], z[:-1], u[1:], u[:-1]
        dm, dcm, d1, dc0 = d[1:-1], dc[1:-1], d[1:], dc[:-1]
        wre, wim, wr, wi, q0, phi = w.real, w.imag, self.wr, self.wi, self.q0, self.phi
        ln, il, il2 = self.length, self.il, self.il2
        pim, pre = p.imag, p.real
        th, pd = self.th, self.pd
        thm, th1, th0 = th[1:-1], th[1:], th[:-1]
        cb, ca = self.cb, self.ca
        m, cc, tmp, t = self.moment, self.cc, self.tmp, self.tension
        m0, m1, cci, ccr = m[:-1], m[1:], cc.imag, cc.real
        k_t, l0, k_seg, cm, g = self.k_t, self.l0, self.k_seg, self.cm, self.g_dt2
        fp, du = self.fpad, self.du
        fpm, fp2, fp1 = fp[1:-1], fp[2:-1], fp[1:-2]
        absolute, divide = np.abs, np.divide

        def forces() -> None:
            sub(z1, z0, out=dm)
            sub(u1, u0, out=dv)
            conj(d, out=dc)
            mul(d1, dc0, out=w)
            mul(w, q0, out=w)
            copyto(wr, wre)
            copyto(wi, wim)
            atan2(wi, wr, out=phi)  # turning angle minus its rest value, wrapped
            mul(dv, dcm, out=p)  # p = dv conj(d) = (l ldot + i l^2 theta_dot) dt
            absolute(dm, out=ln)
            divide(1.0, ln, out=il)
            mul(il, il, out=il2)
            if cb:
                mul(pim, il2, out=thm)
                sub(th1, th0, out=pd)
                mul(pd, cb, out=pd)
                add(phi, pd, out=phi)
            mul(phi, k_t, out=m)
            sub(m0, m1, out=tmp)
            mul(tmp, il2, out=cci)
            mul(pre, il, out=tmp)
            mul(tmp, ca, out=tmp)
            add(tmp, ln, out=tmp)
            sub(tmp, l0, out=tmp)
            mul(tmp, k_seg, out=t)  # T = k_seg (l - l0 + tau_a ldot)
            mul(t, il, out=ccr)
            mul(cc, dm, out=fpm)  # (T l + i (M_s - M_s+1)) / conj(d) = (T/l + i G/l^2) d
            sub(fp2, fp1, out=du)
            mul(du, cm, out=du)
            add(du, g, out=du)

        return forces

    def _make_drag(self) -> Callable[[], None]:
        if not self.drag:
            return lambda: None
        mul, add, absolute = np.multiply, np.add, np.abs
        u, um, qc, aq, il2 = self.u, self.um, self.qc, self.aq, self.il2
        u1, u0, ui, dcm, dm = u[1:], u[:-1], u[1:-1], self.dc[1:-1], self.d[1:-1]
        q = qc.imag
        pp, ds, drag_c = self.ppad, self.dsum, self.drag_c
        ppm, pp2, pp1 = pp[1:-1], pp[2:-1], pp[1:-2]

        def drag() -> None:
            add(u1, u0, out=um)
            mul(um, dcm, out=qc)
            absolute(q, out=aq)
            mul(aq, q, out=aq)
            mul(il2, aq, out=aq)
            mul(dm, aq, out=ppm)
            add(pp2, pp1, out=ds)
            mul(ds, drag_c, out=ds)
            add(ui, ds, out=ui)

        return drag

    def end_forces(self) -> ComplexArray:
        """Force of the chain on its two end nodes (complex, (2, n_droppers)) after forces()."""
        fp = self.fpad
        return np.stack([fp[1], -fp[-2]])

    def kinetic_energy(self) -> FloatArray:
        """Kinetic energy from the half-step velocity u/dt (n_droppers,)."""
        v2 = (self.u.real**2 + self.u.imag**2) / self.dt**2
        return 0.5 * np.sum(self.chain.node_mass.T * v2, axis=0)


# --------------------------------------------------------------------------------------------
# Driving loop shared by the line and rig modes


@dataclass
class _Recorder:
    """Chunked full-rate buffers reduced to samples and ordered extremes per output interval."""

    n_out: int
    k_out: int
    n_dropper: int
    names: tuple[str, ...]
    values: dict[str, FloatArray] = field(default_factory=dict)
    extremes: dict[str, FloatArray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in self.names:
            self.values[name] = np.empty((self.n_out, self.n_dropper))
            self.extremes[name] = np.empty((self.n_out, 2, self.n_dropper))

    def initial(self, name: str, value: FloatArray) -> None:
        self.values[name][0] = value
        self.extremes[name][0] = value

    def reduce(self, name: str, first_out: int, buffer: FloatArray, active: int) -> None:
        """buffer (n_int * k_out, >= active) of full-rate values for outputs first_out..."""
        k = self.k_out
        n_int = buffer.shape[0] // k
        blk = buffer[: n_int * k, :active].reshape(n_int, k, active)
        self.values[name][first_out : first_out + n_int, :active] = blk[:, -1]
        imax, imin = blk.argmax(axis=1), blk.argmin(axis=1)
        vmax = np.take_along_axis(blk, imax[:, None], axis=1)[:, 0]
        vmin = np.take_along_axis(blk, imin[:, None], axis=1)[:, 0]
        max_first = imax <= imin
        ex = self.extremes[name]
        ex[first_out : first_out + n_int, 0, :active] = np.where(max_first, vmax, vmin)
        ex[first_out : first_out + n_int, 1, :active] = np.where(max_first, vmin, vmax)


def output_layout(dt: float, n_steps: int, settings: ChainSettings) -> tuple[int, int, int, int]:
    """(k_out, n_out, k_lat (in output samples), n_lat); n_steps is rounded up to k_out."""
    k_out = max(1, round(settings.output_step_s / dt))
    n_int = -(-n_steps // k_out)
    k_lat = max(1, round(settings.lateral_step_s / (k_out * dt)))
    n_out = n_int + 1
    n_lat = (n_out - 1) // k_lat + 1
    return k_out, n_out, k_lat, n_lat


EndMotion = Callable[[int, int, int], tuple[ComplexArray, ComplexArray]]
"""end_motion(first_step, count, b) -> (z_ends, u_ends), each (count, 2, b): prescribed end
positions of the first b droppers at steps first_step + 1 ... first_step + count and their
increments."""

ReferencePull = Callable[[int, int, int], FloatArray]
"""reference_pull(first_step, count, b) -> (count, 2, b): the pull the driving model's own
dropper exerts on its top and bottom clamps at those steps (e.g. the FEM's spring force)."""


@dataclass(frozen=True)
class ClampCompliance:
    """Local model of the wires at the two clamps of every dropper (line mode, optional).

    The clamps follow the driving record plus a correction delta that answers the difference
    between the chain's vertical pull P and the driving model's own dropper force F_ref (which
    the record already contains): m delta'' + Z delta' + k delta = +-(dP - dF_ref) (d: change
    from the static state; + at the contact-wire clamp, which the pull lifts; - at the
    messenger-wire clamp). m is the clamp mass, Z = 2 sqrt(T rho) the wave impedance of the
    wire on both sides of the clamp, k the stiffness of the wire between its neighbouring fixed
    points: the driving-point impedance of the wire, exact at high frequency (Z + i omega m)
    and right in the static limit. Arrays of shape (2, n_droppers): row 0 the top
    (messenger-wire) clamp, row 1 the bottom (contact-wire) clamp. A clamp mass of zero is
    replaced in the stepping by the smallest mass that keeps the explicit dashpot stable
    (4 Z dt), which leaves the impedance unchanged below 1 / (8 dt).
    """

    stiffness_n_m: FloatArray
    impedance_n_s_m: FloatArray
    mass_kg: FloatArray

    def __post_init__(self) -> None:
        k = np.asarray(self.stiffness_n_m, dtype=float)
        z = np.asarray(self.impedance_n_s_m, dtype=float)
        m = np.asarray(self.mass_kg, dtype=float)
        require(k.ndim == 2 and k.shape[0] == 2, "stiffness_n_m", f"must have shape (2, n), got {k.shape}")
        require(z.shape == k.shape, "impedance_n_s_m", f"must have the shape of stiffness_n_m {k.shape}")
        require(m.shape == k.shape, "mass_kg", f"must have the shape of stiffness_n_m {k.shape}")
        require(bool(np.all(np.isfinite(k)) and np.all(k >= 0)), "stiffness_n_m", "must be finite and >= 0")
        require(bool(np.all(np.isfinite(z)) and np.all(z > 0)), "impedance_n_s_m", "must be finite and > 0")
        require(bool(np.all(np.isfinite(m)) and np.all(m >= 0)), "mass_kg", "must be finite and >= 0")
        object.__setattr__(self, "stiffness_n_m", k)
        object.__setattr__(self, "impedance_n_s_m", z)
        object.__setattr__(self, "mass_kg", m)

    def take(self, index: npt.ArrayLike) -> ClampCompliance:
        idx = np.asarray(index)
        return ClampCompliance(self.stiffness_n_m[:, idx], self.impedance_n_s_m[:, idx], self.mass_kg[:, idx])


def run_prescribed(
    chain: Chain,
    dt: float,
    n_steps: npt.ArrayLike,
    z0: ComplexArray,
    end_motion: EndMotion,
    settings: ChainSettings,
    start_time_s: npt.ArrayLike,
    dropper_index: npt.ArrayLike | None = None,
    clamps: ClampCompliance | None = None,
    reference_pull: ReferencePull | None = None,
    chunk_intervals: int = 128,
    v0: ComplexArray | None = None,
    progress: Callable[[float], None] | None = None,
) -> DropperResult:
    """Step chains whose two end nodes follow prescribed positions (line mode).

    z0 (n_droppers, n + 1) is the state at step 0, at rest unless node velocities ``v0``
    (same layout, m/s) are given. Dropper k is stepped for
    ``n_steps[k]`` steps (rounded up to whole output intervals); the droppers must be sorted by
    ``n_steps``, longest first: the batch drops the finished ones at chunk boundaries, so all
    droppers step together in one array and the cost follows the sum of the windows. Samples
    past a dropper's window are NaN (``DropperResult.n_samples`` counts the valid ones).
    ``end_motion(first_step, count, b)`` returns the prescribed end positions (and their
    increments) of the first b droppers at steps first_step + 1 ... first_step + count. With
    ``clamps`` (and ``reference_pull``), the ends follow them plus the clamp correction of
    :class:`ClampCompliance`. ``progress(fraction)`` is called after every chunk with the share
    of the dropper-steps done (an exception it raises stops the run and propagates).
    """
    require((clamps is None) == (reference_pull is None), "clamps", "clamps and reference_pull go together")
    t_wall = time.perf_counter()
    n, bsz = chain.n, chain.n_droppers
    steps = np.broadcast_to(np.asarray(n_steps, dtype=np.int64), (bsz,)).copy()
    require(bool(np.all(np.diff(steps) <= 0)), "n_steps", "droppers must be sorted by window, longest first")
    require(bool(steps.min() >= 1), "n_steps", "every window needs at least one step")
    k_out, n_out, k_lat, n_lat = output_layout(dt, int(steps.max()), settings)
    n_int_k = -(-steps // k_out)
    steps = n_int_k * k_out
    total = int(steps[0])
    ker = chain.kernel(dt)
    ker.set_state(z0, None if v0 is None else np.asarray(v0) * dt)
    ker.forces()
    static_t = ker.tension[[0, -1]].copy()
    names = ("top_force", "bottom_force", "top_moment", "bottom_moment")
    rec = _Recorder(n_out, k_out, bsz, names)
    rec.initial("top_force", static_t[0])
    rec.initial("bottom_force", static_t[1])
    rec.initial("top_moment", ker.moment[0])
    rec.initial("bottom_moment", ker.moment[-1])
    heights = np.full((n_out, 2, bsz), np.nan)
    heights[0] = ker.z[::n].imag
    record_lateral = settings.record_lateral
    lateral = np.full((n_lat if record_lateral else 0, n + 1, bsz), np.nan)
    if record_lateral:
        lateral[0] = ker.z.real
    chunk_steps = chunk_intervals * k_out
    buf = np.empty((chunk_steps, 4, bsz))
    if clamps is not None:
        assert reference_pull is not None
        # leapfrog of m delta'' + Z delta' + k delta = s dP (s = -1 top, +1 bottom), the dashpot
        # on the lagged velocity like the chain's: du_delta = (s dP - k delta - Z u/dt) dt^2 / m
        k_c, z_c = clamps.stiffness_n_m, clamps.impedance_n_s_m
        m_c = np.maximum(clamps.mass_kg, 4.0 * z_c * dt)
        c_p_all = np.array([[-1.0], [1.0]]) * dt * dt / m_c
        c_k_all = k_c * dt * dt / m_c
        c_z_all = z_c * dt / m_c
        pull_static = -ker.fpad[1 : n + 1 : n - 1].imag.copy()
        ref_static = reference_pull(-1, 1, bsz)[0]
        delta_all = np.zeros((2, bsz))
        udelta_all = np.zeros((2, bsz))
    step, out, active = 0, 1, bsz
    while step < total:
        now = int(np.count_nonzero(steps > step))
        if now < active:
            ker, active = ker.first(now), now
        if clamps is not None:
            assert reference_pull is not None
            pref = reference_pull(step, min(chunk_steps, total - step), active)
            pref += (pull_static - ref_static)[None, :, :active]
            delta = np.ascontiguousarray(delta_all[:, :active])
            udelta = np.ascontiguousarray(udelta_all[:, :active])
            c_p, c_k, c_z = c_p_all[:, :active].copy(), c_k_all[:, :active].copy(), c_z_all[:, :active].copy()
            pull = np.empty((2, active))
            tmp = np.empty((2, active))
            y_new = np.empty((2, active))
            fp_ends = ker.fpad[1 : n + 1 : n - 1]
        z, u, du = ker.z, ker.u, ker.du
        zi, ui = z[1:-1], u[1:-1]
        zend, uend = z[::n], u[::n]
        tens_ends, mom_ends = ker.tension[:: n - 1], ker.moment[::n]
        forces, drag, drag_every = ker._forces, ker._drag, ker.drag_every
        bt, bm = buf[:, 0:2, :active], buf[:, 2:4, :active]
        count = min(chunk_steps, total - step)
        ze, ue = end_motion(step, count, active)
        for j in range(count):
            # leapfrog: u_{k+1/2} = u_{k-1/2} + du(z_k, u_{k-1/2}); z_{k+1} = z_k + u_{k+1/2}
            np.add(ui, du, out=ui)
            np.add(zi, ui, out=zi)
            if clamps is None:
                np.copyto(zend, ze[j])
                np.copyto(uend, ue[j])
                forces()
            else:
                np.add(ze[j].imag, delta, out=y_new)
                np.subtract(y_new, zend.imag, out=uend.imag)
                np.copyto(zend.imag, y_new)
                forces()
                np.negative(fp_ends.imag, out=pull)
                np.subtract(pull, pref[j], out=pull)
                np.multiply(pull, c_p, out=pull)
                np.multiply(delta, c_k, out=tmp)
                np.subtract(pull, tmp, out=pull)
                np.multiply(udelta, c_z, out=tmp)
                np.subtract(pull, tmp, out=pull)
                np.add(udelta, pull, out=udelta)
                np.add(delta, udelta, out=delta)
            if (step + j) % drag_every == 0:
                drag()
            np.copyto(bt[j], tens_ends)
            np.copyto(bm[j], mom_ends)
            if (j + 1) % k_out == 0:
                o = out + j // k_out
                heights[o, :, :active] = zend.imag
                if record_lateral and o % k_lat == 0:
                    lateral[o // k_lat, :, :active] = z.real
        for i, name in enumerate(names):
            rec.reduce(name, out, buf[:count, i], active)
        if clamps is not None:
            delta_all[:, :active] = delta
            udelta_all[:, :active] = udelta
        out += count // k_out
        step += count
        if progress is not None:
            progress(float(np.minimum(steps, step).sum() / steps.sum()))
    n_samples = n_int_k + 1
    for name in names:
        for b in range(bsz):
            rec.values[name][n_samples[b] :, b] = np.nan
            rec.extremes[name][n_samples[b] :, :, b] = np.nan
    return _assemble(
        chain,
        rec,
        heights,
        lateral,
        k_out,
        k_lat,
        n_out,
        n_lat,
        dt,
        steps,
        start_time_s,
        static_t,
        dropper_index,
        time.perf_counter() - t_wall,
    )


def _assemble(
    chain: Chain,
    rec: _Recorder,
    heights: FloatArray,
    lateral: FloatArray,
    k_out: int,
    k_lat: int,
    n_out: int,
    n_lat: int,
    dt: float,
    n_steps: IntArray,
    start_time_s: npt.ArrayLike,
    static_t: FloatArray,
    dropper_index: npt.ArrayLike | None,
    wall: float,
    extra: dict[str, object] | None = None,
) -> DropperResult:
    bsz = chain.n_droppers
    t_local = np.arange(n_out) * (k_out * dt)
    start = np.broadcast_to(np.asarray(start_time_s, dtype=float), (bsz,))
    time_s = start[:, None] + t_local[None, :]
    lat_t = start[:, None] + (np.arange(n_lat) * k_lat * k_out * dt)[None, :]
    names = ("top_force", "bottom_force", "top_moment", "bottom_moment")
    v = {k: rec.values[k].T.copy() for k in names}
    ex = {k: np.transpose(rec.extremes[k], (2, 0, 1)).copy() for k in names}
    kwargs: dict[str, object] = {
        "time_s": time_s,
        "top_force_n": v["top_force"],
        "bottom_force_n": v["bottom_force"],
        "top_moment_nm": v["top_moment"],
        "bottom_moment_nm": v["bottom_moment"],
        "top_force_extremes_n": ex["top_force"],
        "bottom_force_extremes_n": ex["bottom_force"],
        "top_moment_extremes_nm": ex["top_moment"],
        "bottom_moment_extremes_nm": ex["bottom_moment"],
        "top_height_m": heights[:, 0].T.copy(),
        "bottom_height_m": heights[:, 1].T.copy(),
        "lateral_time_s": lat_t if lateral.shape[0] else np.empty((bsz, 0)),
        "lateral_m": np.transpose(lateral, (2, 0, 1)).copy(),
        "node_arc_m": chain.node_arc_m.copy(),
        "length_m": chain.length_m.copy(),
        "static_top_force_n": static_t[0].copy(),
        "static_bottom_force_n": static_t[1].copy(),
        "time_step_s": np.full(bsz, dt),
        "n_steps": np.asarray(n_steps, dtype=np.int64),
        "n_samples": np.asarray(n_steps, dtype=np.int64) // k_out + 1,
        "n_segments": chain.n,
        "dropper_index": np.arange(bsz) if dropper_index is None else np.asarray(dropper_index),
        "wall_s": wall,
    }
    if extra:
        kwargs.update(extra)
    return DropperResult(**kwargs)  # type: ignore[arg-type]


__all__ = [
    "PAPER_EI_NM2",
    "PAPER_FITTING_STIFFNESS_NM_RAD",
    "Chain",
    "ChainKernel",
    "ChainSettings",
    "ClampCompliance",
    "DropperResult",
    "DropperWire",
    "bow_segment_angles",
    "end_hinge_stiffness",
    "output_layout",
    "run_prescribed",
    "stable_time_step",
]
