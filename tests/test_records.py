"""Histories stored only where they change (models.records) read as the dense arrays they stand
for, and the catenary record they hold grows with the line when a stepping window is used."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

from models.assessment import moving_part
from models.dynamics import SimulationSettings, simulate, window_lengths_m
from models.pantograph import Train
from models.presets import EN50318_LINE, EN50318_PANTOGRAPH
from models.records import SteppedRows, derived, moving_block, row_from_moving


def random_rows(rng: np.random.Generator, n_steps: int) -> tuple[SteppedRows, np.ndarray]:
    """Six rows with random stored ranges (empty, whole, at either end) and values from {0, 1}
    (so that plateaus and repeats are common), and the dense array they stand for."""
    n = 6
    start = rng.integers(0, n_steps + 1, n)
    stop = np.minimum(n_steps, start + rng.integers(0, n_steps + 1, n))
    before, after = rng.integers(0, 2, (2, n)).astype(float)
    lengths = stop - start
    offset = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    values = rng.integers(0, 2, lengths.sum()).astype(float)
    dense = np.empty((n, n_steps))
    for i in range(n):
        dense[i, : start[i]] = before[i]
        dense[i, start[i] : stop[i]] = values[offset[i] : offset[i] + lengths[i]]
        dense[i, stop[i] :] = after[i]
    return SteppedRows(n_steps, start, stop, offset, values, before, after), dense


def test_stepped_rows_read_as_their_dense_array() -> None:
    """Indexing, rows, row parts, sub-sets of rows, operators, numpy functions and pickling: the
    dense array's values exactly, over 300 random layouts."""
    rng = np.random.default_rng(1)
    for _ in range(300):
        m = int(rng.integers(2, 40))
        rows, dense = random_rows(rng, m)
        assert np.array_equal(np.asarray(rows), dense) and rows.shape == dense.shape
        keys = [2, -1, (slice(None), 0), (slice(None), -1), (np.array([1, 3]), slice(1, m - 1)), (3, slice(1, 9))]
        keys += [(1, m - 1), np.array([True] * 3 + [False] * 3), (slice(None), np.array([0, m - 1]))]
        for key in keys:
            assert np.array_equal(rows[key], dense[key]), key
        assert np.array_equal(rows - rows, dense - dense) and np.array_equal(np.abs(rows), np.abs(dense))
        assert rows.max() == dense.max() and np.array_equal(np.concatenate([rows, rows]), np.vstack([dense, dense]))
        for i in range(6):
            for lo, hi in [(0, m), (1, m // 2), (m - 1, m), (0, 0)]:
                assert np.array_equal(rows.row(i, lo, hi), dense[i, lo:hi])
        for some in ([1, 2, 3], [4, 0], [5]):
            assert np.array_equal(np.asarray(rows.take(some)), dense[some])
        assert rows.take([1, 2, 3]).values.size == np.sum(rows.stop[1:4] - rows.start[1:4])  # its own part only
        twice = derived(lambda a, b, c: (a + c) - b, rows, rows, per_row=(np.arange(6.0),))
        assert np.array_equal(np.asarray(twice), (dense + np.arange(6.0)[:, None]) - dense)
    assert np.array_equal(np.asarray(pickle.loads(pickle.dumps(rows))), dense)


def test_a_rows_moving_steps_hold_what_rainflow_sees() -> None:
    """moving_steps(i) is the slice moving_part finds on the dense row (one sample of each
    plateau kept), found from the stored part alone; a constant row gives an empty range."""
    rng = np.random.default_rng(2)
    for _ in range(300):
        rows, dense = random_rows(rng, int(rng.integers(2, 40)))
        for i in range(6):
            first, stop = rows.moving_steps(i)
            if np.all(dense[i] == dense[i, 0]):
                assert stop <= first
            else:
                assert moving_part(dense[i]) == slice(first, stop)


def test_a_rows_samples_weigh_each_plateau_by_its_steps() -> None:
    """row_samples(i): its values repeated by their weights are the dense row's multiset, so its
    extremes, counts and sums are the dense row's exactly, over 300 random layouts (stored
    ranges empty, whole, at either end)."""
    rng = np.random.default_rng(3)
    for _ in range(300):
        m = int(rng.integers(1, 40))
        rows, dense = random_rows(rng, m)
        for i in range(6):
            values, weights = rows.row_samples(i)
            assert weights.sum() == m and np.all(weights >= 0)
            assert np.array_equal(np.sort(np.repeat(values, weights)), np.sort(dense[i]))
            held = values[weights > 0]
            assert held.max() == dense[i].max() and held.min() == dense[i].min()
            assert np.sum(weights[values <= 0.0]) == np.count_nonzero(dense[i] <= 0.0)


def test_rows_kept_over_their_moving_steps_give_the_dense_rows_back() -> None:
    """moving_block then row_from_moving: every row exactly the dense row in float32, over 300
    random layouts (constant rows, stored ranges empty, whole, at either end); the block is no
    wider than the widest moving part."""
    rng = np.random.default_rng(4)
    for _ in range(300):
        m = int(rng.integers(1, 40))
        rows, dense = random_rows(rng, m)
        some = rng.permutation(6)[: int(rng.integers(1, 7))]
        first, count, block = moving_block(rows, some)
        widest = max(max(b - a, 1) for a, b in (rows.moving_steps(int(i)) for i in some))
        assert block.dtype == np.float32 and block.shape == (some.size, widest)
        for r, i in enumerate(some):
            back = row_from_moving(int(first[r]), int(count[r]), block[r], m)
            assert np.array_equal(back, dense[i].astype(np.float32))
            assert np.all(np.isnan(block[r, count[r] :]))


@pytest.mark.slow
def test_the_windowed_record_grows_with_the_line() -> None:
    """The documented window at 300 km/h on 20 and 40 spans: each dropper's record holds the
    steps the block held it, about as many on both lines (its dense array's rows double)."""
    train = Train.single(300 / 3.6, EN50318_PANTOGRAPH)
    stored = {}
    for n in (20, 40):
        line = dataclasses.replace(EN50318_LINE, n_spans=n)
        behind, ahead = window_lengths_m(line, train.speed_m_s)
        cat = simulate(line, train, SimulationSettings(window_behind_m=behind, window_ahead_m=ahead))
        rows = cat.dropper_force_n
        stored[n] = float(np.mean(rows.stop - rows.start)), rows.n_steps
    (per_20, steps_20), (per_40, steps_40) = stored[20], stored[40]
    assert steps_40 > 1.9 * steps_20
    assert per_40 == pytest.approx(per_20, rel=0.2)
