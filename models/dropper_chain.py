"""The multibody dropper's chain: parameters per segment and hinge, statics, stable step.

A batch of dropper chains sharing a wire and a segment count (``Chain``): segment and hinge
stiffnesses, node masses and the rest shape; the elastic state, potential energy and internal
force of given positions; static equilibrium by Newton's method on the potential energy. The
time stepping is :mod:`models.dropper_kernel`; the model is described in :mod:`models.dropper`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .dropper_wire import (
    ComplexArray,
    DropperWire,
    FloatArray,
    _require_int,
    _slack_segment_angles,
    bow_segment_angles,
    end_hinge_stiffness,
)
from .line import GRAVITY_M_S2, require, require_finite, require_positive

MAX_SEGMENTS = 1000
"""Most segments of one chain (its explicit part steps at a time step that falls as 1 / n^2)."""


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
        require(
            self.n_segments <= MAX_SEGMENTS,
            "n_segments",
            f"must be at most {MAX_SEGMENTS} (120 converges the end moments), got {self.n_segments}",
        )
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

        # tolerance per chain: its load, and the round-off floor of its residual (spring forces
        # are differences of k_seg * positions); a converged chain is left as it is, so each
        # chain's result is the same whatever batch it is solved in
        size = np.max(np.abs(z), axis=1)
        scale = np.maximum(np.maximum(load, 1.0), 100.0 * np.finfo(float).eps * self.k_seg * size / tol_n)
        energy = total(z)
        for _ in range(max_iterations):
            g = grad(z)[:, fi]
            active = np.max(np.abs(g), axis=1) >= tol_n * scale
            if not active.any():
                return z
            h = self._hessian(z)[:, fi][:, :, fi]
            w, v = np.linalg.eigh(h)
            floor = 1e-10 * np.max(np.abs(w), axis=1, keepdims=True)
            w = np.maximum(np.abs(w), floor)
            step = -np.einsum("bij,bj->bi", v, np.einsum("bji,bj->bi", v, g) / w)
            step[~active] = 0.0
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
            z = np.where(active[:, None], trial, z)
            energy = np.where(active, e_trial, energy)
        g = grad(z)[:, fi]
        raise RuntimeError(f"static equilibrium did not converge: residual {np.max(np.abs(g)):.3e} N")


__all__ = ["Chain", "ChainSettings", "stable_time_step"]
