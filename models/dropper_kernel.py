"""Compiled time stepping of one multibody dropper chain (numba).

The physics is :mod:`models.dropper`'s (docs/dropper.md): a planar chain of n rigid-length
segments (axial springs k_seg with Kelvin-Voigt friction tau_a), torsion springs at the n + 1
hinges (the two end ones against the fittings, with friction tau_b), lumped node masses,
gravity and quadratic air drag. Positions z = x + i y (x sideways, y up) are held here as two
real arrays, so the loops vectorise; node 0 is the top clamp, node n the bottom clamp.

Integrator: central differences (leapfrog) on u = v dt at half steps,
u_(k+1/2) = u_(k-1/2) + du(z_k, u_(k-1/2)), z_(k+1) = z_k + u_(k+1/2), the Kelvin-Voigt terms
on the lagged velocity as explicit codes do, drag as an impulse every ``drag_every`` steps.

One chain per call: a dropper's result depends on nothing but its own inputs (not on the
droppers it happens to be computed with), and the step is its own stability limit. The
loops over segments and hinges are plain loops (compiled once and cached on disk, like
:mod:`models.catenary_kernel`), IEEE arithmetic without fastmath (``error_model="numpy"``: no
Python-style checks on divisions, which would stop the loops vectorising).

Hinge angles: the turning angle of hinge h is arg(w_h), w_h = d_(h+1) conj(d_h) exp(-i phi0_h).
It is computed as an increment on the previous step's angle, atan(Im r / Re r) of r = w_new
conj(w_old), by its series to the 9th power, exact to round-off while the increment is below
1e-2 rad (a hinge turns by far less in one step at the stability limit); if any hinge turns
more, all are taken afresh from atan2. The angles stay within round-off of atan2(w) (checked
in the tests) at a fraction of the cost of one atan2 per hinge and step, which was most of the
cost of a step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_SERIES_LIMIT = 1e-2
"""|Im r / Re r| below which the increment's arctangent is its series (error < 1e-19 rad)."""


@njit(cache=True, error_model="numpy")
def chain_forces(
    zx: np.ndarray,
    zy: np.ndarray,
    ux: np.ndarray,
    uy: np.ndarray,
    l0: float,
    k_seg: float,
    k_hinge: np.ndarray,
    q0r: np.ndarray,
    q0i: np.ndarray,
    cm: float,
    g_dt2: float,
    ca: float,
    cb: float,
    dx: np.ndarray,
    dy: np.ndarray,
    il: np.ndarray,
    il2: np.ndarray,
    th: np.ndarray,
    fx: np.ndarray,
    fy: np.ndarray,
    wr: np.ndarray,
    wi: np.ndarray,
    phi: np.ndarray,
    moment: np.ndarray,
    tension: np.ndarray,
    dux: np.ndarray,
    duy: np.ndarray,
    first: bool,
) -> None:
    """Forces of the chain in state (z, u): du of the interior nodes, tensions, moments.

    z = zx + i zy, u = ux + i uy: (n + 1,) node positions and v dt at the half step before;
    q0 = q0r + i q0i = exp(-i phi0) of each hinge's stress-free angle. Outputs: ``tension[s]``
    of segment s (Kelvin-Voigt part included), ``moment[h]`` of hinge h (0: top fitting),
    ``dux``, ``duy`` [i] the velocity increment times dt of node i (1..n-1), and in the work
    arrays (:func:`work_arrays`): the segments ``dx``, ``dy`` (n + 2, with the fittings as pads:
    unit vectors down), 1 / l and 1 / l^2 (``il``, ``il2``), the segments' angular rates times
    dt (``th``, pads 0), the force of segment s on its top node at s + 1 (``fx``, ``fy``), and
    the hinge vectors and angles (``wr``, ``wi``, ``phi``), which the next step's incremental
    angle reads; ``first`` computes the angles afresh. (Separate arrays rather than rows of
    one: a view made inside the function costs two reference-count updates per call.)

    Segment s: d = z_(s+1) - z_s, l = |d|, T = k_seg (l - l0 + tau_a ldot) with ldot dt =
    Re(dv conj d) / l; its force on the top node is (T / l + i (M_s - M_(s+1)) / l^2) d. Hinge
    h turns by arg(d_(h+1) conj(d_h) exp(-i phi0_h)).
    """
    n = zx.size - 1
    for s in range(n):
        ax = zx[s + 1] - zx[s]
        ay = zy[s + 1] - zy[s]
        vx = ux[s + 1] - ux[s]
        vy = uy[s + 1] - uy[s]
        length = math.sqrt(ax * ax + ay * ay)
        inv = 1.0 / length
        i2 = inv * inv
        dx[s + 1] = ax
        dy[s + 1] = ay
        il[s] = inv
        il2[s] = i2
        th[s + 1] = (vy * ax - vx * ay) * i2
        tension[s] = (((vx * ax + vy * ay) * inv * ca + length) - l0) * k_seg
    redo = first
    for h in range(n + 1):
        w0r = dx[h + 1] * dx[h] + dy[h + 1] * dy[h]
        w0i = dy[h + 1] * dx[h] - dx[h + 1] * dy[h]
        nr = w0r * q0r[h] - w0i * q0i[h]
        ni = w0r * q0i[h] + w0i * q0r[h]
        rr = nr * wr[h] + ni * wi[h]
        ri = ni * wr[h] - nr * wi[h]
        t = ri / rr
        t2 = t * t
        phi[h] += t * (1.0 - t2 * (1.0 / 3.0 - t2 * (1.0 / 5.0 - t2 * (1.0 / 7.0 - t2 * (1.0 / 9.0)))))
        redo |= not (rr > 0.0 and abs(ri) <= _SERIES_LIMIT * rr)
        wr[h] = nr
        wi[h] = ni
    if redo:  # a large increment (or the first step): the angles afresh
        for h in range(n + 1):
            phi[h] = math.atan2(wi[h], wr[h])
    for h in range(n + 1):
        a = phi[h]
        if cb != 0.0:
            a += (th[h + 1] - th[h]) * cb
        moment[h] = a * k_hinge[h]
    for s in range(n):
        cr = tension[s] * il[s]
        ci = (moment[s] - moment[s + 1]) * il2[s]
        fx[s + 1] = cr * dx[s + 1] - ci * dy[s + 1]
        fy[s + 1] = cr * dy[s + 1] + ci * dx[s + 1]
    for i in range(1, n):
        dux[i] = (fx[i + 1] - fx[i]) * cm
        duy[i] = (fy[i + 1] - fy[i]) * cm + g_dt2


