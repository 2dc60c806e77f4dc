"""Line mode: every dropper of a catenary run as a multibody chain driven by its two clamps.

The FEM (:mod:`models.dynamics`) gives each dropper's clamp heights and velocities on its own
step; here the top node follows the messenger-wire clamp and the bottom node the contact-wire
clamp (both on one vertical), interpolated to the chain's step with cubic Hermite polynomials
(position and velocity). The chain's unstretched length is the FEM's ``dropper_length_m`` and
its axial stiffness the FEM's dropper stiffness (inferred from its static force and stretch
unless a wire is given), so the statics agree with the FEM up to the dropper's own weight
(the chain's mean tension equals the FEM force; top and bottom differ by the weight).

The driving is one-way: the chain's force does not act back on the wires. That is the
intended use (load histories for fatigue), but it means a snap acts against clamps that follow
the FEM's motion instead of yielding to it.

Window per dropper (:class:`LineWindow`): around its slack episodes in the FEM, where the two
models can differ. Every dropper is stepped on its own (:func:`models.dropper_kernel.run_line`)
at its own stability limit, so its result does not depend on which other droppers are
simulated or how they are shared among worker processes.

Command::

    python -m models.dropper_line --speed 300 --dropper 9 --out FILE.png [--from T0 --to T1] [--rigid] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, fields
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from ._process import MemberDied, died_message, limit_blas_threads, pool_processes, submit_all
from .dropper import (
    Chain,
    ChainHistory,
    ChainSettings,
    ClampCompliance,
    DropperResult,
    DropperWire,
    FloatArray,
    IntArray,
    KernelParameters,
    assemble,
    output_layout,
    own_time_step,
)
from .dropper_kernel import hermite, run_line
from .dropper_wire import ComplexArray
from .dynamics import CatenaryResult
from .line import GRAVITY_M_S2, Line, require, require_non_negative, require_positive
from .records import SteppedRows

LINE_SETTINGS = ChainSettings(output_step_s=5.0e-4, lateral_step_s=5.0e-3)
"""Line-mode defaults: samples every 0.5 ms (extremes over every step kept), shapes every 5 ms."""


MIN_LEAD_S = 0.2
"""The shortest lead of a dropper's window before its first slack [s]. Measured on the EN 50318
line at 300 km/h, every dropper's damage against the default 0.25 s: lead 0.26 s x 0.97-1.03,
0.20 s x 0.93-1.13, 0.50 s x 0.93-1.09, the whole record x 0.90-1.09 (the spread of a slack
dropper's snaps), but 0.15 s x 0.50-1.54 and 0.10 s x 0.55-2.79: the chain starts from its static
shape and its bow at the first slack is then short of the whole record's (a mid-node 328 / 192 um
against 425 um)."""


@dataclass(frozen=True)
class LineWindow:
    """How each dropper's window is cut from the catenary record.

    ``basis="slack"`` (default): the multibody model runs where it differs from the FEM's
    tension-only spring, around the dropper's slack episodes: from ``lead_s`` before the FEM
    dropper first goes slack (or comes within ``slack_margin_m`` of it) to ``settle_s`` after it
    is last taut again; a dropper that never does gets the same window around its least
    stretched instant. Outside the window the dropper is taut and the two models agree (see
    the comparison tests), so the load history for fatigue is the FEM force there
    (:func:`spliced_history`). Without it the windows of a lightly damped line would run to
    the end of the record: the wires ring on by 10-50 mm long after the pantograph has passed.

    ``basis="motion"``: from where the ends first move more than ``threshold_m`` from their
    static heights (minus ``lead_s``) to where they last do (plus ``settle_s``).
    """

    basis: str = "slack"
    lead_s: float = 0.25
    """At least :data:`MIN_LEAD_S`: the chain starts from its static shape, and needs the lead to
    take up the bow the moving clamps give it before the dropper goes slack (docs/dropper.md)."""
    settle_s: float = 0.3
    slack_margin_m: float = 0.0
    threshold_m: float = 5.0e-4

    def __post_init__(self) -> None:
        require(self.basis in ("slack", "motion"), "basis", f"must be 'slack' or 'motion', got {self.basis!r}")
        require_non_negative(self.lead_s, "lead_s")
        require(
            self.lead_s >= MIN_LEAD_S,
            "lead_s",
            f"must be >= {MIN_LEAD_S:g} s, got {self.lead_s:g}: with a shorter lead the chain starts too close to "
            "the slack, without the bow the moving clamps give it, and a dropper's damage moves by x 0.5-2.8 "
            "(measured at 0.10-0.15 s on the EN 50318 line; docs/dropper.md)",
        )
        require_non_negative(self.settle_s, "settle_s")
        require_non_negative(self.slack_margin_m, "slack_margin_m")
        require_positive(self.threshold_m, "threshold_m")


def dropper_windows(
    catenary: CatenaryResult, droppers: Sequence[int] | IntArray, window: LineWindow
) -> tuple[FloatArray, FloatArray]:
    """Start and end times [s] of each dropper's window on the catenary record (LineWindow)."""
    idx = np.asarray(droppers, dtype=np.int64)
    t = catenary.time_s
    first = np.zeros(idx.size, dtype=np.int64)
    last = np.zeros(idx.size, dtype=np.int64)
    for b0 in range(0, idx.size, 8):  # a few rows at a time: the temporaries stay in the cache
        rows = idx[b0 : b0 + 8]
        top = catenary.mw_height_m[rows]
        bot = catenary.cw_height_m[rows]
        if window.basis == "motion":
            flagged = np.maximum(np.abs(top - top[:, :1]), np.abs(bot - bot[:, :1])) > window.threshold_m
        else:
            gap = top - bot - catenary.dropper_length_m[rows, None]
            flagged = gap <= window.slack_margin_m
            never = ~flagged.any(axis=1)
            flagged[never, np.argmin(gap[never], axis=1)] = True
        any_flag = flagged.any(axis=1)
        first[b0 : b0 + 8] = np.where(any_flag, flagged.argmax(axis=1), 0)
        last[b0 : b0 + 8] = np.where(any_flag, t.size - 1 - flagged[:, ::-1].argmax(axis=1), 0)
    start = np.maximum(t[first] - window.lead_s, t[0])
    end = np.minimum(t[last] + window.settle_s, t[-1])
    end = np.maximum(end, np.minimum(start + window.settle_s, t[-1]))
    return start, end


