"""Histories stored only over the steps where they can change.

With a stepping window (:class:`models.dynamics.SimulationSettings`) a DOF of the wire moves only
while it is inside the stepped block: before, it is at rest in its initial state; after, the
block has left it behind at rest. A dense (DOFs x steps) record would grow with the square of the
line; :class:`SteppedRows` keeps each row's moving part and two constants, so the record of a
passage grows with the line. On the whole line (no window) every row is stored whole.

A :class:`SteppedRows` reads as the dense array it stands for (``np.asarray``, indexing, numpy
functions and operators), so code that wants the dense array gets it; the row accessors
(:meth:`SteppedRows.row`) read one row, or a part of it, without it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.lib.mixins import NDArrayOperatorsMixin

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True, eq=False)
class SteppedRows(NDArrayOperatorsMixin):
    """(n_rows, n_steps) histories; row i is stored over steps [start[i], stop[i]) only, and
    holds ``before[i]`` before them and ``after[i]`` from stop[i] on."""

    n_steps: int
    start: IntArray
    stop: IntArray
    offset: IntArray
    """Row i's stored samples are ``values[offset[i] : offset[i] + stop[i] - start[i]]``."""
    values: FloatArray
    before: FloatArray
    after: FloatArray

    @classmethod
    def from_dense(cls, dense: npt.ArrayLike) -> SteppedRows:
        """Every row stored whole."""
        a = np.ascontiguousarray(dense, dtype=np.float64)
        if a.ndim != 2:
            raise ValueError(f"SteppedRows.from_dense needs a 2-D array, got shape {a.shape}")
        n, m = a.shape
        start = np.zeros(n, dtype=np.int64)
        stop = np.full(n, m, dtype=np.int64)
        first = a[:, 0] if m else np.zeros(n)
        last = a[:, -1] if m else np.zeros(n)
        return cls(m, start, stop, np.arange(n, dtype=np.int64) * m, a.reshape(-1), first.copy(), last.copy())

    # -- the dense array it stands for -----------------------------------------------------

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.start.size), self.n_steps)

    @property
    def ndim(self) -> int:
        return 2

    @property
    def dtype(self) -> np.dtype[np.float64]:
        return np.dtype(np.float64)

    @property
    def size(self) -> int:
        return self.start.size * self.n_steps

    def __len__(self) -> int:
        return int(self.start.size)

    def __array__(self, dtype: Any = None, copy: bool | None = None) -> npt.NDArray[Any]:
        out = self.block(np.arange(len(self)))
        return out if dtype is None else out.astype(dtype)

    def astype(self, dtype: Any) -> npt.NDArray[Any]:
        return np.asarray(self).astype(dtype)

    def __array_ufunc__(self, ufunc: np.ufunc, method: str, *inputs: Any, **kwargs: Any) -> Any:
        dense = [np.asarray(x) if isinstance(x, SteppedRows) else x for x in inputs]
        return getattr(ufunc, method)(*dense, **kwargs)

    def __array_function__(self, func: Any, types: Any, args: Any, kwargs: Any) -> Any:
        def densify(x: Any) -> Any:
            if isinstance(x, SteppedRows):
                return np.asarray(x)
            if isinstance(x, list | tuple):
                return type(x)(densify(y) for y in x)
            return x

        return func(*densify(args), **{k: densify(v) for k, v in kwargs.items()})

    def __getattr__(self, name: str) -> Any:  # max, min, mean, T, ravel ...: those of the dense array
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(np.asarray(self), name)

    def __getitem__(self, key: Any) -> Any:
        rows_key, steps_key = (key if len(key) == 2 else (*key, slice(None))) if isinstance(key, tuple) else (key, None)
        if isinstance(rows_key, int | np.integer):
            one = int(rows_key) + (len(self) if int(rows_key) < 0 else 0)
            if not 0 <= one < len(self):
                raise IndexError(f"row {rows_key} out of range for {len(self)} rows")
            rows = np.array([one])
        else:
            rows = np.arange(len(self))[rows_key]
        if isinstance(steps_key, int | np.integer):
            k = int(steps_key) + (self.n_steps if int(steps_key) < 0 else 0)
            if not 0 <= k < self.n_steps:
                raise IndexError(f"step {steps_key} out of range for {self.n_steps} steps")
            column = self.block(rows, k, k + 1)[:, 0]
            return column[0] if rows.size == 1 and isinstance(rows_key, int | np.integer) else column
        lo, hi = 0, self.n_steps
        rest: Any = slice(None)
        if isinstance(steps_key, slice) and steps_key.step in (None, 1):
            lo, hi, _ = steps_key.indices(self.n_steps)
            hi = max(hi, lo)
        elif steps_key is not None:
            rest = steps_key
        out = self.block(rows, lo, hi)[:, rest]
        return out[0] if isinstance(rows_key, int | np.integer) else out

    # -- rows without the dense array --------------------------------------------------------

    def row(self, i: int, lo: int = 0, hi: int | None = None) -> FloatArray:
        """Row i over steps [lo, hi) (the same values as the dense array's)."""
        hi = self.n_steps if hi is None else hi
        out = np.empty(max(hi - lo, 0))
        s, e = int(self.start[i]), int(self.stop[i])
        a, b = min(max(s, lo), hi), min(max(e, lo), hi)
        out[: a - lo] = self.before[i]
        if b > a:
            o = int(self.offset[i])
            out[a - lo : b - lo] = self.values[o + a - s : o + b - s]
        out[max(b, a) - lo :] = self.after[i]
        return out

    def block(
        self, rows: npt.ArrayLike, lo: int = 0, hi: int | None = None, dtype: npt.DTypeLike = np.float64
    ) -> npt.NDArray[Any]:
        """Rows ``rows`` over steps [lo, hi), dense (in ``dtype``, row by row)."""
        idx = np.asarray(rows, dtype=np.int64).reshape(-1)
        hi = self.n_steps if hi is None else hi
        out = np.empty((idx.size, max(hi - lo, 0)), dtype=dtype)
        for r, i in enumerate(idx):
            out[r] = self.row(int(i), lo, hi)
        return out

    def take(self, rows: npt.ArrayLike) -> SteppedRows:
        """Some of the rows, sharing the stored samples (consecutive rows stored row after row
        keep only their own part of them: what a pickled copy then carries)."""
        idx = np.asarray(rows, dtype=np.int64).reshape(-1)
        values, offset = self.values, self.offset[idx]
        lengths = self.stop[idx] - self.start[idx]
        if idx.size and np.array_equal(np.diff(offset), lengths[:-1]):
            lo = int(offset[0])
            values, offset = values[lo : lo + int(lengths.sum())], offset - lo
        return SteppedRows(
            self.n_steps, self.start[idx], self.stop[idx], offset, values, self.before[idx], self.after[idx]
        )

    def row_samples(self, i: int) -> tuple[FloatArray, IntArray]:
        """Row i as its distinct parts with how many steps each holds: the stored samples (once
        each), the value before them and the value after them (their plateaus' lengths; a
        plateau of no steps has weight 0). Any statistic that ignores the order of the samples
        (extremes, counts, sums) is exact on these, without the row's n_steps samples."""
        s, e = int(self.start[i]), int(self.stop[i])
        o = int(self.offset[i])
        values = np.concatenate([[self.before[i]], self.values[o : o + e - s], [self.after[i]]])
        weights = np.ones(values.size, dtype=np.int64)
        weights[0], weights[-1] = s, self.n_steps - e
        return values, weights

    def moving_steps(self, i: int) -> tuple[int, int]:
        """Row i's steps [first, stop) outside which it repeats its first or its last value, one
        sample of each plateau kept (the part rainflow needs to see)."""
        n = self.n_steps
        seg = self.row(i, int(self.start[i]), int(self.stop[i]))
        s = int(self.start[i])
        head, tail = float(self.row(i, 0, 1)[0]), float(self.row(i, n - 1, n)[0])
        # the first sample that differs from sample 0 and the last that differs from the last one
        first = _first_differing(seg, head, s, self.after[i], int(self.stop[i]), n)
        last = _last_differing(seg, tail, s, self.before[i])
        start = n - 1 if first is None else max(first - 1, 0)
        stop = 1 if last is None else min(last + 2, n)
        return start, stop

    def per_sample(self, per_row: npt.ArrayLike) -> FloatArray:
        """A per-row value repeated over each row's stored samples (aligned with ``values``,
        which must be laid out row after row, as :func:`derived` requires)."""
        return np.repeat(np.asarray(per_row, dtype=float), self.stop - self.start)


