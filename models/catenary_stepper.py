"""The catenary's stepper: the model laid out for the compiled step (:mod:`models.catenary_kernel`).

:class:`_Stepper` builds, once per model and step, what every run on them shares: the
effective matrix S of generalized-alpha with every dropper taut and its banded factor, the
mass matrix's band, the droppers' S^-1 a_j on windows of the band and G = A^T S^-1 A, the
contact elements' table (their S^-1 columns and projections, built per run for the elements
it touches), the pantographs' matrices; then drives the kernel over chunks of steps, moving
the stepping window's block (:meth:`_Stepper.window_block`) and keeping the record
(:class:`StepRecord`: each recorded DOF only while the block holds it). The pantographs'
statics (their equilibrium against a fixed wire, the start of a pantograph that comes onto
the wire) are here too. The public entry point is :func:`models.dynamics.simulate`.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.linalg import lapack

from .catenary import CatenaryModel
from .catenary_kernel import run_steps
from .fe import CW, MW, FloatArray, IntArray, beam_element_matrices, dof, hermite_shape
from .integrators import GeneralizedAlpha
from .pantograph import Train
from .records import SteppedRows, start_offsets

if TYPE_CHECKING:
    from .dynamics import SimulationSettings


EDGE_IMPEDANCE_SCALE = 1.0
"""The window edges' dashpots in units of the wire's impedance sqrt(T rho) (1: no reflection;
other values only to test the reflection coefficient (1 - s) / (1 + s) of a string)."""

BANDWIDTH = 5
"""Half-bandwidth of the interleaved DOF numbering (:mod:`models.fe`): w_i to theta_(i+1)."""


def _upper_band(matrix: sp.spmatrix) -> tuple[FloatArray, int]:
    """LAPACK upper band storage of a symmetric sparse matrix.

    ab[kd + i - j, j] = A[i, j] for i <= j.
    """
    coo = sp.triu(matrix).tocoo()
    kd = max(int(np.max(coo.col - coo.row)), BANDWIDTH)
    ab = np.zeros((kd + 1, matrix.shape[0]))
    ab[kd + coo.row - coo.col, coo.col] = coo.data
    return ab, kd


ROUND_OFF = 1e-17
"""Relative size below which a column entry of S^-1 is dropped (below double round-off)."""


def _on_droppers(
    cols: FloatArray, lo: int, mw: IntArray, cw: IntArray, sorted_clamps: bool = False
) -> tuple[int, FloatArray]:
    """A^T applied to columns of S^-1 given on the free DOFs [lo, lo + len): (first, rows), the rows
    of the droppers first .. first + len(rows) with a clamp on the window (the others are zero).
    ``sorted_clamps``: mw and cw both ascend, so the droppers near are found by bisection, not
    by a pass over every dropper of the line (the same range)."""
    hi = lo + cols.shape[0]
    if sorted_clamps:
        ranges = [(int(a), int(b)) for a, b in (np.searchsorted(mw, (lo, hi)), np.searchsorted(cw, (lo, hi))) if b > a]
        first, stop = (min(a for a, _ in ranges), max(b for _, b in ranges)) if ranges else (0, 0)
    else:
        near = np.flatnonzero(((mw >= lo) & (mw < hi)) | ((cw >= lo) & (cw < hi)))
        first, stop = (int(near.min()), int(near.max()) + 1) if near.size else (0, 0)
    out = np.zeros((stop - first, cols.shape[1]))
    for target, sign in ((mw[first:stop], 1.0), (cw[first:stop], -1.0)):
        inside = (target >= lo) & (target < hi)
        out[inside] += sign * cols[target[inside] - lo]
    return first, out


def _window(column: FloatArray) -> tuple[int, int]:
    """Smallest index range holding every entry above ROUND_OFF times the column's peak."""
    big = np.flatnonzero(np.abs(column) > ROUND_OFF * np.abs(column).max())
    return int(big[0]), int(big[-1]) + 1


def _pantograph_static(train: Train, p: int, lam: float, head_height_m: float, k_c: float) -> FloatArray:
    """Pantograph DOFs in equilibrium with contact force ``lam``, head at the given height."""
    panto = train.pantographs[p]
    k = np.asarray(panto.stiffnesses_n_m)
    f0 = panto.static_force_n
    u = np.empty(panto.n_masses)
    u[0] = head_height_m - f0 / k_c
    for i in range(panto.n_masses - 1):
        u[i + 1] = u[i] + (lam - f0) / k[i]
    return u