AMBIENT_SIDEWAYS_M = 1.0e-3
"""RMS of a dropper's ambient sideways motion in its first mode before a train arrives [m].

An assumption, not a measurement (none was found): wind and the trains before leave every
dropper swinging sideways by millimetres, far below its 40-70 mm bow when it goes slack and
above the planar model's exact rest. Its role is to sample the phase of the swing when a
dropper snaps taut, which no input fixes (docs/dropper.md, Convergence); the ensemble mean is
insensitive to its size (docs/lives.md)."""


def ambient_sideways_states(rng: np.random.Generator, n: int, rms_m: float = AMBIENT_SIDEWAYS_M) -> FloatArray:
    """(n, 2) ambient sideways states (a, b) of n droppers (:func:`simulate_line`'s ``sideways_m``).

    The wind-driven sideways vibration of a lightly damped dropper is a stationary, narrowband
    Gaussian process in its first mode; at any instant its position and velocity / omega_1 are
    independent and normal with the same variance: a, b ~ N(0, rms^2).
    """
    require_non_negative(rms_m, "rms_m")
    return rms_m * rng.standard_normal((n, 2))


def spliced_history(
    result: DropperResult, catenary: CatenaryResult, k: int, name: str, steps: slice | None = None
) -> FloatArray:
    """A whole-record, peak-preserving history of dropper k of ``result`` for fatigue.

    ``name``: "top_force", "bottom_force", "top_moment" or "bottom_moment". Inside the window
    the multibody extremes of every output interval; before and after it, where the dropper is
    taut, the FEM's spring force plus half the dropper's weight at the top and minus half at the
    bottom (the massless FEM spring carries the chain's mean tension: the static forces at the
    chain's ends are the FEM's -+ half its weight, so the history is continuous at the window's
    edges; before, the whole weight at the top and none at the bottom left a step of half the
    weight, 0.2-0.4 N, at each edge) or, for moments, the multibody's value at the window's edge.

    ``steps``: only these catenary steps of it (the same values as slicing the whole record),
    from at or before the window's first to at or after its last (:func:`multibody_steps`).
    """
    idx = int(result.dropper_index[k])
    window = result.peak_history(name, k)
    window = window[~np.isnan(window)]
    first, stop = multibody_steps(result, catenary, k)
    lo, hi = (0, catenary.time_s.size) if steps is None else (steps.start, steps.stop)
    require(lo <= first and hi >= stop, "steps", f"must hold the multibody window [{first}, {stop}), got [{lo}, {hi})")
    if name.endswith("force"):
        fem = catenary.dropper_force_n
        before, after = fem.row(idx, lo, first), fem.row(idx, stop, hi)
        half_weight = 0.5 * (result.static_top_force_n[k] - result.static_bottom_force_n[k])
        offset = half_weight if name == "top_force" else -half_weight
        return np.concatenate([before + offset, window, after + offset])
    return np.concatenate([np.full(first - lo, window[0]), window, np.full(hi - stop, window[-1])])


def multibody_steps(result: DropperResult, catenary: CatenaryResult, k: int) -> tuple[int, int]:
    """The catenary steps [first, stop) that dropper k's multibody window covers."""
    t = catenary.time_s
    valid = result.time_s[k][~np.isnan(result.time_s[k])]
    t0, t1 = float(valid[0]), float(result.time_s[k][int(result.n_samples[k]) - 1])
    return int(np.searchsorted(t, t0, side="left")), int(np.searchsorted(t, t1, side="right"))