def derived(
    func: Callable[..., FloatArray], *rows: SteppedRows, per_row: tuple[npt.ArrayLike, ...] = ()
) -> SteppedRows:
    """``func(*samples, *per_row_values)`` sample by sample on rows of one layout (the same starts
    and stops, stored row after row): its stored samples, before and after values."""
    ref = rows[0]
    for r in rows:
        if not (np.array_equal(r.start, ref.start) and np.array_equal(r.stop, ref.stop)):
            raise ValueError("derived rows need the same layout")
        if len(r) and not np.array_equal(np.diff(r.offset), (r.stop - r.start)[:-1]):
            raise ValueError("derived rows must be stored row after row")
    segs = [r.values[int(r.offset[0]) : int(r.offset[0]) + int(np.sum(r.stop - r.start))] if len(r) else r.values[:0]
            for r in rows]  # fmt: skip
    consts = [np.asarray(p, dtype=float) for p in per_row]
    values = func(*segs, *[ref.per_sample(c) for c in consts])
    before = func(*[r.before for r in rows], *consts)
    after = func(*[r.after for r in rows], *consts)
    return SteppedRows(ref.n_steps, ref.start, ref.stop, start_offsets(ref.stop - ref.start), values, before, after)


def moving_block(rows: SteppedRows, idx: npt.ArrayLike) -> tuple[IntArray, IntArray, npt.NDArray[np.float32]]:
    """Rows ``idx`` over their moving steps only (:meth:`SteppedRows.moving_steps`: outside them a
    row repeats its first or its last value), float32, one row each, padded with NaN to the widest:
    (first step, number of samples, samples). A constant row keeps one sample. With a stepping
    window the width is about the time the block holds a row, whatever the line's length, so the
    block grows with the line, not with its square as the dense rows do. :func:`row_from_moving`
    gives a row back."""
    rows_idx = np.asarray(idx, dtype=np.int64).reshape(-1)
    moving = [rows.moving_steps(int(i)) for i in rows_idx]
    spans = np.array([(a, b) if b > a else (0, 1) for a, b in moving], dtype=np.int64).reshape(-1, 2)
    first, count = spans[:, 0], spans[:, 1] - spans[:, 0]
    out = np.full((rows_idx.size, int(count.max()) if rows_idx.size else 0), np.nan, dtype=np.float32)
    for r, (i, (a, b)) in enumerate(zip(rows_idx, spans, strict=True)):
        out[r, : b - a] = rows.row(int(i), int(a), int(b))
    return first, count, out


