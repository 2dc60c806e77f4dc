"""Rainflow cycle counting (ASTM E1049-85, section 5.4.4) on top of the ``rainflow`` package.

Conventions
-----------
* Cycles are reported as **ranges** (peak to valley, ``range = |x1 - x2|``) and **means**
  (``(x1 + x2) / 2``), in the unit of the history; the amplitude is ``range / 2``.
* ``count`` is 1.0 for a closed cycle and 0.5 for a half cycle.
* The reversals (turning points) are extracted with numpy first; only those are fed to
  ``rainflow.extract_cycles``, whose loop is pure Python (ten to a thousand times fewer points
  for sampled dynamic signals).

Residue treatments (``residue=``)
---------------------------------
``"half"``
    ASTM E1049-85 as published: every range left open is a half cycle (count 0.5). Right for a
    single, non-repeating history.
``"drop"``
    Closed cycles only; the residue is discarded (unconservative, for comparison). Closed means
    closed by the four-point rule (pyLife, fatpack): a range that ties with the one containing the
    start point is closed, where ASTM's start-point rule would count two half cycles
    (``[0, 1, 0, 1]`` closes one cycle of range 1).
``"repeat"``
    The history is one passage of a sequence that repeats (passage after passage). The cycles per
    passage are those of the periodic signal: the reversals are rotated to start at the absolute
    extreme (largest ``|x|``, which is the global maximum or minimum), closed by repeating that
    point, and counted; the half cycles then pair up exactly into closed cycles (ISO 12110-2 style).
    The largest cycle, which spans two passages, is thus counted once per passage in full.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np
import rainflow
from numpy.typing import ArrayLike, NDArray

from ._validation import FloatArray, FloatMatrix, as_float_1d

__all__ = [
    "CycleSource",
    "Cycles",
    "RainflowCounter",
    "RangeMeanMatrix",
    "Residue",
    "count_cycles",
    "range_mean_matrix",
    "turning_points",
]

Residue = Literal["half", "repeat", "drop"]
#: How a :class:`Cycles` object came about: a residue treatment, or ``"user"`` (pre-counted).
CycleSource = Literal["half", "repeat", "drop", "user"]

_RESIDUES: tuple[str, ...] = get_args(Residue)
_SOURCES: tuple[str, ...] = get_args(CycleSource)

# Columns of the raw cycle table produced by ``_extract``.
_RNG, _MEAN, _CNT, _I0, _I1 = range(5)


@dataclass(frozen=True, eq=False)
class Cycles:
    """Counted cycles: ranges, means and counts (same unit as the counted history).

    ``residue`` records how the open ranges were treated (``"user"`` for cycles given by a user).
    Arrays are read-only float64; pydantic serialises them as lists.
    """

    ranges: FloatArray
    means: FloatArray
    counts: FloatArray
    residue: CycleSource = "half"

    def __post_init__(self) -> None:
        ranges = as_float_1d("ranges", self.ranges, allow_empty=True)
        means = as_float_1d("means", self.means, allow_empty=True)
        counts = as_float_1d("counts", self.counts, allow_empty=True)
        if not (ranges.size == means.size == counts.size):
            raise ValueError(f"ranges/means/counts: lengths differ ({ranges.size}, {means.size}, {counts.size})")
        if (ranges < 0).any():
            raise ValueError("ranges: must be >= 0 (a range is peak minus valley)")
        if (counts < 0).any():
            raise ValueError("counts: must be >= 0")
        if self.residue not in _SOURCES:
            raise ValueError(f"residue: must be one of {_SOURCES}, got {self.residue!r}")
        for field, arr in (("ranges", ranges), ("means", means), ("counts", counts)):
            arr = np.array(arr, dtype=np.float64)  # own copy, then freeze
            arr.setflags(write=False)
            object.__setattr__(self, field, arr)

    def __len__(self) -> int:
        return int(self.ranges.size)

    @property
    def amplitudes(self) -> NDArray[np.float64]:
        """Amplitudes ``range / 2``."""
        return self.ranges / 2.0

    @property
    def total_count(self) -> float:
        """Sum of the counts (a half cycle counts 0.5)."""
        return float(self.counts.sum())

    def scaled(self, factor: float) -> Cycles:
        """Cycles of the history multiplied by ``factor > 0`` (ranges and means scale linearly)."""
        if not factor > 0:
            raise ValueError(f"factor: must be > 0, got {factor!r}")
        return Cycles(self.ranges * factor, self.means * factor, self.counts, self.residue)

    @classmethod
    def concatenate(cls, parts: Sequence[Cycles]) -> Cycles:
        """Cycles of several blocks together (Miner damage is additive over blocks)."""
        if not parts:
            return cls(np.empty(0), np.empty(0), np.empty(0))
        sources = {p.residue for p in parts}
        residue: CycleSource = parts[0].residue if len(sources) == 1 else "user"
        return cls(
            np.concatenate([p.ranges for p in parts]),
            np.concatenate([p.means for p in parts]),
            np.concatenate([p.counts for p in parts]),
            residue,
        )


def turning_points(history: ArrayLike) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """Reversals of a history, vectorised: ``(indices, values)``.

    Same points as ``rainflow.reversals``: the first and last samples, and every sample where the
    slope changes sign. Plateaus (repeated equal samples) collapse to one point, reported at the
    plateau's first index. A constant history has a single turning point.
    """
    x = as_float_1d("history", history, allow_empty=True)
    if x.size <= 1:
        return np.arange(x.size, dtype=np.intp), x.copy()
    keep = np.empty(x.size, dtype=bool)
    keep[0] = True
    np.not_equal(x[1:], x[:-1], out=keep[1:])
    idx = np.flatnonzero(keep)
    v = x[idx]
    if v.size <= 2:
        return idx, v
    rising = v[1:] > v[:-1]  # no zero steps left after removing plateaus
    turn = np.empty(v.size, dtype=bool)
    turn[0] = turn[-1] = True
    np.not_equal(rising[1:], rising[:-1], out=turn[1:-1])
    return idx[turn], v[turn]


def _extract(reversals: list[float]) -> NDArray[np.float64]:
    """Run ``rainflow.extract_cycles`` on alternating reversals: rows (range, mean, count, i0, i1).

    ``i0``/``i1`` index into ``reversals``. The input must already be turning points (distinct,
    alternating), so that the package's own reversal pass is the identity.
    """
    if len(reversals) < 2:
        return np.empty((0, 5))
    if len(reversals) == 2:
        # rainflow 3.2.0 yields nothing for a two-point series (its reversal pass never emits the
        # last point when there is no third one); ASTM gives one half cycle.
        x0, x1 = reversals
        return np.array([[abs(x0 - x1), 0.5 * (x0 + x1), 0.5, 0.0, 1.0]])
    flat = itertools.chain.from_iterable(rainflow.extract_cycles(reversals))
    return np.fromiter(flat, dtype=np.float64).reshape(-1, 5)


HALF_LARGEST_FLOAT = float(np.finfo(np.float64).max) / 2.0
"""The largest magnitude a history may hold: a cycle's range (a difference of two values) and
mean (their half sum) then stay floats."""


def check_magnitude(name: str, largest_abs: float) -> None:
    """``ValueError`` naming ``name`` where a history's values reach beyond half the largest float
    (about 9e307), so that a cycle's range or mean would overflow."""
    if largest_abs > HALF_LARGEST_FLOAT:
        raise ValueError(
            f"{name}: holds a value of magnitude {largest_abs:g}, beyond half the largest float "
            f"({HALF_LARGEST_FLOAT:.3g}), so the ranges and means of its cycles could overflow: check the units"
        )