def infer_dropper_stiffness_n_m(catenary: CatenaryResult) -> float:
    """The FEM's dropper stiffness: force over stretch at the first step, both of that one state
    (median over the taut droppers). Not the static force of the line without the train: with
    the pantographs on the wire from the start (``pantograph_start="all_on_wire"``) the first
    step's stretch is already theirs, and the ratio of the two states was off by up to 17 % on a
    short line."""
    stretch = catenary.mw_height_m[:, 0] - catenary.cw_height_m[:, 0] - catenary.dropper_length_m
    force = np.array([catenary.dropper_force_n.row(i, 0, 1)[0] for i in range(len(catenary.dropper_force_n))])
    ok = (stretch > 0) & (force > 0)
    require(bool(np.any(ok)), "catenary", "no dropper is stretched at the first step")
    return float(np.median(force[ok] / stretch[ok]))


def clamp_compliance(line: Line, catenary: CatenaryResult, droppers: Sequence[int] | IntArray) -> ClampCompliance:
    """Driving-point model of the wires at the clamps of the given droppers (from the line).

    m: the line's clamp masses; Z = 2 sqrt(T rho) (a string on both sides of the clamp);
    k = T (1/a + 1/b) with a, b the
    distances to the neighbouring points the wire hangs from: droppers and supports for the
    messenger wire, droppers for the contact wire (its steady arms are hinged and hold a
    constant force); a stitch dropper's upper clamp sees the stitch wire (its tension, its
    clamps and stitch droppers as neighbours). A local approximation: the other droppers and the pantograph do not see
    the correction.
    """
    idx = np.asarray(droppers, dtype=np.int64)
    table = line.modelled_spans()
    inner_x = np.array([start + p for k, start, _ in table if 1 <= k <= line.n_spans for p in line.span_droppers(k)[0]])
    require(
        inner_x.size == catenary.dropper_x_m.size and bool(np.allclose(inner_x, catenary.dropper_x_m, atol=1e-6)),
        "clamps",
        f"the line's droppers ({inner_x.size}) are not those of the catenary run ({catenary.dropper_x_m.size}, at "
        "the same positions): give the line the catenary was simulated on",
    )
    first, last = table[0], table[-1]
    # the modelled spans and one more copy beyond each end (every dropper has two neighbours)
    if line.spans is None:  # the arithmetic of the uniform line: span starts k L
        spans = range(first[0] - 1, last[0] + 2)  # span k starts at (k - 1) L
        starts = [(min(max(k, first[0]), last[0]), (k - 1) * line.span_length_m) for k in spans]
    else:
        starts = [(first[0], first[1] - first[2].length_m)] + [(k, start) for k, start, _ in table]
        starts.append((last[0], last[1] + last[2].length_m))
    drops = [(start + p, on) for k, start in starts for p, on in zip(*line.span_droppers(k), strict=True)]
    drop_x = np.array([p for p, _ in drops])
    stitch_x = np.array([p for p, on in drops if on])
    sup_x = np.array([start for _, start in starts] + [starts[-1][1] + last[2].length_m])
    x = catenary.dropper_x_m[idx]
    on_stitch = np.array([on for k in range(1, line.n_spans + 1) for on in line.span_droppers(k)[1]], dtype=bool)[idx]

    def gaps(points: FloatArray, at: FloatArray) -> FloatArray:
        pts = np.sort(points)
        left = np.array([pts[pts < xi - 1e-9].max() for xi in at])
        right = np.array([pts[pts > xi + 1e-9].min() for xi in at])
        return 1.0 / (at - left) + 1.0 / (right - at)

    mw, cw = line.messenger, line.contact
    st = line.stitch_wire
    clamps = np.empty(0) if st is None else np.concatenate([sup_x - 0.5 * st.length_m, sup_x + 0.5 * st.length_m])
    mw_points = np.concatenate([[p for p, on in drops if not on], sup_x, clamps])
    k_top = mw.tension_n * gaps(mw_points, x)
    z_top = np.full(idx.size, 2.0 * math.sqrt(mw.tension_n * mw.mass_per_length_kg_m))
    if st is not None and on_stitch.any():  # a stitch dropper hangs from the stitch wire between its clamps
        k_top[on_stitch] = st.tension_n * gaps(np.concatenate([stitch_x, clamps]), x[on_stitch])
        z_top[on_stitch] = 2.0 * math.sqrt(st.tension_n * st.mass_per_length_kg_m)
    k = np.vstack([k_top, cw.tension_n * gaps(drop_x, x)])
    z = np.vstack([z_top, np.full(idx.size, 2.0 * math.sqrt(cw.tension_n * cw.mass_per_length_kg_m))])
    m = np.vstack([np.full(idx.size, line.dropper_clamp_mass_mw_kg), np.full(idx.size, line.dropper_clamp_mass_cw_kg)])
    return ClampCompliance(k, z, m)


@dataclass(frozen=True)
class _Record:
    """The few CatenaryResult arrays a batch needs (what a worker process receives)."""

    time_s: FloatArray
    time_step_s: float
    mw_height_m: SteppedRows
    mw_velocity_m_s: SteppedRows
    cw_height_m: SteppedRows
    cw_velocity_m_s: SteppedRows
    dropper_length_m: FloatArray


STATICS_BATCH = 16
"""Droppers whose starting statics are solved together (:func:`_start_equilibria`)."""