WORK = ("dx", "dy", "il", "il2", "th", "fx", "fy", "wr", "wi", "phi", "px", "py")
"""The work arrays of a chain (:func:`chain_forces`, :func:`chain_drag`), each (n + 2,)."""


@njit(cache=True, error_model="numpy")
def work_arrays(n: int) -> tuple[np.ndarray, ...]:
    """Fresh work arrays of an n-segment chain, in the order of :data:`WORK` (the fittings'
    pads set: unit vectors down)."""
    dx = np.zeros(n + 2)
    dy = np.zeros(n + 2)
    dy[0] = -1.0
    dy[n + 1] = -1.0
    return (dx, dy, np.zeros(n + 2), np.zeros(n + 2), np.zeros(n + 2), np.zeros(n + 2), np.zeros(n + 2),
            np.zeros(n + 2), np.zeros(n + 2), np.zeros(n + 2), np.zeros(n + 2), np.zeros(n + 2))  # fmt: skip


@njit(cache=True, error_model="numpy")
def chain_drag(
    ux: np.ndarray,
    uy: np.ndarray,
    dx: np.ndarray,
    dy: np.ndarray,
    il2: np.ndarray,
    px: np.ndarray,
    py: np.ndarray,
    drag_dt: float,
) -> None:
    """Add ``drag_every`` steps of air drag to the interior velocities (after chain_forces).

    Per node: du = -(C_d rho d_w / 2) l |v_n| v_n / m over the two neighbouring half segments,
    v_n the cross-flow velocity at the segment's middle: with q = Im((u_s + u_(s+1)) conj d)
    (twice that velocity times l dt), du = i drag_dt (|q| q / l^2) d summed over the two
    (``drag_dt`` < 0 carries the constants, the mass and the interval; px, py: work space).
    """
    n = ux.size - 1
    for s in range(n):
        ax, ay = dx[s + 1], dy[s + 1]
        q = (uy[s + 1] + uy[s]) * ax - (ux[s + 1] + ux[s]) * ay
        c = abs(q) * q * il2[s]
        px[s + 1] = ax * c
        py[s + 1] = ay * c
    for i in range(1, n):
        ux[i] -= (py[i + 1] + py[i]) * drag_dt
        uy[i] += (px[i + 1] + px[i]) * drag_dt