def _pantograph_equilibrium(
    train: Train, p: int, wc: float, k_c: float, speed: float
) -> tuple[float, FloatArray, float]:
    """Pantograph p in static equilibrium against a fixed wire at height ``wc``.

    Returns the contact force, the pantograph's DOFs and the constant force on its lowest mass
    that sets its springs' reference (0 unless ``force_reference == "start"``). The default
    conventions take the closed forms (:func:`_static_contact_force`, :func:`_pantograph_static`);
    the others solve the chain's equilibrium K u = f + r e_N - lam e_0, with the contact law
    lam = f0 + k_c (u_0 - wc) (the reference-state preload, see :mod:`models.pantograph`).
    """
    panto = train.pantographs[p]
    if panto.default_conventions:
        lam = _static_contact_force(train, p, wc, k_c, speed)
        return lam, _pantograph_static(train, p, lam, wc + lam / k_c, k_c), 0.0
    n = panto.n_masses
    kp = panto.matrices()[2]
    f0 = panto.static_force_n
    f_up = panto.uplift_force_n(speed)
    f = (f_up - f0) * panto.aero_fractions()
    f[0] += f0
    if panto.force_reference == "start":
        # the contact force is the uplift force; unknowns u_1..u_(N-1) and r
        lam = f_up
        u0 = wc + (lam - f0) / k_c
        a = np.zeros((n, n))
        a[:, : n - 1] = kp[:, 1:]
        a[-1, -1] = -1.0
        rhs = f - kp[:, 0] * u0
        rhs[0] -= lam
        sol = np.linalg.solve(a, rhs)
        return lam, np.concatenate([[u0], sol[:-1]]), float(sol[-1])
    a = np.zeros((n + 1, n + 1))
    a[:n, :n] = kp
    a[0, n] = 1.0
    a[n, 0] = -k_c
    a[n, n] = 1.0
    sol = np.linalg.solve(a, np.concatenate([f, [f0 - k_c * wc]]))
    if sol[n] >= 0.0:
        return float(sol[n]), np.asarray(sol[:n], dtype=np.float64), 0.0
    return 0.0, np.asarray(np.linalg.lstsq(kp, f, rcond=None)[0], dtype=np.float64), 0.0  # off the wire


_SHARED: dict[tuple[int, float, float], tuple[CatenaryModel, dict[str, object]]] = {}
"""What :class:`_Stepper` shares between runs on one model at one step (in this process)."""