def _part_start(start_s: float, t0: float, h: float, n_fem: int) -> int:
    """The first record sample a dropper's run from ``start_s`` reads: two before the start's."""
    return min(max(int(np.floor((start_s - t0) / h)) - 2, 0), max(n_fem - 2, 0))


def _start_equilibria(
    cat: _Record, droppers: IntArray, starts: FloatArray, wire: DropperWire, n_segments: int
) -> ComplexArray:
    """The chains of ``droppers`` in static equilibrium between their clamps at their windows'
    starts, (len, n + 1) complex, solved as one batch of chains. Each chain's Newton iteration is
    its own (a converged chain is left as it is; every array operation is row by row), so each
    result is bit for bit the one of the chain alone; the batch only shares the interpreter's
    overhead, which was most of a single chain's cost."""
    t0, h, n_fem = float(cat.time_s[0]), cat.time_step_s, cat.time_s.size
    ends = np.empty((2, droppers.size), dtype=complex)
    for k, (j, start) in enumerate(zip(droppers.tolist(), starts.tolist(), strict=True)):
        # the two samples around the start, and their neighbours (what the run reads there)
        first = _part_start(start, t0, h, n_fem)
        last = min(first + 5, n_fem)
        for e, (y, v) in enumerate(((cat.mw_height_m, cat.mw_velocity_m_s), (cat.cw_height_m, cat.cw_velocity_m_s))):
            ends[e, k] = 1j * hermite(start, t0, h, y.row(j, first, last), v.row(j, first, last), first, n_fem)
    chain = Chain(cat.dropper_length_m[droppers], wire, n_segments)
    return chain.equilibrium(ends[0], ends[1])


def _simulate_one(
    cat: _Record,
    j: int,
    wire: DropperWire,
    settings: ChainSettings,
    window: tuple[float, float],
    clamps: ClampCompliance | None,
    fem_stiffness_n_m: float,
    start_state: ComplexArray,
    sideways_m: tuple[float, float] | None = None,
) -> ChainHistory:
    """Dropper j of the record over its window [start, end] s, on its own step (its stability
    limit): nothing in it depends on which other droppers are simulated, or where.

    ``sideways_m`` = (a, b): an ambient sideways state at the window's start, in the first taut
    sideways mode: x = a sin(pi s / L), v = b omega_1 sin(pi s / L), omega_1 = (pi / L)
    sqrt(T / mu) at the starting tension (:func:`ambient_sideways_states`). ``start_state``: the
    chain's static equilibrium between the clamps at the start (:func:`_start_equilibria`)."""
    start, end = window
    length = float(cat.dropper_length_m[j])
    chain = Chain([length], wire, settings.n_segments)
    dt = float(own_time_step(chain, settings)[0])
    n_steps = max(round((end - start) / dt), 1)
    k_out, n_out, k_lat, n_lat = output_layout(dt, n_steps, settings)
    n_steps = (n_out - 1) * k_out
    t0, h, n_fem = float(cat.time_s[0]), cat.time_step_s, cat.time_s.size
    # the record's samples around the run only [first, last): the run reads no others
    first = _part_start(start, t0, h, n_fem)
    last = max(min(int(np.floor((start + n_steps * dt - t0) / h)) + 3, n_fem), first + 2)
    top_y, top_v = cat.mw_height_m.row(j, first, last), cat.mw_velocity_m_s.row(j, first, last)
    bot_y, bot_v = cat.cw_height_m.row(j, first, last), cat.cw_velocity_m_s.row(j, first, last)
    z = start_state.copy()
    # the ends may already move: start every node with the velocity that interpolates the two
    # ends' along the chain (a rigid-like motion), not at rest, to avoid a spurious jerk
    x = (start - t0) / h
    i = min(max(int(np.floor(x)), 0), n_fem - 2)
    s = min(max(x - i, 0.0), 1.0)
    v_top = top_v[i - first] * (1 - s) + top_v[i + 1 - first] * s
    v_bot = bot_v[i - first] * (1 - s) + bot_v[i + 1 - first] * s
    frac = np.linspace(0.0, 1.0, chain.n + 1)
    u = (1j * (v_top * (1.0 - frac) + v_bot * frac)).astype(np.complex128) * dt
    if sideways_m is not None:
        shape = np.sin(np.pi * frac)
        mu = wire.mass_per_length_kg_m
        tension = max(float(chain.segment_state(z[None])["tension_n"].mean()), mu * GRAVITY_M_S2 * length)
        omega = np.pi / length * np.sqrt(tension / mu)
        z = z + sideways_m[0] * shape
        u = u + sideways_m[1] * omega * shape * dt
    values = np.empty((n_out, 4))
    extremes = np.empty((n_out, 2, 4))
    heights = np.empty((n_out, 2))
    lateral = np.empty((n_lat if settings.record_lateral else 0, chain.n + 1))
    c = clamps if clamps is not None else ClampCompliance(np.zeros((2, 1)), np.ones((2, 1)), np.zeros((2, 1)))
    run_line(
        n_steps, dt, k_out, k_lat, *KernelParameters.of(chain, 0, dt).args(), z, u,
        t0, h, first, n_fem, top_y, top_v, bot_y, bot_v, start,
        clamps is not None, c.stiffness_n_m[:, 0].copy(), c.impedance_n_s_m[:, 0].copy(), c.mass_kg[:, 0].copy(),
        fem_stiffness_n_m, length, values, extremes, heights, lateral,
    )  # fmt: skip
    return ChainHistory(values, extremes, heights, lateral, values[0, :2].copy(), dt, n_steps, k_out, k_lat)


