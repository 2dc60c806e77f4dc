"""Benchmark: whole assessments of the EN 50318 reference line, one passage and ensembles.

Run from the repository root: ``python bench/bench_assessment.py [--repeat N] [--members 16] [--http]``.

* one passage (one member: catenary, 90 multibody droppers, fatigue) in one process, stage by
  stage, and the same with the droppers on 2 processes (``simulate_line(workers=2)``);
* the ensemble of the one-train request (K members, default 16) on a local pool of 2 processes:
  wall time and the peak memory of the whole process tree;
* with ``--http``: the README's two-type mix (2 x K members) through a real server.

Targets on the 2-core reference machine: one passage <= 4 s, K = 16 <= 45 s, peak memory <= 2 GiB.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from models.assessment import Ensemble, assess, member_draws
from models.dropper_line import LINE_SETTINGS, simulate_line
from models.dynamics import simulate
from service.convert import assessment_from_request
from service.schemas import EXAMPLE_ASSESSMENT, EXAMPLE_ONE_TRAIN, AssessmentRequest

TARGET_PASSAGE_S = 4.0
TARGET_ENSEMBLE_S = 45.0


class PeakMemory:
    """Peak resident memory of this process and its children, sampled every 50 ms (psutil)."""

    def __init__(self) -> None:
        import psutil

        self.proc = psutil.Process()
        self.peak = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        import psutil

        while not self._stop.is_set():
            total = 0
            try:
                for p in [self.proc, *self.proc.children(recursive=True)]:
                    try:
                        total += p.memory_info().rss
                    except psutil.Error:
                        pass
            except psutil.Error:
                pass
            self.peak = max(self.peak, total)
            time.sleep(0.05)

    def __enter__(self) -> PeakMemory:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


def one_passage(repeat: int) -> None:
    a = assessment_from_request(AssessmentRequest.model_validate(EXAMPLE_ONE_TRAIN))
    train = member_draws(a, 0, 0).train
    settings = dataclasses.replace(LINE_SETTINGS, n_segments=a.dropper_segments)
    from models.assessment import run_member

    run_member(a, 0, 0)  # compiled kernels loaded, the line's model built (shared by members)
    for workers in (1, 2):
        walls, parts = [], []
        for _ in range(repeat):
            t0 = time.perf_counter()
            cat = simulate(a.line, train, a.settings)
            t1 = time.perf_counter()
            simulate_line(cat, settings=settings, clamps=a.line, workers=workers)
            t2 = time.perf_counter()
            walls.append(t2 - t0)
            parts.append((t1 - t0, t2 - t1))
        best = min(range(repeat), key=walls.__getitem__)
        print(
            f"one passage, catenary + 90 droppers ({workers} dropper process{'es' if workers > 1 else ''}): "
            f"best {walls[best]:.2f} s (catenary {parts[best][0]:.2f} s, droppers {parts[best][1]:.2f} s), "
            f"median {statistics.median(walls):.2f} s"
        )
    t0 = time.perf_counter()
    run_member(a, 0, 1)
    print(f"one member (catenary, droppers, fatigue) in one process: {time.perf_counter() - t0:.2f} s")


def ensemble(members: int) -> None:
    a = assessment_from_request(AssessmentRequest.model_validate(EXAMPLE_ONE_TRAIN))
    a = dataclasses.replace(a, ensemble=Ensemble(members=members, seed=a.ensemble.seed))
    with PeakMemory() as mem:
        t0 = time.perf_counter()
        r = assess(a, workers=2)
        wall = time.perf_counter() - t0
    top = r.critical[:5]
    rel = r.lives.damage_per_year_se[top] / r.lives.damage_per_year[top]
    print(
        f"ensemble of {members} passages (one train), local pool of 2: {wall:.1f} s, peak memory "
        f"{mem.peak / 2**30:.2f} GiB; top five {[r.ids[j] for j in top]}, their SE {np.round(100 * rel, 1)} %"
    )


def over_http(members: int) -> None:
    from tests.test_service_e2e import Server

    body = {**EXAMPLE_ASSESSMENT, "options": {**EXAMPLE_ASSESSMENT["options"], "ensemble": {"members": members}}}
    with tempfile.TemporaryDirectory() as tmp:
        server = Server(Path(tmp)).start()
        try:
            with server.client() as c:
                t0 = time.perf_counter()
                job_id = c.post("/v1/assessments", json=body).json()["id"]
                while (job := c.get(f"/v1/assessments/{job_id}").json())["status"] not in ("succeeded", "failed"):
                    time.sleep(0.1)
                rows = c.get(f"/v1/assessments/{job_id}/droppers").json()
                wall = time.perf_counter() - t0
            print(
                f"over HTTP, the two-type mix x {members} passages (submit -> succeeded -> table of {len(rows)} "
                f"droppers): {wall:.1f} s, job timings {job['timings_s']}"
            )
        finally:
            server.stop()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--members", type=int, default=16)
    parser.add_argument("--http", action="store_true")
    args = parser.parse_args()
    print("EN 50318 reference line, 300 km/h, illustrative load curve")
    one_passage(args.repeat)
    ensemble(args.members)
    if args.http:
        over_http(args.members)
    print(f"targets: one passage <= {TARGET_PASSAGE_S:g} s, K = 16 <= {TARGET_ENSEMBLE_S:g} s, peak memory <= 2 GiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