def _as_cycles(rows: NDArray[np.float64], residue: CycleSource) -> Cycles:
    return Cycles(rows[:, _RNG], rows[:, _MEAN], rows[:, _CNT], residue)


def _closed(rows: NDArray[np.float64]) -> NDArray[np.float64]:
    return rows[rows[:, _CNT] == 1.0]


def _four_point_closed(points: Sequence[float]) -> NDArray[np.float64]:
    """Closed cycles of alternating points by the four-point rule, rows (range, mean, 1, i0, i1).

    For four consecutive points A, B, C, D still open, (B, C) is a closed cycle when
    ``|B - C| <= |A - B|`` and ``|B - C| <= |C - D|`` (ties close, as in ASTM E1049-85 5.4.4 step 4,
    "X >= Y"); B and C are then removed and A, D checked again. This is the rule of pyLife's and
    fatpack's counters; unlike ASTM's three-point rule it has no start-point exception, so a range
    that ties with the one containing the start point is still closed.
    """
    stack: list[int] = []
    out: list[tuple[float, float, float, float, float]] = []
    for i in range(len(points)):
        stack.append(i)
        while len(stack) >= 4:
            a, b, c, d = (points[j] for j in stack[-4:])
            inner = abs(b - c)
            if inner > abs(a - b) or inner > abs(c - d):
                break
            out.append((inner, 0.5 * (b + c), 1.0, float(stack[-3]), float(stack[-2])))
            del stack[-3:-1]
    return np.array(out, dtype=np.float64).reshape(-1, 5)