def _simulate_batch(
    cat: _Record,
    droppers: IntArray,
    wire: DropperWire,
    settings: ChainSettings,
    windows: tuple[FloatArray, FloatArray],
    clamps: ClampCompliance | None,
    fem_stiffness_n_m: float,
    progress: Callable[[float], None] | None = None,
    sideways_m: FloatArray | None = None,
) -> list[ChainHistory]:
    """The droppers one after another (in the caller or in a worker process); ``progress``
    gets the share of the batch's dropper-seconds done after each dropper."""
    start, end = windows
    weight = np.cumsum(end - start) / max(float(np.sum(end - start)), 1e-300)
    out = []
    for b0 in range(0, droppers.size, STATICS_BATCH):
        part = slice(b0, b0 + STATICS_BATCH)  # these droppers' starting statics, as one batch
        statics = _start_equilibria(cat, droppers[part], start[part], wire, settings.n_segments)
        for k in range(b0, b0 + statics.shape[0]):
            one = None if clamps is None else clamps.take([k])
            side = None if sideways_m is None else (float(sideways_m[k, 0]), float(sideways_m[k, 1]))
            window = (float(start[k]), float(end[k]))
            z0 = statics[k - b0]
            out.append(_simulate_one(cat, int(droppers[k]), wire, settings, window, one, fem_stiffness_n_m, z0, side))
            if progress is not None:
                progress(float(weight[k]))
    return out


class _Stopped(Exception):
    """A worker's batch stopped because the caller's progress callback raised."""


_SHARED: dict[str, Any] = {}
"""In a batch worker process: the caller's shared progress slots and stop flag."""


def _attach_shared(shares: Any, stop: Any) -> None:
    """Pool initializer: shared memory is handed to a worker when it starts (inheritance).

    The worker's BLAS is kept to one thread: a forked worker inherits the parent's BLAS thread
    pool, whose idle threads spin after every call (the chain's statics use LAPACK) and took
    the other worker's core; with two workers each ran 7 times slower."""
    limit_blas_threads()  # and PR_SET_PDEATHSIG: the worker ends with its parent
    _SHARED["shares"], _SHARED["stop"], _SHARED["parent"] = shares, stop, os.getppid()


def _simulate_batch_shared(
    slot: int,
    cat: _Record,
    droppers: IntArray,
    wire: DropperWire,
    settings: ChainSettings,
    windows: tuple[FloatArray, FloatArray],
    clamps: ClampCompliance | None,
    fem_stiffness_n_m: float,
    sideways_m: FloatArray | None,
) -> list[ChainHistory]:
    """:func:`_simulate_batch` in a worker process, its progress in ``shares[slot]`` (shared
    memory the caller reads); stops after the current dropper once the caller sets ``stop``."""
    shares, stop, parent = _SHARED["shares"], _SHARED["stop"], _SHARED["parent"]

    def progress(fraction: float) -> None:
        shares[slot] = fraction
        if stop.value:
            raise _Stopped
        if os.getppid() != parent:  # orphaned (where PR_SET_PDEATHSIG is not): nobody reads the result
            os._exit(3)

    return _simulate_batch(cat, droppers, wire, settings, windows, clamps, fem_stiffness_n_m, progress, sideways_m)


def _split_batches(cost: FloatArray, workers: int) -> list[IntArray]:
    """Positions split into ``workers`` batches of similar total cost (longest first, each to the
    least loaded batch). The split only sets how the work is shared: every dropper's result is
    its own, whichever batch runs it."""
    load = np.zeros(workers)
    members: list[list[int]] = [[] for _ in range(workers)]
    for k in np.argsort(-cost, kind="stable"):
        w = int(np.argmin(load))
        members[w].append(int(k))
        load[w] += cost[k]
    return [np.array(sorted(m), dtype=np.int64) for m in members if m]