@njit(cache=True, error_model="numpy")
def hermite(t: float, t0: float, h: float, y: np.ndarray, v: np.ndarray, first: int, n_samples: int) -> float:
    """Cubic Hermite interpolation of a record of ``n_samples`` samples every h from t0 (values,
    slopes), held constant outside it, given by its part from sample ``first`` on (y, v): the
    part must hold the two samples around t (outside it, it is held at the part's end values,
    as a guard)."""
    x = (t - t0) / h
    i = int(np.floor(x))
    if i < 0:
        i = 0
    if i > n_samples - 2:
        i = n_samples - 2
    s = x - i
    if s < 0.0:
        s = 0.0
    if s > 1.0:
        s = 1.0
    i -= first
    if i < 0:
        i, s = 0, 0.0
    if i > y.size - 2:
        i, s = y.size - 2, 1.0
    s2, s3 = s * s, s * s * s
    return (
        (2 * s3 - 3 * s2 + 1) * y[i]
        + (s3 - 2 * s2 + s) * h * v[i]
        + (-2 * s3 + 3 * s2) * y[i + 1]
        + (s3 - s2) * h * v[i + 1]
    )


@njit(cache=True, error_model="numpy")
def _record(buf: np.ndarray, j: int, o: int, values: np.ndarray, extremes: np.ndarray, count: int) -> None:
    """Reduce ``count`` full-rate values (rows of buf) of output interval o: its last value and
    its two extremes in the order they occurred (first occurrence of each)."""
    for q in range(buf.shape[1]):
        vmax = buf[0, q]
        vmin = buf[0, q]
        imax = 0
        imin = 0
        for k in range(1, count):
            x = buf[k, q]
            if x > vmax:
                vmax = x
                imax = k
            if x < vmin:
                vmin = x
                imin = k
        values[o, q] = buf[count - 1, q]
        if imax <= imin:
            extremes[o, 0, q] = vmax
            extremes[o, 1, q] = vmin
        else:
            extremes[o, 0, q] = vmin
            extremes[o, 1, q] = vmax