def row_from_moving(first: int, count: int, samples: npt.NDArray[Any], n_steps: int) -> npt.NDArray[Any]:
    """A row of :func:`moving_block` over all n_steps steps: its first sample before ``first``, its
    last from ``first + count`` on (exactly the dense row, in the samples' dtype)."""
    out = np.empty(n_steps, dtype=samples.dtype)
    out[:first] = samples[0]
    out[first : first + count] = samples[:count]
    out[first + count :] = samples[count - 1]
    return out


def start_offsets(lengths: npt.ArrayLike) -> IntArray:
    """Where each of consecutive parts of these lengths starts in their concatenation."""
    sizes = np.asarray(lengths, dtype=np.int64)
    return np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64) if sizes.size else np.zeros(0, np.int64)


def _first_differing(seg: FloatArray, value: float, s: int, after: float, e: int, n: int) -> int | None:
    """The first step whose sample differs from ``value``, the row's first (the row: ``value``
    before step s, ``seg`` over [s, e), ``after`` from e on)."""
    diff = np.flatnonzero(seg != value)
    if diff.size:
        return s + int(diff[0])
    if e < n and after != value:
        return e
    return None


def _last_differing(seg: FloatArray, value: float, s: int, before: float) -> int | None:
    """The last step whose sample differs from ``value`` (the row's last value)."""
    diff = np.flatnonzero(seg != value)
    if diff.size:
        return s + int(diff[-1])
    if s > 0 and before != value:
        return s - 1
    return None
