"""Compiled time loop of the catenary-pantograph stepper (numba).

:class:`models.catenary_stepper._Stepper` prepares every array (factor, S^-1 columns, pantograph
matrices) and the driver calls :func:`run_steps` over ranges of steps; this module holds only
the arithmetic of a step:

1. the right-hand side. Generalized-alpha needs F + M P_m + K P_k + D P_d (P_. fixed
   combinations of x, v, a) plus the one-sided terms (the taut droppers' force, the previous
   contact force). Since S = (c_M + c_C alpha) M + (c_K + c_C beta) K + c_C D + c_K K_d (+ c_C C_d,
   the droppers' Rayleigh damping c_dd A A^T when the line asks for it), the
   stiffness term is written through S itself: S^-1 K P_k = gamma_k P_k - S^-1 (...), and
   only the (symmetric, 6-diagonal) mass matrix is multiplied per step;
2. one solve with the banded factor of S (half-bandwidth 5; 6 on a line with stitch wires,
   whose passes are plain loops) on its leading block (the DOFs stepped; with a stepping window,
   of the window's block, cut from the wire beyond: see ``run_steps``), as S =
   V^T diag(1 / scale) V with V unit upper triangular, so no division sits on the recurrence;
   the forward pass first builds the right-hand side, the backward pass ends with the new
   state [x, v, a, q, p];
3. the local piecewise-linear problem of the slack droppers and the contacts
   (:func:`solve_local`, an active-set iteration that is exact once the sets settle);
4. the corrections S^-1 a_j q_j and S^-1 c_p lambda_p on the windows where those columns are
   above round-off (the state is linear in x_new, so they enter through its first column),
   and the pantographs.

Everything is a plain loop over arrays, compiled once and cached on disk (``cache=True``;
``NUMBA_CACHE_DIR`` sets where, e.g. in a container whose site-packages are read-only). Numba
earns its place here: the numpy loop made 40 calls a step and the interpreter's overhead per
call was most of its cost. A step is now mostly its two substitution passes (about 1.2 MB of
arrays at 5845 DOFs, which stay in the core's cache). Their recurrences keep the last five
values in registers, so a row waits on one multiply and one subtraction, not on a store and
its reload (this halved the forward pass: 60 -> 30 us at 5845 DOFs); and the work of a pass
that does not sit on its recurrence (the right-hand side rows M q + const, the new state's
rows) is a loop of its own, which the compiler vectorises, so the recurrence loop carries
only itself (the two passes 10.4-10.8 -> 6.3-6.9 ns per DOF at 5845-12000 DOFs,
``bench/bench_passes.py``; the same numbers, bit for bit). Plain IEEE arithmetic (no
fastmath), so a result does not depend on the machine's instruction set beyond what numpy's
own does.
"""

from __future__ import annotations

import numpy as np
from numba import njit

MAX_ACTIVE_SET_ITERATIONS = 100