@njit(cache=True, error_model="numpy")
def run_line(
    n_steps: int,
    dt: float,
    k_out: int,
    k_lat: int,
    l0: float,
    k_seg: float,
    k_hinge: np.ndarray,
    q0r: np.ndarray,
    q0i: np.ndarray,
    cm: float,
    g_dt2: float,
    ca: float,
    cb: float,
    drag_dt: float,
    drag_every: int,
    z: np.ndarray,
    u: np.ndarray,
    fem_t0: float,
    fem_h: float,
    fem_first: int,
    fem_n: int,
    top_y: np.ndarray,
    top_v: np.ndarray,
    bot_y: np.ndarray,
    bot_v: np.ndarray,
    start_s: float,
    clamped: bool,
    clamp_k: np.ndarray,
    clamp_z: np.ndarray,
    clamp_m: np.ndarray,
    fem_k: float,
    length: float,
    values: np.ndarray,
    extremes: np.ndarray,
    heights: np.ndarray,
    lateral: np.ndarray,
) -> None:
    """Step one chain whose end nodes follow a driving record (line mode), ``n_steps`` steps.

    The ends follow the record's heights (cubic Hermite in its heights and velocities at
    t = start_s + k dt; the arrays hold the record's samples from ``fem_first`` on, of
    ``fem_n`` in all, at least over the run) on x = 0; with ``clamped`` they follow them plus the clamp correction
    delta of :class:`models.dropper.ClampCompliance` (leapfrog of m delta'' + Z delta' + k
    delta = -+(dP - dF_ref), the dashpot on the lagged velocity like the chain's), F_ref the
    record's own spring force fem_k max(y_top - y_bottom - length, 0).

    Outputs (``n_steps`` a whole number of output intervals of ``k_out`` steps): ``values``
    and ``extremes`` (n_out, [2,] 4) of top force, bottom force, top moment, bottom moment;
    ``heights`` (n_out, 2) of the two end nodes; ``lateral`` (n_lat, n + 1) the nodes'
    sideways positions every ``k_lat`` outputs (n_lat may be 0). Row 0 is the initial state.
    """
    n = z.size - 1
    zx, zy, ux, uy = z.real.copy(), z.imag.copy(), u.real.copy(), u.imag.copy()
    dx, dy, il, il2, th, fx, fy, wr, wi, phi, px, py = work_arrays(n)
    moment = np.empty(n + 1)
    tension = np.empty(n)
    dux = np.zeros(n + 1)
    duy = np.zeros(n + 1)
    chain_forces(zx, zy, ux, uy, l0, k_seg, k_hinge, q0r, q0i, cm, g_dt2, ca, cb, dx, dy, il, il2, th, fx, fy, wr, wi,
                 phi, moment, tension, dux, duy, True)  # fmt: skip
    record_lateral = lateral.shape[0] > 0
    values[0, 0] = tension[0]
    values[0, 1] = tension[n - 1]
    values[0, 2] = moment[0]
    values[0, 3] = moment[n]
    for q in range(4):
        extremes[0, 0, q] = values[0, q]
        extremes[0, 1, q] = values[0, q]
    heights[0, 0] = zy[0]
    heights[0, 1] = zy[n]
    if record_lateral:
        for i in range(n + 1):
            lateral[0, i] = zx[i]
    # clamp model: pull P = -Im(force of a segment on its top node): the top clamp's is
    # segment 0's (fy[1]), the bottom clamp's minus segment n-1's (fy[n])
    pull_offset = np.zeros(2)
    delta = np.zeros(2)
    udelta = np.zeros(2)
    c_p = np.zeros(2)
    c_k = np.zeros(2)
    c_z = np.zeros(2)
    if clamped:
        ref0 = fem_k * max(hermite(start_s, fem_t0, fem_h, top_y, top_v, fem_first, fem_n)
                           - hermite(start_s, fem_t0, fem_h, bot_y, bot_v, fem_first, fem_n) - length, 0.0)  # fmt: skip
        pull_offset[0] = -fy[1] - ref0
        pull_offset[1] = -fy[n] - ref0
        for e in range(2):
            m_c = max(clamp_m[e], 4.0 * clamp_z[e] * dt)
            c_p[e] = (-1.0 if e == 0 else 1.0) * dt * dt / m_c
            c_k[e] = clamp_k[e] * dt * dt / m_c
            c_z[e] = clamp_z[e] * dt / m_c
    buf = np.empty((k_out, 4))
    o = 1
    j = 0
    for k in range(n_steps):
        for i in range(1, n):
            ux[i] += dux[i]
            uy[i] += duy[i]
            zx[i] += ux[i]
            zy[i] += uy[i]
        t = start_s + (k + 1) * dt
        r_top = hermite(t, fem_t0, fem_h, top_y, top_v, fem_first, fem_n)
        r_bot = hermite(t, fem_t0, fem_h, bot_y, bot_v, fem_first, fem_n)
        y_top, y_bot = r_top, r_bot
        if clamped:
            y_top += delta[0]
            y_bot += delta[1]
        uy[0] = y_top - zy[0]
        zy[0] = y_top
        uy[n] = y_bot - zy[n]
        zy[n] = y_bot
        chain_forces(zx, zy, ux, uy, l0, k_seg, k_hinge, q0r, q0i, cm, g_dt2, ca, cb, dx, dy, il, il2, th, fx, fy, wr,
                     wi, phi, moment, tension, dux, duy, False)  # fmt: skip
        if clamped:
            ref = fem_k * max(r_top - r_bot - length, 0.0)
            for e in range(2):
                pull = (-fy[1] if e == 0 else -fy[n]) - (ref + pull_offset[e])
                udelta[e] += pull * c_p[e] - delta[e] * c_k[e] - udelta[e] * c_z[e]
                delta[e] += udelta[e]
        if k % drag_every == 0:
            chain_drag(ux, uy, dx, dy, il2, px, py, drag_dt)
        buf[j, 0] = tension[0]
        buf[j, 1] = tension[n - 1]
        buf[j, 2] = moment[0]
        buf[j, 3] = moment[n]
        j += 1
        if j == k_out:
            _record(buf, j, o, values, extremes, k_out)
            heights[o, 0] = zy[0]
            heights[o, 1] = zy[n]
            if record_lateral and o % k_lat == 0:
                for i in range(n + 1):
                    lateral[o // k_lat, i] = zx[i]
            o += 1
            j = 0
    for i in range(n + 1):
        z[i] = complex(zx[i], zy[i])
        u[i] = complex(ux[i], uy[i])


@njit(cache=True, error_model="numpy")
def run_rig(
    n_steps: int,
    dt: float,
    k_out: int,
    k_lat: int,
    l0: float,
    k_seg: float,
    k_hinge: np.ndarray,
    q0r: np.ndarray,
    q0i: np.ndarray,
    cm: float,
    g_dt2: float,
    ca: float,
    cb: float,
    drag_dt: float,
    drag_every: int,
    z: np.ndarray,
    u: np.ndarray,
    rig: np.ndarray,
    start: np.ndarray,
    values: np.ndarray,
    extremes: np.ndarray,
    heights: np.ndarray,
    mass2: np.ndarray,
    lateral: np.ndarray,
) -> None:
    """Step the drop rig (:mod:`models.dropper_rig`): the chain between the top assembly on k1
    and m_c1, with m_c2 hanging from m_c1 on k2, all moving vertically with the chain's ends.

    ``rig``: [k1, k2, c1, c2, s1_static, s2_static, y_top_static, y_bottom_static, y2_static,
    m_top, m_bottom, m2, m_s1, g] (c1, c2 per u = v dt); ``start``: [y_top, y_bottom, y2] at
    release, at rest. Outputs as :func:`run_line`, with a fifth recorded quantity, the sensor
    force F_k1 - m_s1 (g + a_top), and ``mass2`` (n_out,) the height of m_c2.
    """
    n = z.size - 1
    k1, k2, c1, c2 = rig[0], rig[1], rig[2], rig[3]
    s1_static, s2_static, y_ts, y_bs, y2_s = rig[4], rig[5], rig[6], rig[7], rig[8]
    m_top, m_bot, m2, ms1, g = rig[9], rig[10], rig[11], rig[12], rig[13]
    dt2 = dt * dt
    zx, zy, ux, uy = z.real.copy(), z.imag.copy(), u.real.copy(), u.imag.copy()
    dx, dy, il, il2, th, fx, fy, wr, wi, phi, px, py = work_arrays(n)
    moment = np.empty(n + 1)
    tension = np.empty(n)
    dux = np.zeros(n + 1)
    duy = np.zeros(n + 1)
    yt, yb, y2 = start[0], start[1], start[2]
    ut = ub = u2 = 0.0
    at = ab = a2 = 0.0
    record_lateral = lateral.shape[0] > 0
    chain_forces(zx, zy, ux, uy, l0, k_seg, k_hinge, q0r, q0i, cm, g_dt2, ca, cb, dx, dy, il, il2, th, fx, fy, wr, wi,
                 phi, moment, tension, dux, duy, True)  # fmt: skip
    buf = np.empty((k_out, 5))
    o = 1
    j = 0
    for k in range(-1, n_steps):
        if k >= 0:
            for i in range(1, n):
                ux[i] += dux[i]
                uy[i] += duy[i]
                zx[i] += ux[i]
                zy[i] += uy[i]
            ut += at
            ub += ab
            u2 += a2
            yt += ut
            yb += ub
            y2 += u2
            zx[0] = zx[n] = 0.0
            zy[0] = yt
            zy[n] = yb
            ux[0] = ux[n] = 0.0
            uy[0] = ut
            uy[n] = ub
            chain_forces(zx, zy, ux, uy, l0, k_seg, k_hinge, q0r, q0i, cm, g_dt2, ca, cb, dx, dy, il, il2, th, fx, fy,
                         wr, wi, phi, moment, tension, dux, duy, False)  # fmt: skip
            if k % drag_every == 0:
                chain_drag(ux, uy, dx, dy, il2, px, py, drag_dt)
        # the rig's accelerations (times dt^2) and the sensor force
        f1 = k1 * (s1_static - (yt - y_ts)) - c1 * ut
        f_top = f1 + fy[1] - m_top * g
        f2 = k2 * (s2_static + (yb - y_bs) - (y2 - y2_s)) + c2 * (ub - u2)
        f_bot = -fy[n] - f2 - m_bot * g
        a_top = f_top / m_top
        sensor = f1 - ms1 * (g + a_top)
        at, ab, a2 = a_top * dt2, f_bot / m_bot * dt2, (f2 - m2 * g) / m2 * dt2
        if k < 0:
            values[0, 0] = tension[0]
            values[0, 1] = tension[n - 1]
            values[0, 2] = moment[0]
            values[0, 3] = moment[n]
            values[0, 4] = sensor
            for q in range(5):
                extremes[0, 0, q] = values[0, q]
                extremes[0, 1, q] = values[0, q]
            heights[0, 0] = yt
            heights[0, 1] = yb
            mass2[0] = y2
            if record_lateral:
                for i in range(n + 1):
                    lateral[0, i] = zx[i]
            continue
        buf[j, 0] = tension[0]
        buf[j, 1] = tension[n - 1]
        buf[j, 2] = moment[0]
        buf[j, 3] = moment[n]
        buf[j, 4] = sensor
        j += 1
        if j == k_out:
            _record(buf, j, o, values, extremes, k_out)
            heights[o, 0] = yt
            heights[o, 1] = yb
            mass2[o] = y2
            if record_lateral and o % k_lat == 0:
                for i in range(n + 1):
                    lateral[o // k_lat, i] = zx[i]
            o += 1
            j = 0