def simulate_line(
    catenary: CatenaryResult,
    droppers: Sequence[int] | IntArray | None = None,
    *,
    clamps: Line | Literal["rigid"],
    wire: DropperWire | None = None,
    settings: ChainSettings | None = None,
    window: LineWindow | None = None,
    workers: int = 1,
    progress: Callable[[float], None] | None = None,
    sideways_m: npt.ArrayLike | None = None,
) -> DropperResult:
    """Multibody load histories of the droppers of a catenary run (the service's entry point).

    ``droppers``: indices into the catenary's droppers (default: all). ``wire``: default
    :class:`DropperWire` with the FEM's dropper stiffness. ``clamps`` (required, no default:
    the choice moves peak forces by a factor of 2-3): the :class:`Line` the catenary run
    simulated, whose wires the clamps yield through to the chain's extra pull (their local
    impedance, :func:`clamp_compliance`), or ``"rigid"``: the clamps follow the record exactly
    (a 1.01 m dropper then peaks at ~760 N against ~280 N with the wires' compliance).
    ``workers`` > 1 shares the droppers among that many processes. ``progress(fraction)`` is
    called as the droppers are done (about every 0.1 s of wall time with workers); an exception
    it raises (a cancelled job) stops every batch after its current dropper and propagates.
    Deterministic: each dropper is stepped on its own, at its own stability limit, so its result
    is the same alone, with any other droppers and with any number of workers, bit for bit.
    ``sideways_m`` (n_droppers, 2): each dropper's ambient sideways state at its window's start
    (modal amplitudes of position and velocity, :func:`ambient_sideways_states`); default at
    rest in the plane.
    """
    t0 = time.perf_counter()
    require(
        isinstance(clamps, Line) or (isinstance(clamps, str) and clamps == "rigid"),
        "clamps",
        f"must be the simulated Line (compliant clamps) or 'rigid', got {clamps!r}",
    )
    for name, value, kind in (
        ("wire", wire, DropperWire),
        ("settings", settings, ChainSettings),
        ("window", window, LineWindow),
    ):
        require(value is None or isinstance(value, kind), name, f"must be a {kind.__name__} or None, got {value!r}")
    n_all = catenary.dropper_length_m.size
    if droppers is not None:
        given = list(droppers)
        for k, i in enumerate(given):
            require(
                isinstance(i, int | np.integer) and not isinstance(i, bool | np.bool_),
                f"droppers[{k}]",
                f"must be a whole dropper index, got {i!r}",
            )
        require(len(set(int(i) for i in given)) == len(given), "droppers", "each dropper at most once")
    idx = np.arange(n_all) if droppers is None else np.asarray(given, dtype=np.int64)
    require(idx.size >= 1, "droppers", "select at least one dropper")
    for i in idx:
        require(0 <= int(i) < n_all, "droppers", f"index {int(i)} outside 0..{n_all - 1}")
    require(
        isinstance(workers, int) and not isinstance(workers, bool) and workers >= 1,
        "workers",
        f"must be an integer >= 1, got {workers!r}",
    )
    k_fem = infer_dropper_stiffness_n_m(catenary)
    if wire is None:
        wire = DropperWire(axial_stiffness_n_m=k_fem)
    settings = settings or LINE_SETTINGS
    window = window or LineWindow()
    compliance = None if isinstance(clamps, str) else clamp_compliance(clamps, catenary, idx)
    arrays = _Record(**{f.name: getattr(catenary, f.name) for f in fields(_Record)})
    start, end = dropper_windows(catenary, idx, window)
    side = None
    if sideways_m is not None:
        side = np.asarray(sideways_m, dtype=float)
        require(side.shape == (idx.size, 2), "sideways_m", f"must have shape ({idx.size}, 2), got {side.shape}")
        require(bool(np.all(np.isfinite(side))), "sideways_m", "must be finite")
    chain = Chain(catenary.dropper_length_m[idx], wire, settings.n_segments)
    if workers == 1 or idx.size == 1:
        runs = _simulate_batch(arrays, idx, wire, settings, (start, end), compliance, k_fem, progress, side)
    else:
        cost = (end - start) / own_time_step(chain, settings)
        batches = _split_batches(cost, min(workers, idx.size))
        parts = _run_batches(arrays, idx, batches, wire, settings, (start, end), compliance, k_fem, progress, side)
        runs = [None] * idx.size  # type: ignore[list-item]
        for batch, part in zip(batches, parts, strict=True):
            for k, run in zip(batch, part, strict=True):
                runs[int(k)] = run
    note = (
        "clamps: the FEM record plus the wires' local compliance (clamp mass, 2 sqrt(T rho), T (1/a + 1/b))"
        if compliance is not None
        else "clamps: rigid, the FEM record (clamps='rigid'): a persistent sideways swing then stretches the dropper"
    )
    return assemble(
        chain.length_m, chain.node_arc_m, settings.n_segments, runs, start, idx, time.perf_counter() - t0,
        notes=(note,),
    )  # fmt: skip


def _run_batches(
    arrays: _Record,
    idx: IntArray,
    batches: list[IntArray],
    wire: DropperWire,
    settings: ChainSettings,
    windows: tuple[FloatArray, FloatArray],
    clamps: ClampCompliance | None,
    k_fem: float,
    progress: Callable[[float], None] | None,
    sideways_m: FloatArray | None,
) -> list[list[ChainHistory]]:
    """The batches in parallel worker processes, their progress read from shared memory."""
    start, end = windows
    ctx = get_context("fork")
    shares, stop = ctx.Array("d", len(batches), lock=False), ctx.Value("b", 0, lock=False)
    weight = np.array([np.sum(end[b] - start[b]) for b in batches])
    weight = weight / weight.sum()
    with ProcessPoolExecutor(
        max_workers=len(batches), mp_context=ctx, initializer=_attach_shared, initargs=(shares, stop)
    ) as pool:
        calls = [
            (
                _simulate_batch_shared,
                k,
                arrays,
                idx[b],
                wire,
                settings,
                (start[b], end[b]),
                None if clamps is None else clamps.take(b),
                k_fem,
                None if sideways_m is None else sideways_m[b],
            )
            for k, b in enumerate(batches)
        ]
        futures = submit_all(pool, calls, "a dropper batch process")
        pending: set[Future[list[ChainHistory]]] = set(futures)
        try:
            while pending:
                _, pending = wait(pending, timeout=0.1)
                if progress is not None:
                    progress(float(np.dot(weight, np.asarray(shares[:]))))
            return [f.result() for f in futures]
        except BrokenProcessPool as exc:  # one was killed (out of memory?): say which way it died
            raise MemberDied(died_message(pool_processes(pool), "a dropper batch process")) from exc
        except BaseException:
            stop.value = 1  # the batches end after their current dropper; the pool then shuts down
            raise


