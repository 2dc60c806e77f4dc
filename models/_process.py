"""What every worker process of the models does when it starts (pool initializers)."""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys


def limit_blas_threads() -> None:
    """Pool initializer of member processes: one BLAS thread each (the members are the
    parallelism, and idle BLAS threads spin on the other processes' cores), and the process ends
    with the one that started it (:func:`end_with_parent`)."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)
    end_with_parent()


def end_with_parent() -> None:
    """Ask the kernel to kill this process when its parent dies (Linux ``PR_SET_PDEATHSIG``), so
    that a killed job worker does not leave its pool behind, idle and holding memory; a no-op
    elsewhere. If the parent is already gone (it can die while the child is still importing,
    before this runs), end now: the parent is the one multiprocessing recorded at the start."""
    if not sys.platform.startswith("linux"):
        return
    recorded = multiprocessing.parent_process()
    parent = recorded.pid if recorded is not None and recorded.pid is not None else os.getppid()
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)
