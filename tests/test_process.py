"""Worker processes end with the process that started them (``models._process``).

A killed job worker must not leave its member processes behind, idle and holding memory; the
race that matters is a parent dying while its children are still importing, before their pool
initializer has run.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

PARENT = """
import os, sys, time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from models._process import limit_blas_threads

def late_start():
    time.sleep({delay})  # the parent is gone before the initializer runs
    limit_blas_threads()

def member(i):
    time.sleep(120)

if __name__ == "__main__":
    pool = ProcessPoolExecutor(2, mp_context=get_context("spawn"), initializer=late_start)
    pool.submit(member, 0); pool.submit(member, 1)
    with open(sys.argv[1], "w") as f:
        f.write(" ".join(str(p) for p in pool._processes))
    time.sleep({life})
    os._exit(0)  # as if killed: no shutdown of the pool
"""


def alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(") ")[1][0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux only")
@pytest.mark.parametrize(
    ("delay", "life"), [(0.0, 4.0), (2.0, 0.5)], ids=["armed-then-parent-dies", "parent-dies-first"]
)
def test_member_processes_end_with_their_parent(tmp_path: Path, delay: float, life: float) -> None:
    script = tmp_path / "parent.py"
    script.write_text(PARENT.format(delay=delay, life=life))
    root = Path(__file__).resolve().parents[1]
    pids = tmp_path / "children"
    subprocess.run(
        [sys.executable, str(script), str(pids)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        timeout=60,
        cwd=root,
        env={**os.environ, "PYTHONPATH": str(root)},
        check=True,
    )
    children = [int(p) for p in pids.read_text().split()]
    assert len(children) == 2
    deadline = time.monotonic() + 20
    while any(alive(p) for p in children) and time.monotonic() < deadline:
        time.sleep(0.1)
    survivors = [p for p in children if alive(p)]
    for p in survivors:  # do not leave them to the next test
        os.kill(p, signal.SIGKILL)
    assert not survivors
