"""Benchmark: the EN 50318 reference run at 300 km/h end to end (build, static, dynamics, EN).

Run from the repository root: ``python bench/bench_catenary.py [--repeat N]``.

Times the converged settings (0.75 ms step, 0.5 m elements: halving either changes every EN
statistic by < 2 %, see tests/test_en50318.py) and, for comparison in the same run, the default
settings (1 ms). Prints the best and median wall time of ``--repeat`` runs and the stage split;
every run starts from the line (the process's model cache cleared: build and factorisation
included), and a last line shows a further run on the same line, as an ensemble member makes it.
The compiled kernels are loaded before the first timed run. Target on the 2-core reference
machine: <= 1.0 s at the converged settings.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from models import catenary_stepper, dynamics
from models.dynamics import SimulationSettings
from models.en50318 import check_ranges, run_reference
from models.pantograph import Train
from models.presets import EN50318_LINE, EN50318_PANTOGRAPH

CASES = {
    "converged (dt 0.75 ms, h 0.5 m)": SimulationSettings(time_step_s=0.75e-3, element_length_m=0.5),
    "default (dt 1 ms, h 0.5 m)": SimulationSettings(),
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    print("EN 50318 reference run, 300 km/h, 10 spans, pantograph over x = 0..600 m")
    dynamics.simulate(  # the compiled kernels loaded
        EN50318_LINE, Train.single(300 / 3.6, EN50318_PANTOGRAPH), SimulationSettings(run_to_m=60.0)
    )
    for name, settings in CASES.items():
        walls, stages = [], []
        for _ in range(args.repeat):
            dynamics.cached_model.cache_clear()
            catenary_stepper._SHARED.clear()  # the factor of a model and a step, shared between runs
            t0 = time.perf_counter()
            result, stats = run_reference(300, settings)
            walls.append(time.perf_counter() - t0)
            stages.append(dict(result.wall_s, evaluation=walls[-1] - sum(result.wall_s.values())))
        best = min(range(len(walls)), key=walls.__getitem__)
        split = ", ".join(f"{k} {v:.3f} s" for k, v in stages[best].items())
        ok = all(check_ranges(stats, 300).values())
        print(
            f"  {name}: best {walls[best]:.2f} s, median {statistics.median(walls):.2f} s "
            f"({result.time_s.size} steps; {split}); EN ranges {'pass' if ok else 'FAIL'}"
        )
        t0 = time.perf_counter()
        run_reference(300, settings)
        print(f"    a further run on the same line (model and factor shared): {time.perf_counter() - t0:.2f} s")
    print("target: <= 1.0 s at the converged settings")
    return 0


if __name__ == "__main__":
    sys.exit(main())
