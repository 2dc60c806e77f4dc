"""Benchmark: the catenary step's two substitution passes (``models.catenary_kernel``), the
forward one with the right-hand side and the backward one with the new state, on bands of
5845 DOFs (the EN 50318 reference line) and of 12000 / 24000 DOFs (the stepping window's
block on long lines at 300 km/h, and twice it).

Run from the repository root: ``python bench/bench_passes.py [--dofs 5845 12000 24000]``.

Prints the time of each pass per call and per DOF (the fastest of 5 rounds of 2000 calls).
Random, well-scaled arrays of the kernel's shapes: the passes' cost does not depend on the
values (no branches on them, no denormals), only on the DOFs they stream.
"""

from __future__ import annotations

import argparse
import inspect
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def time_passes(nf: int, calls: int) -> tuple[float, float]:
    """The fastest of 5 rounds of ``calls`` calls of each pass on an nf-DOF block [s per call]."""
    from models.catenary_kernel import backward_update, rhs_forward

    rng = np.random.default_rng(0)
    mu, vu, scale, combined = rng.random((6, nf)), 0.1 * rng.random((5, nf)), rng.random(nf), rng.random((5, 4))
    # as in a step: the block [lo, hi) of a longer line's state (2 slots x 6 rows)
    lo, hi = nf // 2, nf // 2 + nf
    buf, const = rng.random((2, 6, 2 * nf)), rng.random(2 * nf)
    cur, nxt = buf[0], buf[1]
    y, xs, vs, acc, q, pk = (cur[r, lo:hi] for r in range(6))
    # typed as Any: its signature is that of the checkout being compared (see below)
    backward: Any = backward_update
    if "nxt_lo" in inspect.signature(backward_update.py_func).parameters:
        state: tuple[object, ...] = (nxt, lo)
    else:  # the kernel before 2026-12-16 (for comparisons from a checkout of it): a view of the block
        state = (nxt[:, lo:hi],)
    rhs_forward(mu, const[lo:hi], q, vu, y, nf)  # compiled (not timed)
    backward(vu, scale, y, 0.5, pk, xs, vs, acc, *state, combined, nf)
    fwd = bwd = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(calls):
            rhs_forward(mu, const[lo:hi], q, vu, y, nf)
        t1 = time.perf_counter()
        for _ in range(calls):
            backward(vu, scale, y, 0.5, pk, xs, vs, acc, *state, combined, nf)
        t2 = time.perf_counter()
        fwd, bwd = min(fwd, (t1 - t0) / calls), min(bwd, (t2 - t1) / calls)
    return fwd, bwd


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--dofs", type=int, nargs="+", default=[5845, 12000, 24000])
    parser.add_argument("--calls", type=int, default=2000)
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    print(f"{'DOFs':>7s} {'forward':>10s} {'backward':>10s} {'per DOF':>9s}  (fastest of 5 x {args.calls} calls)")
    for nf in args.dofs:
        fwd, bwd = time_passes(nf, args.calls)
        print(f"{nf:7d} {fwd * 1e6:8.1f}us {bwd * 1e6:8.1f}us {(fwd + bwd) / nf * 1e9:7.2f}ns")
    return 0


if __name__ == "__main__":
    sys.exit(main())