def _closed_with_ties(closed: NDArray[np.float64], chain: Sequence[float]) -> NDArray[np.float64]:
    """All closed cycles: those ASTM's three-point rule closed (``closed``) and those the four-point
    rule closes in ``chain``, the points ASTM left open (its half cycles, in order).

    Every ASTM closed cycle satisfies the four-point rule (its neighbouring ranges on the stack are
    no smaller), and removing a closed cycle does not change which others close, so the two
    together are the four-point count of the whole history. They differ only on ties with a range
    that contains the start point, which ASTM counts as half cycles (same damage with
    ``residue="half"``, but lost with ``residue="drop"``).
    """
    return np.concatenate([closed, _four_point_closed(chain)])


def _half_chain(rows: NDArray[np.float64], points: NDArray[np.float64]) -> list[float]:
    """The points of the half cycles of an ASTM count, in order (they form one chain)."""
    halves = rows[rows[:, _CNT] == 0.5]
    if not halves.shape[0]:
        return []
    return [float(points[int(halves[0, _I0])]), *(float(points[int(i)]) for i in halves[:, _I1])]


def _count_periodic(reversals: NDArray[np.float64]) -> NDArray[np.float64]:
    """Cycles per period of a history repeated end to end, as rows (range, mean, count, -, -).

    Rotate to start at the absolute extreme, close the loop with that point and count; every half
    cycle then involves the extreme and they come in equal pairs (extreme -> a, a -> extreme),
    which are merged into closed cycles.
    """
    if reversals.size < 2:
        return np.empty((0, 5))
    i = int(np.argmax(np.abs(reversals)))
    loop = np.concatenate([reversals[i:], reversals[:i], reversals[i : i + 1]])
    rows = _extract(turning_points(loop)[1].tolist())
    half = rows[:, _CNT] == 0.5
    halves = rows[half]
    if halves.shape[0] % 2 == 0:
        a, b = halves[0::2], halves[1::2]
        if np.array_equal(a[:, _RNG], b[:, _RNG]) and np.array_equal(a[:, _MEAN], b[:, _MEAN]):
            merged = a.copy()
            merged[:, _CNT] = 1.0
            return np.concatenate([rows[~half], merged])
    return rows  # not expected; the damage is the same either way


def count_cycles(history: ArrayLike, residue: Residue = "half") -> Cycles:
    """Rainflow-count a load or stress history (ASTM E1049-85) with the given residue treatment.

    >>> c = count_cycles([-2, 1, -3, 5, -1, 3, -4, 4, -2])
    >>> sorted(zip(c.ranges.tolist(), c.counts.tolist()))  # doctest: +NORMALIZE_WHITESPACE
    [(3.0, 0.5), (4.0, 0.5), (4.0, 1.0), (6.0, 0.5), (8.0, 0.5), (8.0, 0.5), (9.0, 0.5)]
    """
    if residue not in _RESIDUES:
        raise ValueError(f"residue: must be one of {_RESIDUES}, got {residue!r}")
    x = as_float_1d("history", history)
    check_magnitude("history", float(np.abs(x).max()))
    _, rev = turning_points(x)
    if residue == "repeat":
        return _as_cycles(_count_periodic(rev), "repeat")
    rows = _extract(rev.tolist())
    if residue == "drop":
        rows = _closed_with_ties(_closed(rows), _half_chain(rows, rev))
    return _as_cycles(rows, residue)


def _final_residue_start(rows: NDArray[np.float64]) -> int:
    """Index of the first row of the end-of-input residue in ``rainflow.extract_cycles`` output.

    The package emits the residue last, as half cycles between consecutive points of its stack.
    Those ranges strictly decrease (the stack invariant: a point is kept only if its range is
    smaller than the previous one). A half cycle emitted earlier because it contained the starting
    point (ASTM's three-point rule) has a range no larger than the first residue range, so walking
    back from the end while the chain is contiguous and the range strictly grows finds the residue.
    """
    j = rows.shape[0] - 1
    while j > 0 and rows[j - 1, _CNT] == 0.5 and rows[j - 1, _I1] == rows[j, _I0] and rows[j - 1, _RNG] > rows[j, _RNG]:
        j -= 1
    return j