# --------------------------------------------------------------------------------------------
# Comparison with the FEM's tension-only spring


def fem_force_on(result: DropperResult, catenary: CatenaryResult, k: int) -> FloatArray:
    """The FEM's dropper force of result's dropper k, linearly interpolated to its samples."""
    n = int(result.n_samples[k])
    d = int(result.dropper_index[k])
    return np.interp(result.time_s[k, :n], catenary.time_s, catenary.dropper_force_n[d])


def _correlation(a: FloatArray, b: FloatArray, mask: npt.NDArray[np.bool_]) -> float:
    if np.count_nonzero(mask) < 3 or np.std(a[mask]) == 0 or np.std(b[mask]) == 0:
        return math.nan
    return float(np.corrcoef(a[mask], b[mask])[0, 1])


def compare_with_fem(
    result: DropperResult, catenary: CatenaryResult, retighten_window_s: float = 0.05
) -> list[dict[str, float]]:
    """Per dropper: correlations and peaks of the multibody and FEM forces.

    The multibody force compared is the mean of the two end forces (its static value equals
    the FEM's). ``taut``: samples where the FEM dropper is in tension and has been for
    ``retighten_window_s``; ``retightening``: samples within ``retighten_window_s`` after the FEM
    dropper re-tightens from slack. ``share_near_retightening``: the share of the squared
    difference that falls in the re-tightening samples.
    """
    rows = []
    for k in range(result.n_droppers):
        n = int(result.n_samples[k])
        t = result.time_s[k, :n]
        f_mb = 0.5 * (result.top_force_n[k, :n] + result.bottom_force_n[k, :n])
        f_fem = fem_force_on(result, catenary, k)
        d = int(result.dropper_index[k])
        slack = catenary.dropper_force_n[d] <= 0.0
        ct = catenary.time_s
        retight = ct[1:][slack[:-1] & ~slack[1:]]
        last_slack = np.interp(t, ct, np.maximum.accumulate(np.where(slack, ct, -np.inf)))
        slack_s = np.interp(t, ct, slack.astype(float)) > 0
        near = np.zeros(n, dtype=bool)
        for tr in retight:
            near |= (t >= tr) & (t <= tr + retighten_window_s)
        taut = ~slack_s & ~near & (t - last_slack > retighten_window_s)
        diff2 = (f_mb - f_fem) ** 2
        top_ex, bot_ex = result.top_force_extremes_n[k], result.bottom_force_extremes_n[k]
        peak_mb = max(float(np.nanmax(top_ex)), float(np.nanmax(bot_ex)))
        total2 = float(np.sum(diff2))

        rows.append(
            {
                "dropper": float(d),
                "length_m": float(result.length_m[k]),
                "x_m": float(catenary.dropper_x_m[d]),
                "window_s": float(t[-1] - t[0]),
                "fem_slack_s": float(np.count_nonzero(slack) * catenary.time_step_s),
                "retightenings": float(retight.size),
                "correlation": _correlation(f_mb, f_fem, np.ones(n, dtype=bool)),
                "correlation_taut": _correlation(f_mb, f_fem, taut),
                "rms_diff_taut_n": float(np.sqrt(np.mean(diff2[taut]))) if np.any(taut) else math.nan,
                "rms_diff_retightening_n": float(np.sqrt(np.mean(diff2[near]))) if np.any(near) else math.nan,
                "share_near_retightening": float(np.sum(diff2[near])) / total2 if total2 > 0 else math.nan,
                "share_time_near_retightening": float(np.mean(near)),
                "peak_multibody_n": peak_mb,
                "peak_fem_n": float(np.max(catenary.dropper_force_n[d])),
                "min_multibody_n": min(float(np.nanmin(top_ex)), float(np.nanmin(bot_ex))),
                "max_lateral_mm": (
                    1000.0 * float(np.nanmax(np.abs(result.lateral_m[k]))) if result.lateral_m.size else math.nan
                ),
            }
        )
    return rows


