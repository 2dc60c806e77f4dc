"""Benchmark: a five-speed study on the local process pool and on a two-worker Dask cluster.

Run from the repository root: ``python bench/bench_studies.py [--full]``.

Default: a 3-span line, the 9 droppers of span 2, speeds 200..320 km/h, 4 passages per speed;
``--full``: the 10-span reference line with all 90 droppers, 8 passages per speed. Every executor
runs the same tasks (one member = catenary, droppers and fatigue of one passage) and must give the
same lives (checked here).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from service.schemas import StudyRequest
from service.studies import DaskExecutor, LocalExecutor, run_study

SMALL = {
    "line": {"preset": "en50318-2002", "n_spans": 3},
    "speeds_kmh": [200, 230, 260, 290, 320],
    "traffic": {"trains_per_day": 50},
    "options": {"droppers": {"spans": [2, 2]}, "ensemble": {"members": 4}},
}
FULL = {
    "line": {"preset": "en50318-2002"},
    "speeds_kmh": [200, 230, 260, 290, 320],
    "traffic": {"trains_per_day": 120},
    "options": {"ensemble": {"members": 8}},
}


def main() -> int:
    from distributed import LocalCluster

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--full", action="store_true")
    args = parser.parse_args()
    req = StudyRequest.model_validate(FULL if args.full else SMALL)
    what = "10 spans, 90 droppers, 8 passages" if args.full else "3 spans, 9 droppers, 4 passages"
    print(f"five-speed study, {what} per speed")
    t0 = time.perf_counter()
    ex1 = LocalExecutor(1)
    one = run_study(req, ex1)
    ex1.close()
    t_one = time.perf_counter() - t0
    t0 = time.perf_counter()
    ex2 = LocalExecutor(2)
    local = run_study(req, ex2)
    ex2.close()
    t_local = time.perf_counter() - t0
    t0 = time.perf_counter()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        t_up = time.perf_counter() - t0
        t1 = time.perf_counter()
        ex3 = DaskExecutor(cluster.scheduler_address)
        dask = run_study(req, ex3)
        ex3.close()
        t_dask = time.perf_counter() - t1
    same = np.array_equal(local.life_years, dask.life_years) and np.array_equal(one.life_years, local.life_years)
    print(f"  local pool, 1 process:   {t_one:6.2f} s")
    print(f"  local pool, 2 processes: {t_local:6.2f} s")
    print(f"  Dask LocalCluster, 2 workers: {t_dask:6.2f} s (+ {t_up:.2f} s to start the cluster)")
    print(f"  same lives on all three: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