class RainflowCounter:
    """Streaming rainflow counter: feed a history chunk by chunk, get the same cycles as
    :func:`count_cycles` on the whole history (for every residue treatment).

    State carried between chunks: the residue stack of the three-point algorithm, the last sample
    (not yet known to be a turning point), and the chain of half cycles already emitted (needed to
    close the residue for ``residue="repeat"``). Memory grows with the number of cycles only.
    """

    def __init__(self) -> None:
        self._stack: list[float] = []
        self._pending: float | None = None
        self._chain_head: list[float] = []  # start points of half cycles already emitted
        self._emitted: list[NDArray[np.float64]] = []  # closed and half cycles already final
        self._n_samples = 0

    @property
    def n_samples(self) -> int:
        """Number of samples fed so far."""
        return self._n_samples

    def feed(self, chunk: ArrayLike) -> None:
        """Add the next samples of the history (any length, including 0 or 1)."""
        x = as_float_1d("chunk", chunk, allow_empty=True)
        if x.size == 0:
            return
        check_magnitude("chunk", float(np.abs(x).max()))
        self._n_samples += int(x.size)
        prefix = [*self._stack, self._pending] if self._pending is not None else []
        _, tp = turning_points(np.concatenate([np.asarray(prefix, dtype=np.float64), x]))
        self._pending = float(tp[-1])
        run = tp[:-1].tolist()  # confirmed reversals: the old stack, then new ones
        if len(run) < 2:
            self._stack = run
            return
        rows = _extract(run)
        j = _final_residue_start(rows)
        done, residue = rows[:j], rows[j:]
        self._stack = [run[int(residue[0, _I0])], *(run[int(i)] for i in residue[:, _I1])]
        if done.shape[0]:
            self._emitted.append(done)
            halves = done[done[:, _CNT] == 0.5]
            self._chain_head.extend(run[int(i)] for i in halves[:, _I0])

    def cycles(self, residue: Residue = "half") -> Cycles:
        """Cycles of everything fed so far, as if the history ended here (does not reset)."""
        if residue not in _RESIDUES:
            raise ValueError(f"residue: must be one of {_RESIDUES}, got {residue!r}")
        run = [*self._stack, self._pending] if self._pending is not None else []
        final = _extract(run)
        rows = np.concatenate([*self._emitted, final]) if self._emitted else final
        if residue == "half":
            return _as_cycles(rows, "half")
        closed = _closed(rows)
        # the chain of every point left open: half cycles already emitted, then the final residue
        tail = _half_chain(final, np.asarray(run, dtype=np.float64)) or run
        chain = np.asarray([*self._chain_head, *tail], dtype=np.float64)
        if residue == "drop":
            return _as_cycles(_closed_with_ties(closed, chain.tolist()), "drop")
        # repeat: closed cycles + the cycles of the residue chain repeated end to end.
        return _as_cycles(np.concatenate([closed, _count_periodic(chain)]), "repeat")


@dataclass(frozen=True, eq=False)
class RangeMeanMatrix:
    """2-D histogram of cycle counts: ``counts[i, j]`` for range bin ``i`` and mean bin ``j``.

    Bins are half-open ``[lo, hi)`` except the last one, which is closed (``numpy.histogram2d``).
    """

    counts: FloatMatrix
    range_edges: FloatArray
    mean_edges: FloatArray


MAX_BINS = 10_000
"""The most bins on an axis of a range-mean matrix (10^5 x 10^5 asked for 75 GiB)."""


def range_mean_matrix(
    cycles: Cycles,
    range_bins: int | ArrayLike = 20,
    mean_bins: int | ArrayLike = 20,
) -> RangeMeanMatrix:
    """Range-mean matrix of counted cycles (weighted by their counts).

    ``range_bins``/``mean_bins``: a number of equal bins spanning the data (automatic), or the
    bin edges (increasing). Given edges must cover every cycle: a cycle outside raises
    ``ValueError`` instead of being silently lost, so the matrix always sums to the total count.
    """
    bins: list[int | NDArray[np.float64]] = []
    for name, spec, data in (
        ("range_bins", range_bins, cycles.ranges),
        ("mean_bins", mean_bins, cycles.means),
    ):
        if isinstance(spec, int | np.integer) and not isinstance(spec, bool):
            if not 1 <= spec <= MAX_BINS:
                raise ValueError(f"{name}: number of bins must be in [1, {MAX_BINS}], got {spec}")
            bins.append(int(spec))
            continue
        edges = as_float_1d(name, spec)
        if edges.size < 2 or not (np.diff(edges) > 0).all():
            raise ValueError(f"{name}: edges must be at least 2 strictly increasing values")
        if data.size and (data.min() < edges[0] or data.max() > edges[-1]):
            raise ValueError(
                f"{name}: edges [{edges[0]:g}, {edges[-1]:g}] do not cover the cycles [{data.min():g}, {data.max():g}]"
            )
        bins.append(edges)
    counts, r_edges, m_edges = np.histogram2d(cycles.ranges, cycles.means, bins=bins, weights=cycles.counts)
    return RangeMeanMatrix(counts, r_edges, m_edges)