def plot_comparison(
    result: DropperResult, catenary: CatenaryResult, k: int, path: Path, t_range: tuple[float, float] | None = None
) -> None:
    """Multibody end forces next to the FEM's spring force, the end gap and the sideways motion."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = int(result.n_samples[k])
    t = result.time_s[k, :n]
    d = int(result.dropper_index[k])
    f_fem = fem_force_on(result, catenary, k)
    fig, axs = plt.subplots(3, 1, figsize=(8.5, 8.0), sharex=True, gridspec_kw={"height_ratios": [2.2, 1, 1.2]})
    ax = axs[0]
    ex = result.top_force_extremes_n[k, :n]
    ax.fill_between(t, ex.min(axis=1), ex.max(axis=1), color="C0", alpha=0.3, lw=0)
    ax.plot(t, result.top_force_n[k, :n], color="C0", lw=0.9, label="multibody, top (MW clamp)")
    ax.plot(t, result.bottom_force_n[k, :n], color="C2", lw=0.7, alpha=0.8, label="multibody, bottom (CW clamp)")
    ax.plot(t, f_fem, color="C3", lw=1.2, ls="--", label="FEM tension-only spring")
    ax.set_ylabel("dropper force [N]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title(
        f"Dropper {d} (x = {catenary.dropper_x_m[d]:.2f} m, L = {result.length_m[k]:.3f} m), "
        f"{3.6 * catenary.speed_m_s:.0f} km/h"
    )
    gap = result.top_height_m[k, :n] - result.bottom_height_m[k, :n] - result.length_m[k]
    axs[1].plot(t, 1000 * gap, color="k", lw=0.8)
    axs[1].axhline(0, color="0.5", lw=0.6)
    axs[1].set_ylabel("clamp distance - L [mm]")
    axs[1].grid(alpha=0.3)
    lat_t = result.lateral_time_s[k]
    lat = result.lateral_m[k]
    keep = np.all(np.isfinite(lat), axis=1)
    mid = lat.shape[1] // 2
    for node, lab in ((lat.shape[1] // 4, "quarter"), (mid, "middle"), (3 * lat.shape[1] // 4, "three quarters")):
        axs[2].plot(lat_t[keep], 1000 * lat[keep, node], lw=0.8, label=lab)
    axs[2].set_ylabel("sideways [mm]")
    axs[2].set_xlabel("time [s]")
    axs[2].grid(alpha=0.3)
    axs[2].legend(fontsize=8, loc="upper right")
    if t_range is not None:
        axs[2].set_xlim(*t_range)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


MIN_CLI_SPEED_KMH = 20.0
"""The slowest train the command simulates (108 s of passage, 108 000 steps)."""


def main(argv: list[str] | None = None) -> int:
    from .en50318 import run_reference
    from .presets import EN50318_LINE

    parser = argparse.ArgumentParser(prog="python -m models.dropper_line", description=__doc__.split("\n")[0])
    parser.add_argument("--speed", type=float, default=300.0, help="km/h (EN 50318 reference line)")
    parser.add_argument("--dropper", type=int, default=9, help="dropper index on the line")
    parser.add_argument("--out", type=Path, required=True, help="PNG file")
    parser.add_argument("--from", dest="t_from", type=float, default=None, help="plot from [s]")
    parser.add_argument("--to", dest="t_to", type=float, default=None, help="plot to [s]")
    parser.add_argument("--rigid", action="store_true", help="clamps follow the FEM rigidly (no wire compliance)")
    parser.add_argument("--json", action="store_true", help="print the comparison as JSON")
    args = parser.parse_args(argv)
    if 0 < args.speed < MIN_CLI_SPEED_KMH:  # 0, negative, NaN: run_reference names them
        parser.error(
            f"--speed {args.speed:g}: below {MIN_CLI_SPEED_KMH:g} km/h the passage of the 600 m line takes more "
            "steps than the command runs (1 km/h: 2.2 million, and GBs)"
        )
    n_droppers = EN50318_LINE.n_spans * len(EN50318_LINE.dropper_positions_m)
    if not 0 <= args.dropper < n_droppers:  # before the passage is simulated
        parser.error(f"--dropper: 0..{n_droppers - 1} (the EN 50318 line's droppers)")
    out = args.out
    if out.is_dir() or not out.parent.is_dir() or out.suffix.lower() != ".png":
        parser.error(f"--out {out}: must be a .png file in an existing directory")
    try:
        catenary, _ = run_reference(args.speed)
    except ValueError as exc:  # a speed the line cannot take (km/h here, as given)
        parser.error(f"--speed {args.speed:g}: {str(exc).partition(': ')[2]}")
    if not 0 <= args.dropper < catenary.dropper_length_m.size:
        parser.error(f"--dropper: 0..{catenary.dropper_length_m.size - 1}")
    settings = ChainSettings(output_step_s=2.5e-4, lateral_step_s=1e-3)
    result = simulate_line(catenary, [args.dropper], settings=settings, clamps="rigid" if args.rigid else EN50318_LINE)
    row = compare_with_fem(result, catenary)[0]
    t_range = None
    if args.t_from is not None or args.t_to is not None:
        t_range = (
            float(result.time_s[0, 0]) if args.t_from is None else args.t_from,
            float(result.time_s[0, int(result.n_samples[0]) - 1]) if args.t_to is None else args.t_to,
        )
    plot_comparison(result, catenary, 0, args.out, t_range)
    if args.json:
        print(json.dumps(row))
    else:
        for key, value in row.items():
            print(f"{key:30s} {value:.6g}")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