class _Stepper:
    """Generalized-alpha stepping of the catenary and pantographs (module docstring).

    Per step (:func:`models.catenary_kernel.run_steps`): the right-hand side, one banded
    solve, the local problem, the corrections on their windows, and [x; v; a; q; p]_{n+1} =
    combined @ [x_{n+1}; x; v; a]_n.
    """

    def __init__(self, model: CatenaryModel, train: Train, settings: SimulationSettings) -> None:
        self.model, self.train = model, train
        self.k_c = settings.contact_stiffness_n_m
        self.speed = train.speed_m_s
        key = (id(model), settings.time_step_s, settings.spectral_radius)
        cached = _SHARED.get(key)
        if cached is None or cached[0] is not model:
            self._linear(model, settings)
            shared = {k: v for k, v in self.__dict__.items() if k not in ("model", "train", "k_c", "speed")}
            _SHARED[key] = (model, shared)
            while len(_SHARED) > 4:  # a few lines at a time (a study's variants)
                _SHARED.pop(next(iter(_SHARED)))
        else:
            self.__dict__.update(cached[1])
        self._pantographs(train)

    def _linear(self, model: CatenaryModel, settings: SimulationSettings) -> None:
        """Everything that depends on the model and the step only (shared by every train that
        runs on the model: the ensemble members of a traffic type differ in speed and forces)."""
        ga = GeneralizedAlpha(settings.spectral_radius)
        dt = settings.time_step_s
        am, af, beta, gamma = ga.alpha_m, ga.alpha_f, ga.beta, ga.gamma
        self.af, self.gf = af, 1.0 - af
        c_m, c_c, c_k = ga.coefficients(dt)
        self.k_d = k_d = model.dropper_stiffness_n_m
        nf, nd = model.free.size, model.dropper_mw.size
        mw, cw = model.dropper_mw, model.dropper_cw
        a_mat = sp.csr_matrix(
            (
                np.concatenate([np.ones(nd), -np.ones(nd)]),
                (np.concatenate([mw, cw]), np.tile(np.arange(nd), 2)),
            ),
            shape=(nf, nd),
        )
        s_mat = c_m * model.mass + c_c * model.damping + c_k * (model.stiffness + k_d * (a_mat @ a_mat.T))
        self.c_dd = c_dd = model.dropper_damping_n_s_m
        if c_dd != 0.0:  # the droppers' share of the Rayleigh term (Line.rayleigh_beta_on)
            s_mat = s_mat + c_c * c_dd * (a_mat @ a_mat.T)
        self.band, kd = _upper_band(s_mat)
        # the compiled passes are written out for this band (and M's); a wider one (stitch wires)
        # takes their plain-loop form
        expected = BANDWIDTH if model.mesh.dofs_per_node == 4 else BANDWIDTH + 1
        if kd != expected:
            raise RuntimeError(f"the effective matrix has half-bandwidth {kd}, the stepper handles {expected}")
        factor, info = lapack.dpbtrf(self.band)
        self.factor = np.asfortranarray(factor)  # leading blocks [:, :m] are then contiguous
        if info != 0:
            raise RuntimeError(f"the effective matrix is not positive definite (dpbtrf info={info})")
        # S = U^T U = V^T D^2 V (U = D V, V unit upper): the compiled solve reads V by rows of
        # V^T and of V, and 1 / D^2, so that no division sits on the recurrence
        diag = factor[kd]
        self.v_upper = np.zeros((kd, nf))  # v_upper[r, i] = V[i, i + 1 + r]
        for d in range(1, kd + 1):
            self.v_upper[d - 1, : nf - d] = factor[kd - d, d:] / diag[: nf - d]
        self.scale = 1.0 / diag**2
        self.n_elements = model.mesh.n_nodes - 1
        # the droppers near a window found by bisection (:func:`_on_droppers`) where clamps ascend
        self.clamps_ascend = bool(np.all(np.diff(mw) >= 0) and np.all(np.diff(cw) >= 0))
        self.g_mat, self.d_lo, self.d_hi, self.d_values = self.dropper_columns(mw, cw)
        self.d_off = start_offsets(self.d_hi - self.d_lo)

        line = model.line
        ar, br = line.rayleigh_alpha_1_s, line.rayleigh_beta_s
        dashpot = (model.damping - ar * model.mass - br * model.stiffness).tocsr()
        dashpot.eliminate_zeros()
        c1, c2 = dt * dt * (0.5 - beta), dt * (1.0 - gamma)
        # rows over [x, v, a]: x~ = x + dt v + c1 a, v~ = v + c2 a, w = c_C x~ - gf v~ - af v
        xt, vt = np.array([1.0, dt, c1]), np.array([0.0, 1.0, c2])
        w = c_c * xt - self.gf * vt - af * np.array([0.0, 1.0, 0.0])
        p_mass = c_m * xt - am * np.array([0.0, 0.0, 1.0])
        p_stiff = -af * np.array([1.0, 0.0, 0.0])
        # RHS = M P_m + K P_k + D P_d (+ the one-sided terms), P_. = coef_. @ [x, v, a]. With
        # S = (c_M + c_C alpha) M + (c_K + c_C beta) K + c_C D + c_K K_d, K P_k is S P_k minus
        # the rest: S^-1 RHS = gamma_k P_k + S^-1 (M q + D q_d - gamma_k c_K K_d P_k + ...),
        # gamma_k = 1 / (c_K + c_C beta); only the (narrower) mass matrix is multiplied per step.
        coef_m, coef_k = p_mass + ar * w, p_stiff + br * w
        self.gamma_k = gamma_k = 1.0 / (c_k + c_c * br)
        q_coef = coef_m - gamma_k * (c_m + c_c * ar) * coef_k
        self.dash_coef = w - gamma_k * c_c * coef_k
        # with dropper damping C_d = c_dd A A^T: S gains c_C C_d, the RHS C_d (w . [x, v, a]); both
        # enter per dropper as c_dd A^T (dash_coef . [x, v, a]), the dashpots' form
        self.c_kd = -gamma_k * c_k * k_d
        dash_diag = dashpot.diagonal()
        self.dash_idx = np.flatnonzero(dash_diag).astype(np.int64)
        self.dash_val = dash_diag[self.dash_idx]
        self.rhs_coefs = np.array([q_coef, coef_k])
        mc = model.mass.tocoo()
        upper = mc.col >= mc.row
        km = max(int(np.max(mc.col[upper] - mc.row[upper])), BANDWIDTH)
        self.m_upper = np.zeros((km + 1, nf))  # m_upper[o, j] = M[j, j + o] (M is symmetric)
        self.m_upper[mc.col[upper] - mc.row[upper], mc.row[upper]] = mc.data[upper]
        self.const = model.constant_force_n - self.gf * k_d * (a_mat @ model.dropper_rest_elongation_m)
        ib, gdt = 1.0 / (beta * dt * dt), gamma * dt
        # [x; v; a]_{n+1} = U @ [x_{n+1}; x; v; a]_n
        self.update = np.array(
            [
                [1.0, 0.0, 0.0, 0.0],
                [gdt * ib, -gdt * ib, 1.0 - gdt * ib * dt, c2 - gdt * ib * c1],
                [ib, -ib, -ib * dt, -ib * c1],
            ]
        )
        self.pantograph_rows = (c_m, c_c, c_k, p_mass, w, p_stiff)
        self.tables: dict[bytes, _PackedTable] = {}

    def _pantographs(self, train: Train) -> None:
        """Pantographs: u_free = T @ [u; u'; u''].ravel() + t - af lam s0, u = u_free - gf lam s0,
        padded to the largest number of masses (zero rows and columns for the missing ones)."""
        c_m, c_c, c_k, p_mass, w, p_stiff = self.pantograph_rows
        n_p = len(train.pantographs)
        nm = max(p.n_masses for p in train.pantographs)
        self.p_tmat = np.zeros((n_p, nm, 3 * nm))
        self.p_tvec = np.zeros((n_p, nm))
        self.p_s0 = np.zeros((n_p, nm))
        self.p_g = np.zeros(n_p)
        self.p_inverse: list[FloatArray] = []
        self.p_force: list[FloatArray] = []
        for i, panto in enumerate(train.pantographs):
            k = panto.n_masses
            mp, cp, kp = panto.matrices()
            sp_inv = sla.inv(c_m * mp + c_c * cp + c_k * kp)
            for r in range(3):
                self.p_tmat[i, :k, r * nm : r * nm + k] = sp_inv @ (mp * p_mass[r] + cp * w[r] + kp * p_stiff[r])
            f = np.zeros(k)
            if panto.aero_location == "lowest_mass":
                f[-1] += panto.uplift_force_n(self.speed) - panto.static_force_n
            else:
                f += (panto.uplift_force_n(self.speed) - panto.static_force_n) * panto.aero_fractions()
            f[0] += panto.static_force_n
            self.p_tvec[i, :k] = sp_inv @ f
            self.p_inverse.append(sp_inv)
            self.p_force.append(f)
            self.p_s0[i, :k] = sp_inv[:, 0]
            self.p_g[i] = sp_inv[0, 0]
        self.head_offset = np.array([p.static_force_n / self.k_c for p in train.pantographs])

    def set_reference_force(self, p: int, force_n: float) -> None:
        """The constant force on pantograph p's lowest mass that sets its springs' reference."""
        f = self.p_force[p].copy()
        f[-1] += force_n
        self.p_tvec[p, : f.size] = self.p_inverse[p] @ f

    def inverse_columns(self, idx: IntArray, half_width: int = 128) -> tuple[int, FloatArray]:
        """Columns S^-1[:, idx] on a window of the band, exact to round-off: (window start, values).

        S is dominated by c_M M, so its inverse decays fast away from the diagonal (by about
        1e-15 over 16 nodes at a 1 ms step). The window is doubled until the columns at its
        edges fall below ROUND_OFF of their peak, so what is left out is below round-off.
        """
        n = self.band.shape[1]
        kd = self.band.shape[0] - 1
        while True:
            lo = max(0, int(idx.min()) - half_width)
            hi = min(n, int(idx.max()) + half_width + 1)
            sub = self.band[:, lo:hi].copy()
            for d in range(1, kd + 1):
                sub[kd - d, :d] = 0.0
            fac, info = lapack.dpbtrf(sub)
            if info != 0:
                raise RuntimeError(f"dpbtrf failed on a window (info={info})")
            rhs = np.zeros((hi - lo, idx.size))
            rhs[idx - lo, np.arange(idx.size)] = 1.0
            cols, info = lapack.dpbtrs(fac, rhs)
            peak = np.abs(cols).max(axis=0).min()
            edge = max(
                np.abs(cols[: 4 * kd]).max() if lo > 0 else 0.0,
                np.abs(cols[-4 * kd :]).max() if hi < n else 0.0,
            )
            if edge <= ROUND_OFF * peak or (lo == 0 and hi == n):
                return lo, cols
            half_width *= 2

    def dropper_columns(
        self, mw: IntArray, cw: IntArray, batch: int = 16
    ) -> tuple[FloatArray, IntArray, IntArray, FloatArray]:
        """The droppers' S^-1 a_j (a_j = e_mw - e_cw) on the windows where they are above round-off,
        and G = A^T S^-1 A (nd x nd): (G, window starts, window stops, the windows' values one
        after the other). Solved in batches of neighbours on a window of the band
        (:meth:`inverse_columns`), so the cost grows with the line, not with its square."""
        nd = mw.size
        g_mat = np.zeros((nd, nd))
        d_lo, d_hi = np.zeros(nd, dtype=np.int64), np.zeros(nd, dtype=np.int64)
        parts: list[FloatArray] = []
        for start in range(0, nd, batch):
            sel = np.arange(start, min(nd, start + batch))
            dofs = np.unique(np.concatenate([mw[sel], cw[sel]]))
            lo, cols = self.inverse_columns(dofs)
            z = cols[:, np.searchsorted(dofs, mw[sel])] - cols[:, np.searchsorted(dofs, cw[sel])]
            first, rows = _on_droppers(z, lo, mw, cw, self.clamps_ascend)  # A^T S^-1 a_j
            g_mat[first : first + rows.shape[0], sel] = rows
            for c, j in enumerate(sel.tolist()):
                wlo, whi = _window(z[:, c])
                d_lo[j], d_hi[j] = lo + wlo, lo + whi
                parts.append(z[wlo:whi, c])
        return g_mat, d_lo, d_hi, np.concatenate(parts) if parts else np.zeros(0)

    def element_table(self, elements: IntArray, batch: int = 32) -> _PackedTable:
        """Contact data of the given contact-wire elements (S^-1 columns of their free DOFs on
        the window where they are above round-off, their projections on the droppers and on
        their own DOFs), solved in batches of neighbours."""
        model = self.model
        mw, cw = model.dropper_mw, model.dropper_cw
        elements = np.unique(elements)
        rows = elements.size
        d = model.mesh.dof
        gdofs = np.stack([d(elements, CW, 0), d(elements, CW, 1), d(elements + 1, CW, 0), d(elements + 1, CW, 1)], 1)
        free = model.free
        pos = np.minimum(np.searchsorted(free, gdofs), free.size - 1)
        keep = free[pos] == gdofs
        k = keep.sum(axis=1).astype(np.int64)
        idx = np.zeros((rows, 4), dtype=np.int64)
        for r in range(rows):  # the free DOFs first, in their order
            idx[r, : k[r]] = pos[r][keep[r]]
        lo_all = np.zeros(rows, dtype=np.int64)
        hi_all = np.zeros(rows, dtype=np.int64)
        d_first = np.zeros(rows, dtype=np.int64)
        d_parts: list[FloatArray] = []
        local = np.zeros((rows, 4, 4))
        parts: list[FloatArray] = []
        for start in range(0, rows, batch):
            sel = np.arange(start, min(rows, start + batch))
            dofs = np.unique(np.concatenate([idx[r, : k[r]] for r in sel]))
            lo, cols = self.inverse_columns(dofs)
            # the batch's columns at once, (window, rows, 4), zero past a row's free DOFs, and each
            # row's window (:func:`_window` of its largest entry by DOF, for all rows together)
            valid = np.arange(4) < k[sel][:, None]
            batch_vals = np.where(valid, cols[:, np.searchsorted(dofs, np.where(valid, idx[sel], dofs[0]))], 0.0)
            size = np.abs(batch_vals).max(axis=2)
            big = size > ROUND_OFF * size.max(axis=0)
            w_lo, w_hi = big.argmax(axis=0), big.shape[0] - big[::-1].argmax(axis=0)
            for c, r in enumerate(sel.tolist()):
                wlo, whi = int(w_lo[c]), int(w_hi[c])
                vals = np.ascontiguousarray(batch_vals[wlo:whi, c])
                lo_all[r], hi_all[r] = lo + wlo, lo + whi
                parts.append(vals.ravel())
                first, dcols = _on_droppers(vals, int(lo_all[r]), mw, cw, self.clamps_ascend)  # A^T S^-1 c
                d_first[r] = first
                d_parts.append(dcols.ravel())
                own = idx[r, : k[r]]
                inside = (own >= lo_all[r]) & (own < hi_all[r])
                local[r, np.flatnonzero(inside)] = vals[own[inside] - lo_all[r]]
        sizes = np.array([p.size for p in parts], dtype=np.int64)
        off = start_offsets(sizes)
        row_of = np.full(self.n_elements, -1, dtype=np.int64)
        row_of[elements] = np.arange(rows)
        d_count = np.array([p.size // 4 for p in d_parts], dtype=np.int64)
        d_off = start_offsets(4 * d_count)
        return _PackedTable(
            row_of,
            keep,
            k,
            idx,
            lo_all,
            hi_all,
            off,
            np.concatenate(parts) if parts else np.zeros(0),
            d_first,
            d_count,
            d_off,
            np.concatenate(d_parts) if d_parts else np.zeros(0),
            local,
            mw.size,
        )

    def edge_node(self, x_m: float) -> int:
        """The window edge's node at or after x: the first node there that is neither a support
        nor an end (both wires' DOFs free), 0 before the wire's start, n_elements past its end."""
        mesh = self.model.mesh
        node = int(np.searchsorted(mesh.x_m, x_m))
        if node <= 1:
            return 0
        taken = set(mesh.support_nodes.tolist()) | set(mesh.end_nodes.tolist())
        while node < self.n_elements - 1 and (node in taken or node - 1 in taken or node + 1 in taken):
            node += 1
        return node if node < self.n_elements - 1 else self.n_elements

    def window_block(self, nodes: tuple[int, int], x0: FloatArray) -> _Block:
        """The block of free DOFs from node ``nodes[0]`` to ``nodes[1]`` (0 / n_elements: the wire's
        own end), each inner edge cut from the wire beyond: the edge element's share of S and M
        removed, its static pull (K_e x0) held as a constant force, and a dashpot sqrt(T rho) on
        each wire's displacement there (the impedance of a string: a wave leaving through the edge
        is not reflected)."""
        model, line = self.model, self.model.line
        mesh, nf = model.mesh, model.free.size
        lo, hi = self.block_dofs(nodes)
        kd = BANDWIDTH
        band = self.band[:, lo:hi].copy()
        for d in range(1, kd + 1):
            band[kd - d, :d] = 0.0
        m_upper = self.m_upper[:, lo:hi].copy()
        const = self.const.copy()
        c_m, c_c, c_k = self.pantograph_rows[:3]
        ar, br = line.rayleigh_alpha_1_s, line.rayleigh_beta_s
        x_all = model.expand(x0)
        dash_idx, dash_val = [self.dash_idx], [self.dash_val]
        cuts = []
        if lo > 0:
            cuts.append((nodes[0] - 1, slice(2, 4)))
        if hi < nf:
            cuts.append((nodes[1], slice(0, 2)))
        for element, half in cuts:
            h = mesh.x_m[element + 1 : element + 2] - mesh.x_m[element : element + 1]
            for wire, props in ((MW, line.messenger), (CW, line.contact)):
                ke, me = beam_element_matrices(
                    h, props.bending_stiffness_nm2, props.tension_n, props.mass_per_length_kg_m
                )
                ke, me = ke[0], me[0]
                s_e = (c_m + c_c * ar) * me + (c_k + c_c * br) * ke
                gdofs = np.array(
                    [dof(element, wire, 0), dof(element, wire, 1), dof(element + 1, wire, 0), dof(element + 1, wire, 1)]
                )
                local = gdofs[half]
                pos = model.to_free(local)
                const[pos] -= (ke @ x_all[gdofs])[half]
                for a in range(2):
                    for b in range(a, 2):
                        i, j = int(pos[a]) - lo, int(pos[b]) - lo  # i <= j (w before theta)
                        band[kd + i - j, j] -= s_e[half][:, half][a, b]
                        m_upper[j - i, i] -= me[half][:, half][a, b]
                impedance = EDGE_IMPEDANCE_SCALE * float(np.sqrt(props.tension_n * props.mass_per_length_kg_m))
                band[kd, int(pos[0]) - lo] += c_c * impedance
                dash_idx.append(pos[:1].astype(np.int64))
                dash_val.append(np.array([impedance]))
        factor, info = lapack.dpbtrf(band)
        if info != 0:
            raise RuntimeError(f"the window's effective matrix is not positive definite (dpbtrf info={info})")
        diag = factor[kd]
        n_w = hi - lo
        v_upper = np.zeros((kd, n_w))
        for d in range(1, kd + 1):
            v_upper[d - 1, : n_w - d] = factor[kd - d, d:] / diag[: n_w - d]
        idx = np.concatenate(dash_idx).astype(np.int64)
        val = np.concatenate(dash_val)
        order = np.argsort(idx, kind="stable")
        return _Block(lo, hi, v_upper, 1.0 / diag**2, m_upper, const, idx[order], val[order])

    def freeze(self, buf: FloatArray, slot: int, lo: int, hi: int) -> None:
        """The free DOFs [lo, hi) leave the stepped block: they keep their position (state of
        ``buf[slot]``) at rest, in both state slots."""
        if hi <= lo:
            return
        state = buf[slot, 1:4, lo:hi].copy()
        state[1:] = 0.0
        for s_ in range(2):
            buf[s_, 1:4, lo:hi] = state
            buf[s_, 4:, lo:hi] = self.rhs_coefs @ state

    def contact_weights(self, positions: FloatArray) -> tuple[IntArray, FloatArray]:
        """Element index and Hermite weights (over its 4 CW DOFs) of every contact position."""
        xn = self.model.mesh.x_m
        e = np.clip(np.searchsorted(xn, positions, side="right") - 1, 0, xn.size - 2)
        h = xn[e + 1] - xn[e]
        return e, hermite_shape((positions - xn[e]) / h, h)

    def run(
        self,
        x0: FloatArray,
        positions: FloatArray,
        on_wire: npt.NDArray[np.bool_],
        record_idx: IntArray,
        v0: FloatArray | None = None,
        a0: FloatArray | None = None,
        active_dofs: IntArray | None = None,
        progress: Callable[[float], None] | None = None,
        window_m: tuple[float | None, float | None] = (None, None),
    ) -> tuple[FloatArray, StepRecord]:
        """Step from (x0, v0, a0) (default: at rest); return contact forces and records.

        ``positions`` (n_pantographs, n_steps) are the contact positions, ``on_wire`` whether each
        pantograph touches the wire; the record (a :class:`StepRecord`, read as (n_steps, 2, n_rec)) holds the
        displacement and velocity of the ``record_idx`` free DOFs.

        ``active_dofs[n]``: only the first so many free DOFs are stepped at step n; the rest is
        taken to stay at rest in x0 (it must be, to round-off: see :func:`quiet_front`).

        ``window_m`` = (behind, ahead): step only the block of wire from ``behind`` metres behind
        the last pantograph to ``ahead`` metres ahead of the leading one (None: no such edge),
        moved and refactorised every chunk of steps (:meth:`window_block`).

        The steps themselves run in :func:`models.catenary_kernel.run_steps`; here the arrays
        are laid out for it, and a pantograph that comes onto the wire is put in static
        equilibrium against the wire as it is at that step.
        """
        model, train = self.model, self.train
        n_p, n_steps = positions.shape
        nf = x0.size
        mw, cw = model.dropper_mw, model.dropper_cw
        e0 = model.dropper_rest_elongation_m
        af, gf, k_c = self.af, self.gf, self.k_c
        n_coef = self.rhs_coefs.shape[0]
        combined = np.vstack([self.update, self.rhs_coefs @ self.update])
        elem, weights = self.contact_weights(positions.ravel())
        elem = elem.reshape(n_p, n_steps)
        weights = weights.reshape(n_p, n_steps, 4)
        wanted = np.unique(elem[on_wire])
        tab = self.tables.get(wanted.tobytes())
        if tab is None:
            tab = self.tables[wanted.tobytes()] = self.element_table(wanted)
        rows = tab.row_of[elem]
        # Hermite weights on each element's free DOFs (in the order of its table entry); only
        # elements at a constrained end of the wire have fewer than four
        free_w = weights.copy()
        for r in np.flatnonzero(tab.k < 4):
            sel = rows == r
            free_w[sel] = 0.0
            free_w[sel, : tab.k[r]] = weights[sel][:, tab.keep[r]]
        buf = np.zeros((2, 4 + n_coef, nf))  # rows: workspace, x, v, a, q, p
        buf[:, 1] = x0
        if v0 is not None:
            buf[:, 2] = v0
        if a0 is not None:
            buf[:, 3] = a0
        buf[:, 4:] = self.rhs_coefs @ buf[0, 1:4]
        buf[:, 0] = x0
        e = e0 + x0[mw] - x0[cw]
        slack_mask = e < 0
        record_idx = np.asarray(record_idx, dtype=np.int64)
        contact_force = np.full((n_p, n_steps), np.nan)
        nm = max(p.n_masses for p in train.pantographs)
        p_state = np.zeros((n_p, 3, nm))
        lam = np.zeros(n_p)
        prev_row = np.full(n_p, -1, dtype=np.int64)
        prev_wts = np.zeros((n_p, 4))

        def place(p: int, wc: float) -> float:
            """Pantograph p at rest in static equilibrium against the wire at height wc."""
            lam_s, u, ref = _pantograph_equilibrium(train, p, wc, k_c, self.speed)
            p_state[p] = 0.0
            p_state[p, 0, : train.pantographs[p].n_masses] = u
            if train.pantographs[p].force_reference == "start":
                self.set_reference_force(p, ref)
            return lam_s

        def enter(p: int, n: int) -> None:
            """Pantograph p comes onto the wire at step n: static against the wire as it is."""
            row = int(rows[p, n])
            k = int(tab.k[row])
            place(p, float(free_w[p, n, :k] @ buf[(n - 1) % 2, 1][tab.idx[row, :k]]))

        for p in range(n_p):
            if on_wire[p, 0]:
                row = int(rows[p, 0])
                k = int(tab.k[row])
                lam[p] = place(p, float(free_w[p, 0, :k] @ x0[tab.idx[row, :k]]))
                prev_row[p] = row
                prev_wts[p] = free_w[p, 0]
                contact_force[p, 0] = lam[p]
        if active_dofs is None:
            active_dofs = np.full(n_steps, nf, dtype=np.int64)
        # the DOFs at rest beyond m: S_mb x_rest enters as (1 - gamma_k coef_k[x]) S_mb x_rest
        coupling = (1.0 - self.gamma_k * self.rhs_coefs[1, 0]) * _leading_block_coupling(self.band, x0)
        entering = on_wire[:, 1:] & ~on_wire[:, :-1]
        entries = sorted({int(n) + 1 for n in np.flatnonzero(entering.any(axis=0))})
        chunks = list(itertools.pairwise(sorted({1, n_steps, *entries, *range(512, n_steps, 512)})))
        schedule = self.block_schedule(chunks, positions, window_m)
        active_dofs = np.asarray(active_dofs, dtype=np.int64)
        record = _RecordLayout.of(record_idx, chunks, [self.block_dofs(b) for b in schedule], n_steps)
        initial = buf[0, 1:3][:, record_idx].copy()  # (x, v) at step 0
        x_rec, v_rec = np.empty(record.n_stored), np.empty(record.n_stored)
        chunk = np.empty((512, 2, record_idx.size))  # the kernel's buffer for one chunk of steps
        rec_base = record.offset - record.start  # step n of recorded DOF r: x_rec[rec_base[r] + n]
        at_start = record.start == 0  # stored from step 0 on
        x_rec[record.offset[at_start]] = initial[0, at_start]
        v_rec[record.offset[at_start]] = initial[1, at_start]
        whole = _Block(0, nf, self.v_upper, self.scale, self.m_upper, self.const, self.dash_idx, self.dash_val)
        block = whole
        nodes = (0, 0)  # the block's edge nodes; (0, n_elements): the whole line
        active_w = active_dofs.copy()  # the stepped DOFs at each step, cut at the block's edge chunk by chunk
        for k_chunk, (n_a, n_b) in enumerate(chunks):
            if schedule[k_chunk] != nodes:
                old_lo = block.lo
                nodes = schedule[k_chunk]
                block = whole if nodes == (0, self.n_elements) else self.window_block(nodes, x0)
                self.freeze(buf, (n_a - 1) % 2, old_lo, block.lo)
            if block.hi < nf:  # cut: at the edge node's DOFs the rest beyond no longer pulls
                seg = np.minimum(active_dofs[n_a:n_b], block.hi)
                seg[seg > block.hi - 4] = block.hi
                active_w[n_a:n_b] = seg
            live = np.flatnonzero(record.live[k_chunk])  # what the block can move; the rest does not
            for p in range(n_p):
                if n_a in entries and entering[p, n_a - 1]:
                    enter(p, n_a)
                    lam[p] = 0.0  # the contact force comes from this step's local problem
                    prev_row[p] = -1
            run_steps(
                n_a, n_b, buf, e, slack_mask,
                block.v_upper, block.scale, block.m_upper, block.const, self.gamma_k,
                combined, coupling, active_w, block.lo, block.hi,
                block.dash_idx, block.dash_val, self.dash_coef,
                mw, cw, e0, -af * self.k_d, self.c_kd, self.c_dd,
                self.g_mat, self.d_lo, self.d_hi, self.d_off, self.d_values,
                rows, free_w, on_wire, tab.k, tab.idx, tab.lo, tab.hi, tab.off, tab.values,
                tab.d_first, tab.d_count, tab.d_off, tab.d_values, tab.local,
                self.p_tmat, self.p_tvec, self.p_s0, self.p_g, self.head_offset, self.update,
                p_state, lam, prev_row, prev_wts,
                af, gf, self.k_d, k_c, record_idx, live, chunk, rec_base, x_rec, v_rec, contact_force,
            )  # fmt: skip
            if progress is not None:
                progress(n_b / n_steps)
        final = buf[(n_steps - 1) % 2, 1:3][:, record_idx]  # frozen behind the block, or the last step
        x_rows, v_rows = (
            SteppedRows(n_steps, record.start, record.stop, record.offset, values, initial[i], final[i].copy())
            for i, values in enumerate((x_rec, v_rec))
        )
        return contact_force, StepRecord(x_rows, v_rows)

    def block_schedule(
        self, chunks: list[tuple[int, int]], positions: FloatArray, window_m: tuple[float | None, float | None]
    ) -> list[tuple[int, int]]:
        """The stepped block's edge nodes in each chunk of steps: (0, n_elements), the whole line,
        without a window; with one, from ``behind`` behind the last pantograph at the chunk's
        start to ``ahead`` ahead of the leading one at its end, never moving back."""
        if window_m == (None, None):
            return [(0, self.n_elements)] * len(chunks)
        behind, ahead = window_m
        nodes, out = (0, 0), []
        for n_a, n_b in chunks:
            want = (
                0 if behind is None else self.edge_node(float(positions[:, n_a].min()) - behind),
                self.n_elements if ahead is None else self.edge_node(float(positions[:, n_b - 1].max()) + ahead),
            )
            nodes = (max(want[0], nodes[0]), max(want[1], nodes[1]))
            out.append(nodes)
        return out

    def block_dofs(self, nodes: tuple[int, int]) -> tuple[int, int]:
        """The free DOFs [lo, hi) of the block between edge nodes ``nodes``."""
        free, nf = self.model.free, self.model.free.size
        lo = int(np.searchsorted(free, dof(nodes[0], 0))) if nodes[0] > 0 else 0
        hi = int(np.searchsorted(free, dof(nodes[1] + 1, 0))) if nodes[1] < self.n_elements else nf
        return lo, hi


@dataclass(frozen=True)
class StepRecord:
    """The recorded DOFs' displacements and velocities over a run, (n_rec, n_steps) each, stored
    only while each DOF is in the stepped block. Reads as the dense (n_steps, 2, n_rec) array."""

    x: SteppedRows
    v: SteppedRows

    @property
    def shape(self) -> tuple[int, int, int]:
        return (self.x.n_steps, 2, len(self.x))

    def __array__(self, dtype: Any = None, copy: bool | None = None) -> npt.NDArray[Any]:
        out = np.stack([np.asarray(self.x), np.asarray(self.v)]).transpose(2, 0, 1)
        return out if dtype is None else out.astype(dtype)

    def __getitem__(self, key: Any) -> Any:
        return np.asarray(self)[key]


@dataclass(frozen=True)
class _RecordLayout:
    """Which steps of each recorded DOF are stored: from the first chunk whose block holds it
    (from step 0 if that is the first chunk) to the end of the last one."""

    live: npt.NDArray[np.bool_]
    """(n_chunks, n_rec): the DOF is in the chunk's block."""
    start: IntArray
    stop: IntArray
    offset: IntArray
    n_stored: int

    @classmethod
    def of(
        cls, record_idx: IntArray, chunks: list[tuple[int, int]], blocks: list[tuple[int, int]], n_steps: int
    ) -> _RecordLayout:
        bounds = np.array(blocks, dtype=np.int64).reshape(-1, 2)
        live = (record_idx[None, :] >= bounds[:, :1]) & (record_idx[None, :] < bounds[:, 1:])
        ever = live.any(axis=0)
        first = live.argmax(axis=0)
        last = live.shape[0] - 1 - live[::-1].argmax(axis=0)
        chunk_start = np.array([0] + [a for a, _ in chunks[1:]], dtype=np.int64)  # step 0 in the first
        chunk_stop = np.array([b for _, b in chunks], dtype=np.int64)
        start = np.where(ever, chunk_start[first], n_steps) if chunks else np.zeros(record_idx.size, np.int64)
        stop = np.where(ever, chunk_stop[last], n_steps) if chunks else np.ones(record_idx.size, np.int64)
        lengths = stop - start
        return cls(live, start.astype(np.int64), stop.astype(np.int64), start_offsets(lengths), int(lengths.sum()))


@dataclass(frozen=True)
class _Block:
    """The stepped block [lo, hi) of free DOFs: its factor, mass band, constant force and dashpots
    (the full line: lo = 0, hi = n_free and the model's own arrays)."""

    lo: int
    hi: int
    v_upper: FloatArray
    scale: FloatArray
    m_upper: FloatArray
    const: FloatArray
    """Over all free DOFs (the block's edges hold the static pull of the wire cut off)."""
    dash_idx: IntArray
    dash_val: FloatArray


@dataclass(frozen=True)
class _PackedTable:
    """The element table as flat arrays for the compiled loop (rows in element order)."""

    row_of: IntArray
    """Element -> row (-1: not in the table)."""
    keep: npt.NDArray[np.bool_]
    """(rows, 4): which of each row's 4 contact-wire DOFs are free."""
    k: IntArray
    idx: IntArray
    """(rows, 4) free-DOF indices (the first k of each row)."""
    lo: IntArray
    hi: IntArray
    off: IntArray
    values: FloatArray
    """S^-1 columns on their windows, row-major (window rows x 4) per element, concatenated."""
    d_first: IntArray
    d_count: IntArray
    d_off: IntArray
    d_values: FloatArray
    """A^T S^-1 c: row r's droppers d_first[r] .. + d_count[r] (those with a clamp on its
    window; the others' are zero), 4 values each, from d_off[r]."""
    local: FloatArray
    """(rows, 4, 4) S^-1 at the element's own DOFs."""
    n_droppers: int

    @property
    def dcols(self) -> FloatArray:
        """(rows, n_droppers, 4) A^T S^-1 c, dense (for checks; the loop reads the packed rows)."""
        out = np.zeros((self.k.size, self.n_droppers, 4))
        for r in range(self.k.size):
            first, count, off = int(self.d_first[r]), int(self.d_count[r]), int(self.d_off[r])
            out[r, first : first + count] = self.d_values[off : off + 4 * count].reshape(count, 4)
        return out


def _leading_block_coupling(band: FloatArray, x_rest: FloatArray) -> FloatArray:
    """coupling[m, r] = sum_{j >= m} S[m - kd + r, j] x_rest[j] for r < kd (upper band storage).

    What the DOFs beyond m, held at x_rest, add to the last kd rows of S[:m, :m] x[:m].
    """
    kd = band.shape[0] - 1
    n = band.shape[1]
    coupling = np.zeros((n + 1, kd))
    m = np.arange(n + 1)
    for r in range(kd):
        for s_ in range(r + 1):
            j = m + s_
            ok = (j < n) & (m - kd + r >= 0)
            coupling[m[ok], r] += band[r - s_, j[ok]] * x_rest[j[ok]]
    return coupling


def _static_contact_force(train: Train, p: int, wc: float, k_c: float, speed: float) -> float:
    """Contact force of a pantograph in static equilibrium with a fixed wire at height wc."""
    panto = train.pantographs[p]
    k = np.asarray(panto.stiffnesses_n_m)
    f0 = panto.static_force_n
    f_up = panto.uplift_force_n(speed)
    if k[-1] == 0.0:
        return f_up
    # head height from the pantograph side: u1(lam) + f0/k_c = wc + lam/k_c
    inv_inner = float(np.sum(1.0 / k[:-1])) if k.size > 1 else 0.0
    # u_N = (f_up - lam)/k_N ; u_1 = u_N - (lam - f0) * inv_inner
    # (f_up - lam)/k_N - (lam - f0) inv_inner + f0/k_c = wc + lam/k_c
    num = f_up / k[-1] + f0 * inv_inner + f0 / k_c - wc
    den = 1.0 / k[-1] + inv_inner + 1.0 / k_c
    return max(num / den, 0.0)