@njit(cache=True)
def solve_local(
    e_free: np.ndarray,
    delta_free: np.ndarray,
    b_mat: np.ndarray,
    h_mat: np.ndarray,
    g_mat: np.ndarray,
    gf: float,
    k_d: float,
    k_c: float,
    slack_guess: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Slack droppers d with corrections q (<= 0), contact forces lam (>= 0), elongations e.

    With G = A^T S^-1 A, B = A^T S^-1 C, H = C^T S^-1 C + the heads' compliances:
    e = e_free + gf (G q + B lam), delta = delta_free - gf (H lam + B^T q),
    q = k_d min(0, e), lam = k_c max(0, delta). Active-set (semismooth Newton) iteration from the
    previous step's slack set; each iteration solves the linear equations of its sets exactly.
    Returns (d, q, lam, e).
    """
    nd = e_free.size
    n_a = delta_free.size
    d_mask = (e_free < 0.0) | slack_guess
    c_mask = delta_free > 0.0
    for _ in range(MAX_ACTIVE_SET_ITERATIONS):
        d_idx = np.flatnonzero(d_mask)
        c_idx = np.flatnonzero(c_mask)
        n_dd, n_cc = d_idx.size, c_idx.size
        q = np.zeros(n_dd)
        lam = np.zeros(n_a)
        e = e_free.copy()
        if n_dd + n_cc > 0:
            size = n_dd + n_cc
            mat = np.empty((size, size))
            rhs = np.empty(size)
            for r in range(n_dd):
                dr = d_idx[r]
                for c in range(n_dd):
                    mat[r, c] = -gf * g_mat[dr, d_idx[c]]
                mat[r, r] += 1.0 / k_d
                for c in range(n_cc):
                    mat[r, n_dd + c] = -gf * b_mat[dr, c_idx[c]]
                    mat[n_dd + c, r] = gf * b_mat[dr, c_idx[c]]
                rhs[r] = e_free[dr]
            for r in range(n_cc):
                for c in range(n_cc):
                    mat[n_dd + r, n_dd + c] = gf * h_mat[c_idx[r], c_idx[c]]
                mat[n_dd + r, n_dd + r] += 1.0 / k_c
                rhs[n_dd + r] = delta_free[c_idx[r]]
            if size == 1:
                sol = rhs / mat[0, 0]
            else:
                sol = np.linalg.solve(mat, rhs)
            q[:] = sol[:n_dd]
            for c in range(n_cc):
                lam[c_idx[c]] = sol[n_dd + c]
            for i in range(nd):
                s = 0.0
                for c in range(n_dd):
                    s += g_mat[i, d_idx[c]] * q[c]
                for c in range(n_a):
                    s += b_mat[i, c] * lam[c]
                e[i] += gf * s
        new_d = e < 0.0
        same = True
        for i in range(nd):
            if new_d[i] != d_mask[i]:
                same = False
                break
        new_c = np.empty(n_a, dtype=np.bool_)
        for a in range(n_a):
            s = 0.0
            for c in range(n_a):
                s += h_mat[a, c] * lam[c]
            for c in range(n_dd):
                s += b_mat[d_idx[c], a] * q[c]
            new_c[a] = delta_free[a] - gf * s > 0.0
            if new_c[a] != c_mask[a]:
                same = False
        if same:
            return d_idx, q, lam, e
        d_mask, c_mask = new_d, new_c
    raise RuntimeError("contact/slack active set did not settle within one step")


@njit(cache=True)
def _rhs_row(mu: np.ndarray, const: np.ndarray, q: np.ndarray, j: int) -> float:
    """Row j of const + M q, with bounds (``mu[o, j] = M[j, j + o]``, M symmetric)."""
    s = const[j]
    for o in range(6):
        if j + o < q.size:
            s += mu[o, j] * q[j + o]
    for o in range(1, 6):
        if j - o >= 0:
            s += mu[o, j - o] * q[j - o]
    return s


@njit(cache=True)
def _rhs_forward_banded(
    mu: np.ndarray, const: np.ndarray, q: np.ndarray, vu: np.ndarray, y: np.ndarray, m: int
) -> None:
    """:func:`rhs_forward` for any half-bandwidths (``vu.shape[0]`` of V, ``mu.shape[0] - 1``
    of M): plain loops, for the wider band of a line with stitch wires."""
    nf = q.size
    kd = vu.shape[0]
    km = mu.shape[0] - 1
    for j in range(m):
        s = const[j]
        for o in range(km + 1):
            if j + o < nf:
                s += mu[o, j] * q[j + o]
        for o in range(1, km + 1):
            if j - o >= 0:
                s += mu[o, j - o] * q[j - o]
        for d in range(1, min(j, kd) + 1):
            s -= vu[d - 1, j - d] * y[j - d]
        y[j] = s


@njit(cache=True)
def _backward_update_banded(
    vu: np.ndarray,
    scale: np.ndarray,
    y: np.ndarray,
    gamma_k: float,
    pk: np.ndarray,
    xs: np.ndarray,
    vs: np.ndarray,
    acc: np.ndarray,
    nxt: np.ndarray,
    nxt_lo: int,
    combined: np.ndarray,
    m: int,
) -> None:
    """:func:`backward_update` for any half-bandwidth ``vu.shape[0]`` (plain loops)."""
    kd = vu.shape[0]
    for i in range(m - 1, -1, -1):
        s = y[i] * scale[i]
        for r in range(kd):
            if i + 1 + r < m:
                s -= vu[r, i] * y[i + 1 + r]
        y[i] = s
        xn = s + gamma_k * pk[i]
        x_, v_, a_ = xs[i], vs[i], acc[i]
        for r in range(5):
            nxt[1 + r, nxt_lo + i] = (
                combined[r, 0] * xn + combined[r, 1] * x_ + combined[r, 2] * v_ + combined[r, 3] * a_
            )


@njit(cache=True)
def rhs_forward(mu: np.ndarray, const: np.ndarray, q: np.ndarray, vu: np.ndarray, y: np.ndarray, m: int) -> None:
    """y = V^-T (const + M q) on the leading m rows (``const`` holds this step's sparse terms
    too): the right-hand side rows into y, then the substitution on them in place.

    ``mu[o, j] = M[j, j + o]`` and ``vu[r, i] = V[i, i + 1 + r]`` (o, r + 1 = 0..5): the
    symmetric M and the unit factor V are each stored once, by their upper diagonals, and read
    here along their columns (the per-step cost is the memory these passes stream, so nothing
    is stored twice). The right-hand side rows are independent of each other and of the
    recurrence, so they are a loop of their own, which vectorises (each row's sum in the same
    order as before, so the same numbers); fused into the recurrence's loop the pass took about
    1.5 times as long. The interior runs on shifted views with non-negative indices only (a negative offset
    in an index costs numba a wrap-around select per access).
    """
    if vu.shape[0] != 5 or mu.shape[0] != 6:
        _rhs_forward_banded(mu, const, q, vu, y, m)
        return
    nf = q.size
    head = 5 if m > 5 else m
    for j in range(head):
        s = _rhs_row(mu, const, q, j)
        for d in range(1, j + 1):
            s -= vu[d - 1, j - d] * y[j - d]
        y[j] = s
    last = m if m < nf - 5 else nf - 5
    n = last - 5
    if n > 0:
        # row j = k + 5: M[j, j + o] = mu[o, j], M[j, j - o] = mu[o, j - o]
        a0, a1, a2, a3, a4, a5 = mu[0, 5:], mu[1, 5:], mu[2, 5:], mu[3, 5:], mu[4, 5:], mu[5, 5:]
        b1, b2, b3, b4, b5 = mu[1, 4:], mu[2, 3:], mu[3, 2:], mu[4, 1:], mu[5, 0:]
        q0, q1, q2, q3, q4, q5 = q[0:], q[1:], q[2:], q[3:], q[4:], q[5:]
        q6, q7, q8, q9, q10 = q[6:], q[7:], q[8:], q[9:], q[10:]
        c = const[5:]
        # V[j - d, j] = vu[d - 1, j - d]
        v1, v2, v3, v4, v5 = vu[0, 4:], vu[1, 3:], vu[2, 2:], vu[3, 1:], vu[4, 0:]
        y5 = y[5:]
        # first the right-hand side rows, independent of each other: a loop the compiler
        # vectorises (each row's sum in the same order, so the same numbers)
        for k in range(n):
            y5[k] = c[k] + (
                ((b5[k] * q0[k] + b4[k] * q1[k]) + (b3[k] * q2[k] + b2[k] * q3[k]))
                + ((b1[k] * q4[k] + a0[k] * q5[k]) + (a1[k] * q6[k] + a2[k] * q7[k]))
                + ((a3[k] * q8[k] + a4[k] * q9[k]) + a5[k] * q10[k])
            )
        # then the recurrence alone, the last five y in registers: a row waits on one multiply
        # and one subtraction, not on a store and its reload
        t0, t1, t2, t3, t4 = y[0], y[1], y[2], y[3], y[4]
        for k in range(n):
            s = (y5[k] - (v5[k] * t0 + v4[k] * t1)) - (v3[k] * t2 + v2[k] * t3)
            s = s - v1[k] * t4
            y5[k] = s
            t0, t1, t2, t3, t4 = t1, t2, t3, t4, s
    for j in range(max(last, head), m):
        s = _rhs_row(mu, const, q, j)
        s = (s - (vu[4, j - 5] * y[j - 5] + vu[3, j - 4] * y[j - 4])) - (
            vu[2, j - 3] * y[j - 3] + vu[1, j - 2] * y[j - 2]
        )
        y[j] = s - vu[0, j - 1] * y[j - 1]


@njit(cache=True)
def backward_update(
    vu: np.ndarray,
    scale: np.ndarray,
    y: np.ndarray,
    gamma_k: float,
    pk: np.ndarray,
    xs: np.ndarray,
    vs: np.ndarray,
    acc: np.ndarray,
    nxt: np.ndarray,
    nxt_lo: int,
    combined: np.ndarray,
    m: int,
) -> None:
    """y = V^-1 diag(scale) y on the leading m rows, then the new state
    nxt[1 + r, nxt_lo + i] = combined[r] @ [y + gamma_k p, x, v, a]_i (rows: x, v, a, q, p) in a
    loop of its own (independent rows: it vectorises).

    ``vu[r, i] = V[i, i + 1 + r]``. ``combined`` must have the 5 rows of that state. ``nxt`` is
    the whole state array and ``nxt_lo`` the column of row 0 (a view ``nxt[:, lo:]`` would have
    rows of unknown stride to the compiler, and its loop would not vectorise).
    """
    if vu.shape[0] != 5:
        _backward_update_banded(vu, scale, y, gamma_k, pk, xs, vs, acc, nxt, nxt_lo, combined, m)
        return
    c = combined
    c00, c01, c02, c03 = c[0, 0], c[0, 1], c[0, 2], c[0, 3]
    c10, c11, c12, c13 = c[1, 0], c[1, 1], c[1, 2], c[1, 3]
    c20, c21, c22, c23 = c[2, 0], c[2, 1], c[2, 2], c[2, 3]
    c30, c31, c32, c33 = c[3, 0], c[3, 1], c[3, 2], c[3, 3]
    c40, c41, c42, c43 = c[4, 0], c[4, 1], c[4, 2], c[4, 3]
    # rows of the (C-ordered) state from column nxt_lo on: contiguous, so the state loop vectorises
    o1, o2, o3, o4, o5 = nxt[1, nxt_lo:], nxt[2, nxt_lo:], nxt[3, nxt_lo:], nxt[4, nxt_lo:], nxt[5, nxt_lo:]
    u0, u1, u2, u3, u4 = vu[0], vu[1], vu[2], vu[3], vu[4]
    # the recurrence alone, y[i + 1 .. i + 5] in registers (as in the forward pass); beyond the
    # m rows they are 0, so the last rows need no loop of their own
    t1 = t2 = t3 = t4 = t5 = 0.0
    for i in range(m - 1, -1, -1):
        s = (y[i] * scale[i] - (u4[i] * t5 + u3[i] * t4)) - (u2[i] * t3 + u1[i] * t2)
        s = s - u0[i] * t1
        y[i] = s
        t5, t4, t3, t2, t1 = t4, t3, t2, t1, s
    # then the new state, row by row independent: a loop the compiler vectorises
    for i in range(m):
        xn = y[i] + gamma_k * pk[i]
        x_, v_, a_ = xs[i], vs[i], acc[i]
        o1[i] = c00 * xn + c01 * x_ + c02 * v_ + c03 * a_
        o2[i] = c10 * xn + c11 * x_ + c12 * v_ + c13 * a_
        o3[i] = c20 * xn + c21 * x_ + c22 * v_ + c23 * a_
        o4[i] = c30 * xn + c31 * x_ + c32 * v_ + c33 * a_
        o5[i] = c40 * xn + c41 * x_ + c42 * v_ + c43 * a_


@njit(cache=True)
def run_steps(
    n_start: int,
    n_stop: int,
    buf: np.ndarray,
    e: np.ndarray,
    slack_mask: np.ndarray,
    # linear part
    v_upper: np.ndarray,
    scale: np.ndarray,
    m_upper: np.ndarray,
    const: np.ndarray,
    gamma_k: float,
    combined: np.ndarray,
    coupling: np.ndarray,
    active_dofs: np.ndarray,
    lo: int,
    hi: int,
    dash_idx: np.ndarray,
    dash_val: np.ndarray,
    dash_coef: np.ndarray,
    # droppers
    mw: np.ndarray,
    cw: np.ndarray,
    e0: np.ndarray,
    c_taut: float,
    c_kd: float,
    c_dd: float,
    g_mat: np.ndarray,
    d_lo: np.ndarray,
    d_hi: np.ndarray,
    d_off: np.ndarray,
    d_values: np.ndarray,
    # contact elements (rows of the element table)
    elem: np.ndarray,
    weights: np.ndarray,
    on_wire: np.ndarray,
    t_k: np.ndarray,
    t_idx: np.ndarray,
    t_lo: np.ndarray,
    t_hi: np.ndarray,
    t_off: np.ndarray,
    t_values: np.ndarray,
    t_dfirst: np.ndarray,
    t_dcount: np.ndarray,
    t_doff: np.ndarray,
    t_dvalues: np.ndarray,
    t_local: np.ndarray,
    # pantographs
    p_tmat: np.ndarray,
    p_tvec: np.ndarray,
    p_s0: np.ndarray,
    p_g: np.ndarray,
    head_offset: np.ndarray,
    update: np.ndarray,
    p_state: np.ndarray,
    lam: np.ndarray,
    prev_row: np.ndarray,
    prev_wts: np.ndarray,
    # constants and outputs
    af: float,
    gf: float,
    k_d: float,
    k_c: float,
    record_idx: np.ndarray,
    rec_cols: np.ndarray,
    rec: np.ndarray,
    rec_base: np.ndarray,
    x_rec: np.ndarray,
    v_rec: np.ndarray,
    contact_force: np.ndarray,
) -> None:
    """Steps n_start .. n_stop - 1; the state of step n is ``buf[n % 2]``.

    ``buf[s]`` rows: 0 workspace, 1 x, 2 v, 3 a, 4 q (the mass-matrix combination of x, v, a),
    5 p (the stiffness combination); see the module docstring. ``v_upper[r, i] = V[i, i + 1 +
    r]``, ``m_upper[o, j] = M[j, j + o]``. ``e`` (elongations), ``slack_mask``, ``p_state``,
    ``lam``, ``prev_row`` and ``prev_wts`` (the contact geometry of the previous step, row -1 =
    none) carry over between calls. ``elem[p, n]`` is the element-table row of pantograph p's
    contact point at step n and ``weights[p, n]`` its Hermite weights on that element's free
    DOFs.

    Only the free DOFs [lo, m) are stepped, m = min(active_dofs[n], hi): ``v_upper``, ``scale``
    and ``m_upper`` are then those of the block [lo, hi) (indexed from lo), the DOFs below lo
    keep their state and those from m on stay at rest (their pull on the block is ``coupling[m]``
    while m < hi; at m = hi the block is cut off from them). The full line: lo = 0, hi = nf.
    Only the droppers whose clamps lie in the block [lo, hi) take part (those behind it keep their
    state, those ahead are at rest), so a step's work is that of the block, not of the line.

    The state (x, v) at step n of each recorded DOF ``record_idx[r]``, r in ``rec_cols``, goes to
    ``x_rec[rec_base[r] + n]`` and ``v_rec[rec_base[r] + n]`` (the caller fills the others, which
    do not move during these steps), through ``rec`` (at least (n_stop - n_start, 2,
    rec_cols.size)), the chunk's buffer.
    """
    kd = v_upper.shape[0]  # the half-bandwidth: 5, or 6 with stitch wires
    n_rows = buf.shape[1]
    nd = mw.size
    n_p = on_wire.shape[0]
    nm = p_state.shape[2]
    n_dash = dash_idx.size
    # the droppers of the block (clamp DOFs sorted along the line; all of them on the full line)
    j0 = 0 if lo == 0 else np.searchsorted(mw, lo)
    j1 = nd if hi == buf.shape[2] else np.searchsorted(mw, hi)
    nb = j1 - j0
    n_live = rec_cols.size
    g_blk = g_mat[j0:j1, j0:j1]
    active = np.empty(n_p, dtype=np.int64)
    u_free = np.empty((n_p, nm))
    head_free = np.empty(n_p)
    work = const.copy()  # const plus this step's sparse terms (restored after each pass)
    e_free = np.empty(nb)
    for n in range(n_start, n_stop):
        cur = buf[(n - 1) % 2]
        nxt = buf[n % 2]
        m = active_dofs[n] if active_dofs[n] < hi else hi
        y, xs, vs, acc, q, pk = cur[0], cur[1], cur[2], cur[3], cur[4], cur[5]
        # 1. the sparse terms of the right-hand side
        for j in range(j0, j1):
            t = e[j]
            f = c_taut * t if t > 0.0 else 0.0
            f += c_kd * (pk[mw[j]] - pk[cw[j]])
            if c_dd != 0.0:  # the droppers' Rayleigh damping (zero by default)
                f += c_dd * (
                    dash_coef[0] * (xs[mw[j]] - xs[cw[j]])
                    + dash_coef[1] * (vs[mw[j]] - vs[cw[j]])
                    + dash_coef[2] * (acc[mw[j]] - acc[cw[j]])
                )
            if lo <= mw[j] < m:
                work[mw[j]] += f
            if lo <= cw[j] < m:
                work[cw[j]] -= f
        for r in range(n_dash):
            i = dash_idx[r]
            if lo <= i < m:
                work[i] += dash_val[r] * (dash_coef[0] * xs[i] + dash_coef[1] * vs[i] + dash_coef[2] * acc[i])
        if m < hi:
            for r in range(kd):
                work[m - kd + r] -= coupling[m, r]
        for p in range(n_p):
            row = prev_row[p]
            if row >= 0 and lam[p] != 0.0:
                c = af * lam[p]
                for r in range(t_k[row]):
                    work[t_idx[row, r]] += c * prev_wts[p, r]
        # 2. right-hand side and forward substitution; 3. backward substitution and new state
        rhs_forward(m_upper, work[lo:hi], q[lo:hi], v_upper, y[lo:hi], m - lo)
        for j in range(j0, j1):
            work[mw[j]] = const[mw[j]]
            work[cw[j]] = const[cw[j]]
        for r in range(n_dash):
            work[dash_idx[r]] = const[dash_idx[r]]
        if m < hi:
            for r in range(kd):
                work[m - kd + r] = const[m - kd + r]
        for p in range(n_p):
            row = prev_row[p]
            if row >= 0:
                for r in range(t_k[row]):
                    work[t_idx[row, r]] = const[t_idx[row, r]]
        backward_update(
            v_upper,
            scale,
            y[lo:hi],
            gamma_k,
            pk[lo:hi],
            xs[lo:hi],
            vs[lo:hi],
            acc[lo:hi],
            nxt,
            lo,
            combined,
            m - lo,
        )
        x = nxt[1]
        for j in range(j0, j1):
            e_free[j - j0] = e0[j] + x[mw[j]] - x[cw[j]]
        # 4. the local problem
        n_a = 0
        for p in range(n_p):
            if not on_wire[p, n]:
                prev_row[p] = -1
                lam[p] = 0.0
                continue
            uf = u_free[n_a]
            for i in range(nm):
                s = p_tvec[p, i]
                for c in range(3 * nm):
                    s += p_tmat[p, i, c] * p_state[p, c // nm, c % nm]
                if lam[p] != 0.0:
                    s -= af * lam[p] * p_s0[p, i]
                uf[i] = s
            head_free[n_a] = uf[0] + head_offset[p]
            active[n_a] = p
            n_a += 1
        b_mat = np.zeros((nb, n_a))
        h_mat = np.zeros((n_a, n_a))
        delta_free = np.empty(n_a)
        for a in range(n_a):
            p = active[a]
            row = elem[p, n]
            k = t_k[row]
            w = weights[p, n]
            f0 = t_dfirst[row]  # A^T S^-1 c_a: zero but for the droppers near the element
            for j in range(max(f0, j0), min(f0 + t_dcount[row], j1)):
                s = 0.0
                o = t_doff[row] + (j - f0) * 4
                for r in range(k):
                    s += t_dvalues[o + r] * w[r]
                b_mat[j - j0, a] = s
            s = 0.0
            for r in range(k):
                s += w[r] * x[t_idx[row, r]]
            delta_free[a] = head_free[a] - s
            for bb in range(n_a):
                rb = elem[active[bb], n]
                wb = weights[active[bb], n]
                s = 0.0
                if rb == row:
                    for r in range(k):
                        for c in range(k):
                            s += wb[r] * t_local[row, r, c] * w[c]
                else:  # S^-1 c_a at the DOFs of b, from a's windowed columns
                    w_lo, w_hi, off = t_lo[row], t_hi[row], t_off[row]
                    for r in range(t_k[rb]):
                        d = t_idx[rb, r]
                        if w_lo <= d < w_hi:
                            vv = 0.0
                            for c in range(k):
                                vv += t_values[off + (d - w_lo) * 4 + c] * w[c]
                            s += wb[r] * vv
                h_mat[bb, a] = s
            h_mat[a, a] += p_g[p]
        d_idx, qd, lam_a, e_new = solve_local(e_free, delta_free, b_mat, h_mat, g_blk, gf, k_d, k_c, slack_mask[j0:j1])
        for j in range(j0, j1):
            e[j] = e_new[j - j0]
            slack_mask[j] = False
        # 5. corrections on their windows (x and, through the update's first column, v, a, q, p)
        for c in range(d_idx.size):
            j = j0 + d_idx[c]
            slack_mask[j] = True
            g = gf * qd[c]
            off = d_off[j]
            c_lo = d_lo[j] if d_lo[j] > lo else lo
            c_hi = d_hi[j] if d_hi[j] < m else m
            for i in range(c_lo, c_hi):
                dx = g * d_values[off + i - d_lo[j]]
                for r in range(n_rows - 1):
                    nxt[1 + r, i] += combined[r, 0] * dx
        for a in range(n_a):
            p = active[a]
            li = lam_a[a]
            row = elem[p, n]
            w = weights[p, n]
            if li != 0.0:
                off = t_off[row]
                c_lo = t_lo[row] if t_lo[row] > lo else lo
                c_hi = t_hi[row] if t_hi[row] < m else m
                g0, g1, g2, g3 = gf * li * w[0], gf * li * w[1], gf * li * w[2], gf * li * w[3]
                for i in range(c_lo, c_hi):
                    o = off + (i - t_lo[row]) * 4
                    dx = t_values[o] * g0 + t_values[o + 1] * g1 + t_values[o + 2] * g2 + t_values[o + 3] * g3
                    for r in range(n_rows - 1):
                        nxt[1 + r, i] += combined[r, 0] * dx
            lam[p] = li
            contact_force[p, n] = li
            prev_row[p] = row
            for r in range(4):
                prev_wts[p, r] = w[r]
            un = u_free[a]
            for i in range(nm):
                un[i] -= gf * li * p_s0[p, i]
            for i in range(nm):
                x0_, v0_, a0_ = p_state[p, 0, i], p_state[p, 1, i], p_state[p, 2, i]
                for r in range(3):
                    p_state[p, r, i] = (
                        update[r, 0] * un[i] + update[r, 1] * x0_ + update[r, 2] * v0_ + update[r, 3] * a0_
                    )
        for q in range(n_live):  # step-major into the chunk buffer (contiguous)
            i = record_idx[rec_cols[q]]
            rec[n - n_start, 0, q] = nxt[1, i]
            rec[n - n_start, 1, q] = nxt[2, i]
    # then row by row into the record, eight rows at a time (each read of the buffer serves eight
    # rows, each row is written in order)
    for q0 in range(0, n_live, 8):
        q1 = min(q0 + 8, n_live)
        for n in range(n_start, n_stop):
            for q in range(q0, q1):
                o = rec_base[rec_cols[q]] + n
                x_rec[o] = rec[n - n_start, 0, q]
                v_rec[o] = rec[n - n_start, 1, q]
