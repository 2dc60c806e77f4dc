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
buckles sideways at about the clamped Euler load 4 pi^2 EI / L^2 (0.78 N for 1.07 m: the end
fittings' springs hold its ends nearly clamped; docs/dropper.md), and snaps
taut through its axial springs, so the snap load is bounded by the axial wave impedance.

Positions are complex numbers x + i y; a segment angle has the gradient i / conj(d), so the
force that segment s exerts on its top node is F_s = (T_s l_s + i (M_s - M_{s+1})) / conj(d_s)
(T: tension, M: hinge moments).

Integrator: explicit central differences (leapfrog, symplectic, second order) at each chain's
own stability limit (:func:`stable_time_step`); the docs say why.

Modules: :mod:`models.dropper_wire` (the wire's parameters and the bow geometry),
:mod:`models.dropper_chain` (a chain's segments, hinges, statics and stable step),
:mod:`models.dropper_kernel` (the compiled time stepping of one chain); here the results, the
clamp model and the drivers that step one chain after another (line mode in
:mod:`models.dropper_line`, the drop rig in :mod:`models.dropper_rig`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .dropper_chain import Chain, ChainSettings, stable_time_step
from .dropper_kernel import WORK, chain_drag, chain_forces, work_arrays
from .dropper_wire import (
    MAX_BOW_RATIO,
    PAPER_EI_NM2,
    PAPER_FITTING_STIFFNESS_NM_RAD,
    ComplexArray,
    DropperWire,
    FloatArray,
    IntArray,
    bow_segment_angles,
    end_hinge_stiffness,
)
from .line import GRAVITY_M_S2, require

DRAG_INTERVAL_S = 2.5e-4
"""Air drag is applied as an impulse about this often (a hundredth of a sideways period or less)."""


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
    """(n_droppers, n_out) absolute time of each sample; the grid runs on past a dropper's
    ``n_samples``, where its samples are NaN."""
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
    """(n_droppers, n_lateral) time of each sideways sample; NaN past a dropper's own samples (a
    batch is as wide as its longest window), as in ``lateral_m``."""
    lateral_m: FloatArray
    """(n_droppers, n_lateral, n_segments + 1) sideways displacement of every node."""
    node_arc_m: FloatArray
    """(n_droppers, n_segments + 1) unstretched arc length of every node from the top."""
    length_m: FloatArray
    static_top_force_n: FloatArray
    static_bottom_force_n: FloatArray
    time_step_s: FloatArray
    """(n_droppers,) integration step of each dropper (its own stability limit)."""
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


# --------------------------------------------------------------------------------------------
# One chain's parameters for the compiled kernel


@dataclass(frozen=True)
class KernelParameters:
    """What :mod:`models.dropper_kernel` needs of chain ``b`` of a batch at step ``dt``."""

    l0: float
    k_seg: float
    k_hinge: FloatArray
    q0r: FloatArray
    q0i: FloatArray
    """exp(-i phi0) = q0r + i q0i: the hinges' stress-free turning angles."""
    cm: float
    """dt^2 / m of an interior node."""
    g_dt2: float
    ca: float
    """tau_a / dt."""
    cb: float
    drag_dt: float
    """-(C_d rho d / 2) / 8 / m times the steps between drag impulses (:func:`chain_drag`)."""
    drag_every: int

    @classmethod
    def of(cls, chain: Chain, b: int, dt: float) -> KernelParameters:
        wire = chain.wire
        drag_every = max(1, round(DRAG_INTERVAL_S / dt))
        m_seg = float(chain.m_seg[b])
        return cls(
            l0=float(chain.l0[b]),
            k_seg=float(chain.k_seg[b]),
            k_hinge=np.ascontiguousarray(chain.hinge_stiffness[b]),
            q0r=np.ascontiguousarray(np.cos(chain.rest_turn[b])),
            q0i=np.ascontiguousarray(-np.sin(chain.rest_turn[b])),
            cm=dt * dt / m_seg,
            g_dt2=-GRAVITY_M_S2 * dt * dt,
            ca=wire.axial_retardation_s / dt,
            cb=wire.bending_retardation_s / dt,
            drag_dt=-wire.drag_n_s2_m3 / 8.0 / m_seg * drag_every,
            drag_every=drag_every,
        )

    def args(self) -> tuple[float, float, FloatArray, FloatArray, FloatArray, float, float, float, float, float, int]:
        """The kernel's chain arguments, in its order."""
        return (
            self.l0, self.k_seg, self.k_hinge, self.q0r, self.q0i, self.cm, self.g_dt2, self.ca, self.cb,
            self.drag_dt, self.drag_every,
        )  # fmt: skip


class ChainKernel:
    """The compiled force evaluation on a batch of chains, one at a time (tests and tools).

    State ``z``, ``u`` (= v dt at the half step before) in statics layout (n_droppers, n + 1);
    :meth:`forces` fills ``du`` (the interior nodes' velocity increment times dt, columns
    1..n-1), ``tension`` (n_droppers, n) and ``moment`` (n_droppers, n + 1) exactly as the time
    loops of :mod:`models.dropper_kernel` do (the same functions, incremental angles included).
    """

    def __init__(self, chain: Chain, dt: float) -> None:
        self.chain, self.dt = chain, dt
        bsz, n = chain.n_droppers, chain.n
        self.n = n
        self.params = [KernelParameters.of(chain, b, dt) for b in range(bsz)]
        self.z = np.zeros((bsz, n + 1), dtype=complex)
        self.u = np.zeros((bsz, n + 1), dtype=complex)
        self.du = np.zeros((bsz, n + 1), dtype=complex)
        self.tension = np.zeros((bsz, n))
        self.moment = np.zeros((bsz, n + 1))
        self._work = [work_arrays(n) for _ in range(bsz)]
        self._first = True
        self.g_dt2 = -GRAVITY_M_S2 * dt * dt
        self.drag_every = self.params[0].drag_every

    def set_state(self, z: ComplexArray, u: ComplexArray | None = None) -> None:
        self.z[:] = z
        self.u[:] = 0.0 if u is None else u
        self._first = True

    def forces(self) -> None:
        dux, duy = np.zeros(self.n + 1), np.zeros(self.n + 1)
        for b, p in enumerate(self.params):
            zx, zy = self.z[b].real.copy(), self.z[b].imag.copy()
            ux, uy = self.u[b].real.copy(), self.u[b].imag.copy()
            dx, dy, il, il2, th, fx, fy, wr, wi, phi, _, _ = self._work[b]
            chain_forces(
                zx, zy, ux, uy, p.l0, p.k_seg, p.k_hinge, p.q0r, p.q0i, p.cm, p.g_dt2, p.ca, p.cb,
                dx, dy, il, il2, th, fx, fy, wr, wi, phi, self.moment[b], self.tension[b], dux, duy, self._first,
            )  # fmt: skip
            self.du[b] = dux + 1j * duy
        self._first = False

    def drag_impulse(self) -> None:
        """Add ``drag_every`` steps of air drag to the interior velocities (after forces())."""
        for b, p in enumerate(self.params):
            ux, uy = self.u[b].real.copy(), self.u[b].imag.copy()
            w = dict(zip(WORK, self._work[b], strict=True))
            chain_drag(ux, uy, w["dx"], w["dy"], w["il2"], w["px"], w["py"], p.drag_dt)
            self.u[b] = ux + 1j * uy

    def angles_rad(self) -> FloatArray:
        """(n_droppers, n + 1): the hinges' turning angles as the stepping tracks them."""
        return np.array([w[WORK.index("phi")][: self.n + 1] for w in self._work])


def output_layout(dt: float, n_steps: int, settings: ChainSettings) -> tuple[int, int, int, int]:
    """(k_out, n_out, k_lat (in output samples), n_lat); n_steps is rounded up to k_out."""
    k_out = max(1, round(settings.output_step_s / dt))
    n_int = -(-n_steps // k_out)
    k_lat = max(1, round(settings.lateral_step_s / (k_out * dt)))
    n_out = n_int + 1
    n_lat = (n_out - 1) // k_lat + 1
    return k_out, n_out, k_lat, n_lat


def own_time_step(chain: Chain, settings: ChainSettings) -> FloatArray:
    """Each chain's step: its own stability limit times the safety factor, rounded down so that
    the output step is a whole number of steps (so chains with different steps share one output
    grid), or ``settings.time_step_s`` where it is given (refused above a chain's limit)."""
    limit = chain.stable_time_step()
    if settings.time_step_s is not None:
        require(
            bool(np.all(settings.time_step_s <= limit)),
            "time_step_s",
            f"{settings.time_step_s:.3e} s exceeds the stability limit {float(limit.min()):.3e} s of a chain",
        )
        return np.full(chain.n_droppers, float(settings.time_step_s))
    out = settings.output_step_s
    return out / np.ceil(out / (settings.safety_factor * limit))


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


@dataclass(frozen=True)
class ChainHistory:
    """What one chain's run records (before it is put into a :class:`DropperResult`)."""

    values: FloatArray
    """(n_out, q): the last value of every output interval (q: top force, bottom force, top
    moment, bottom moment[, sensor force])."""
    extremes: FloatArray
    """(n_out, 2, q): the interval's two extremes in the order they occurred."""
    heights: FloatArray
    """(n_out, 2): the two end nodes."""
    lateral: FloatArray
    """(n_lat, n + 1)."""
    static_force_n: FloatArray
    """(2,): the end forces of the initial state."""
    time_step_s: float
    n_steps: int
    k_out: int
    k_lat: int


RECORDED = ("top_force", "bottom_force", "top_moment", "bottom_moment")


def assemble(
    chain_lengths_m: FloatArray,
    node_arc_m: FloatArray,
    n_segments: int,
    runs: list[ChainHistory],
    start_time_s: npt.ArrayLike,
    dropper_index: npt.ArrayLike,
    wall_s: float,
    **extra: object,
) -> DropperResult:
    """Chains' histories (one output step, their own steps and windows) as one result; samples
    past a chain's window are NaN (``n_samples`` counts the valid ones)."""
    bsz = len(runs)
    n_out = max(r.values.shape[0] for r in runs)
    n_lat = max(r.lateral.shape[0] for r in runs)
    out_step = runs[0].k_out * runs[0].time_step_s
    start = np.broadcast_to(np.asarray(start_time_s, dtype=float), (bsz,))
    values = np.full((len(RECORDED), bsz, n_out), np.nan)
    extremes = np.full((len(RECORDED), bsz, n_out, 2), np.nan)
    heights = np.full((2, bsz, n_out), np.nan)
    lateral = np.full((bsz, n_lat, n_segments + 1), np.nan)
    lat_t = np.full((bsz, n_lat), np.nan)
    for b, r in enumerate(runs):
        k = r.values.shape[0]
        values[:, b, :k] = r.values[:, : len(RECORDED)].T
        extremes[:, b, :k] = np.transpose(r.extremes[:, :, : len(RECORDED)], (2, 0, 1))
        heights[:, b, :k] = r.heights.T
        k_lat = r.lateral.shape[0]
        lateral[b, :k_lat] = r.lateral
        lat_t[b, :k_lat] = start[b] + np.arange(k_lat) * r.k_lat * out_step  # NaN past them, as lateral
    time_s = start[:, None] + np.arange(n_out)[None, :] * out_step
    n_samples = np.array([r.values.shape[0] for r in runs], dtype=np.int64)
    return DropperResult(
        time_s=time_s,
        top_force_n=values[0],
        bottom_force_n=values[1],
        top_moment_nm=values[2],
        bottom_moment_nm=values[3],
        top_force_extremes_n=extremes[0],
        bottom_force_extremes_n=extremes[1],
        top_moment_extremes_nm=extremes[2],
        bottom_moment_extremes_nm=extremes[3],
        top_height_m=heights[0],
        bottom_height_m=heights[1],
        lateral_time_s=lat_t if n_lat else np.empty((bsz, 0)),
        lateral_m=lateral,
        node_arc_m=np.asarray(node_arc_m, dtype=float),
        length_m=np.asarray(chain_lengths_m, dtype=float),
        static_top_force_n=np.array([r.static_force_n[0] for r in runs]),
        static_bottom_force_n=np.array([r.static_force_n[1] for r in runs]),
        time_step_s=np.array([r.time_step_s for r in runs]),
        n_steps=np.array([r.n_steps for r in runs], dtype=np.int64),
        n_samples=n_samples,
        n_segments=n_segments,
        dropper_index=np.asarray(dropper_index, dtype=np.int64),
        wall_s=wall_s,
        **extra,  # type: ignore[arg-type]
    )


__all__ = [
    "MAX_BOW_RATIO",
    "PAPER_EI_NM2",
    "PAPER_FITTING_STIFFNESS_NM_RAD",
    "Chain",
    "ChainHistory",
    "ChainKernel",
    "ChainSettings",
    "ClampCompliance",
    "DropperResult",
    "DropperWire",
    "KernelParameters",
    "assemble",
    "bow_segment_angles",
    "end_hinge_stiffness",
    "output_layout",
    "own_time_step",
    "stable_time_step",
]
