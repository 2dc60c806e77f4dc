"""Job execution: a dispatcher thread in the server feeds a pool of worker processes.

Simulations never run in the event loop or in request threads. The dispatcher claims queued
jobs (queued -> running, attempt + 1) and submits them to a ``ProcessPoolExecutor``; the worker
reports progress to the store and writes the result itself. A worker that dies (crash, killed)
breaks the pool: its job is failed with that reason and a new pool is made; the server goes on.
At start, jobs left running by a previous server are queued again.
"""

from __future__ import annotations

import gc
import json
import logging
import multiprocessing
import os
import signal
import threading
import time
import traceback
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

import numpy as np

from models._process import MemberDied, kill_tree, pool_processes, stop_processes, wake_if_one_died

from .store import JobStore

log = logging.getLogger("dropperlife.jobs")

TIMEOUT_GRACE_S = 10.0
"""How long past the runtime limit a job's worker may take to stop before it is killed [s]."""

CANCEL_GRACE_S = 10.0
"""How long a worker whose job was cancelled (or purged, or superseded) may take to notice it at
its next progress report (every half second or so) before it is killed [s]."""

MAX_UNEXPLAINED_REQUEUES = 3
"""A job whose worker pool broke this many times in a row while it ran, without its own worker
being known to have died (it may die before it can report its pid), fails instead of being
queued again for ever."""


def _event(event: str, **fields: object) -> str:
    """One structured log line (JSON)."""
    return json.dumps({"event": event, **fields}, separators=(",", ":"), default=str)


class JobCancelled(Exception):
    """The job was cancelled (or superseded) while it ran."""


class JobTimeout(Exception):
    """The job ran past the runtime limit."""


class Progress:
    """Progress reporter handed to the pipeline inside a worker process.

    ``report(stage, fraction)`` throttles writes to the store, raises :class:`JobCancelled` when
    the job is no longer running under this attempt and :class:`JobTimeout` past the limit, and
    ends the process if the server that started it is gone (an orphaned worker must not race the
    restarted server's own run of the same job).
    """

    def __init__(self, store: JobStore, job_id: str, attempt: int, timeout_s: float) -> None:
        self.store, self.job_id, self.attempt, self.timeout_s = store, job_id, attempt, timeout_s
        self.parent = os.getppid()
        self.t0 = time.monotonic()
        self.last = 0.0
        self.stage = ""
        self.stage_t0 = self.t0
        self.timings: dict[str, float] = {}

    def report(self, stage: str, fraction: float) -> None:
        now = time.monotonic()
        if stage != self.stage:
            if self.stage:
                self.timings[self.stage] = round(now - self.stage_t0, 3)
            self.stage, self.stage_t0 = stage, now
            self.last = 0.0
        if os.getppid() != self.parent:
            os._exit(3)
        if now - self.t0 > self.timeout_s:
            raise JobTimeout(
                f"the job ran past the runtime limit of {self.timeout_s:g} s (setting DROPPERLIFE_JOB_TIMEOUT_S)"
            )
        if now - self.last >= 0.25 or fraction in (0.0, 1.0):
            self.last = now
            if not self.store.progress(self.job_id, self.attempt, stage, fraction, self.timings):
                raise JobCancelled(self.job_id)

    def close_stage(self) -> dict[str, float]:
        if self.stage:
            self.timings[self.stage] = round(time.monotonic() - self.stage_t0, 3)
            self.stage = ""
        return dict(self.timings)


def _handlers() -> dict[str, Callable[..., dict[str, Any]]]:
    from . import pipeline, simulations, studies

    return {
        "assessment": pipeline.run_assessment_job,
        "study": studies.run_study_job,
        "simulation": simulations.run_simulation_job,
    }


class ResourceUnavailable(RuntimeError):
    """Something the job needs outside it is not there (a Dask cluster): neither the input's
    fault nor the simulation's, and the same job can succeed once it is back."""


def failure_message(exc: Exception, stage: str) -> str:
    """What a user reads when a job fails: the domain's own reason for an input the simulation
    showed impossible (a ValueError names its field), a missing resource as such, a numerical
    failure as such, and for anything else no Python text, only where it happened (the log has
    the traceback)."""
    where = f" in the {stage} stage" if stage else ""
    if isinstance(exc, MemberDied):
        return f"{exc}{where}"
    if isinstance(exc, ResourceUnavailable):
        return f"the job could not run{where}: {exc}; nothing is wrong with the input: submit it again once it is back"
    if isinstance(exc, ValueError):
        return f"the input cannot be simulated{where}: {exc}"
    if isinstance(exc, RuntimeError | ArithmeticError | np.linalg.LinAlgError):
        return f"the simulation failed{where}: {exc}; a smaller options.time_step_s or element_length_m may help"
    return f"internal error{where}; the server log has the details under this job's id"


def run_job(data_dir: str, job_id: str, attempt: int, timeout_s: float) -> str:
    """Worker-process entry point: run one job and record its outcome in the store."""
    store = JobStore(Path(data_dir))
    record = store.get(job_id)
    if record is None or record.attempt != attempt or record.status != "running":
        return "superseded"
    store.set_worker(job_id, attempt, os.getpid())
    progress = Progress(store, job_id, attempt, timeout_s)
    try:
        handler = _handlers()[record.kind]
        try:
            summary = handler(store, record, progress)
        finally:
            # the job's member pool, shut down, is collected here and its queues' semaphores
            # unlinked before the outcome is recorded: a stop right after it (SIGTERM ends this
            # process without cleanup) would leave them to the resource tracker, reported leaked
            gc.collect()
    except JobCancelled:
        return "cancelled"
    except JobTimeout as exc:
        store.finish(job_id, attempt, "failed", error=str(exc), timings=progress.close_stage())
        return "failed"
    except Exception as exc:  # a failed job records why; the server goes on
        log.error(_event("job", id=job_id, status="failed", error=traceback.format_exc(limit=5)))
        store.finish(
            job_id, attempt, "failed", error=failure_message(exc, progress.stage), timings=progress.close_stage()
        )
        return "failed"
    store.finish(job_id, attempt, "succeeded", summary=summary, timings=progress.close_stage())
    return "succeeded"


def _worker_init() -> None:  # pragma: no cover - runs in the workers
    # one BLAS thread, as the member processes (the environment variables were set here after
    # numpy had started OpenBLAS with two threads: they changed nothing)
    from threadpoolctl import threadpool_limits

    from models._process import end_with_parent

    threadpool_limits(limits=1)

    from .logs import configure
    from .settings import get_settings

    configure(get_settings().log_level)  # a worker's log lines are JSON with time and level too

    end_with_parent()  # a job worker (and, through theirs, its member processes) ends with the server


class JobRunner:
    """Dispatcher thread plus process pool (the embedded default execution)."""

    def __init__(self, store: JobStore, workers: int, timeout_s: float) -> None:
        self.store = store
        self.workers = workers
        self.timeout_s = timeout_s
        self._pool: ProcessPoolExecutor | None = None
        self._running: dict[Future[str], tuple[str, int, float]] = {}
        self._pids: dict[Future[str], int] = {}  # each running job's worker, once it reported it
        self._orphaned: dict[Future[str], float] = {}  # since when its job is no longer its own
        self._requeues: dict[str, int] = {}  # unexplained requeues in a row, by job
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_worker_init,
        )

    def start(self) -> None:
        requeued = self.store.requeue_interrupted()
        if requeued:
            log.info(_event("requeued", jobs=requeued))
        self._pool = self._new_pool()
        self._thread = threading.Thread(target=self._loop, name="dropperlife-dispatcher", daemon=True)
        self._thread.start()

    def notify(self) -> None:
        self._wake.set()

    def stop(self) -> None:
        """Stop now (SIGTERM of the server, ``docker stop``): every job worker and what it
        started is ended within about 3 s; running jobs stay 'running' and are requeued at the
        next start, where they run again from the beginning."""
        self._stop.set()
        self._wake.set()
        pool = self._pool
        processes = pool_processes(pool)
        for proc in processes:  # members (and their children) first: nothing is left to hold pipes
            if proc.pid is not None:
                kill_tree(proc.pid, include_root=False)
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)
        stop_processes(processes, grace_s=2.0)
        if pool is not None:
            # With its processes gone the pool's manager thread ends; waiting for it (bounded)
            # lets it close the queues, whose semaphores the resource tracker would otherwise
            # report as leaked at exit.
            closer = threading.Thread(target=pool.shutdown, kwargs={"wait": True}, daemon=True)
            closer.start()
            closer.join(timeout=3.0)
            # the queues' semaphores are unlinked when they are collected, not at exit
            self._pool = pool = None
            with self._lock:
                self._running.clear()
            gc.collect()
        if self._thread is not None:
            self._thread.join(timeout=5)
            # the dispatcher may have held the pool (a local of its last pass) through the collect
            # above; with it joined, the pool's queues go now, their semaphores unlinked, instead
            # of being reported leaked by the resource tracker at exit
            gc.collect()

    @property
    def ready(self) -> str | None:
        """None when jobs can run, else why not (readiness)."""
        if self._thread is None:
            return "the job runner is not started"
        if not self._thread.is_alive() or self._stop.is_set():
            return "the job dispatcher has stopped"
        if self._pool is None:
            return "there is no worker pool"
        return None

    @property
    def busy(self) -> int:
        with self._lock:
            return len(self._running)

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                self._dispatch()
                wake_if_one_died(self._pool)  # a dead worker fails or requeues its job at once
                self._watch_timeouts()
            except Exception:  # pragma: no cover - keep dispatching whatever happens
                log.exception("dispatcher error")
            self._wake.wait(0.2)
            self._wake.clear()

    def _dispatch(self) -> None:
        free = self.workers - self.busy
        if free <= 0 or self._pool is None:
            return
        for job_id in self.store.queued(free):
            attempt = self.store.claim(job_id)
            if attempt is None:
                continue
            log.info(_event("job", id=job_id, status="running", attempt=attempt))
            try:
                fut = self._pool.submit(run_job, str(self.store.data_dir), job_id, attempt, self.timeout_s)
            except (BrokenProcessPool, RuntimeError):
                self.store.release(job_id, attempt)
                self._pool = self._new_pool()
                return
            with self._lock:
                self._running[fut] = (job_id, attempt, time.monotonic())
            fut.add_done_callback(self._done)

    def _done(self, fut: Future[str]) -> None:
        with self._lock:
            job_id, attempt, _ = self._running.pop(fut, ("", 0, 0.0))
            self._pids.pop(fut, None)
            self._orphaned.pop(fut, None)
            pool = self._pool
        if not job_id:
            return
        if self._stop.is_set():  # stopping: the job stays 'running' and is requeued at the next start
            log.info(_event("job", id=job_id, status="interrupted", attempt=attempt, reason="server stopping"))
            return
        exc = fut.exception()
        if not isinstance(exc, BrokenProcessPool):
            self._requeues.pop(job_id, None)
        if exc is None:
            log.info(_event("job", id=job_id, status=fut.result(), attempt=attempt))
        elif isinstance(exc, BrokenProcessPool):
            # The pool is broken for every job it ran: fail the job whose worker died, run the
            # others (their workers were stopped by the pool, not by their job) again.
            code = self._exit_code(pool, self._worker_of(job_id, attempt))
            unexplained = self._requeues.get(job_id, 0) + 1
            if (code is None or code == -signal.SIGTERM) and unexplained >= MAX_UNEXPLAINED_REQUEUES:
                self._requeues.pop(job_id, None)
                log.error(_event("job", id=job_id, status="failed", reason="pool broke again and again"))
                self.store.finish(
                    job_id,
                    attempt,
                    "failed",
                    error=f"the worker pool broke {unexplained} times in a row while this job ran (a worker that "
                    "dies at its start, e.g. out of memory, is not told apart from the job's): check the server log",
                )
            elif code is None or code == -signal.SIGTERM:
                self._requeues[job_id] = unexplained
                log.warning(_event("job", id=job_id, status="queued", reason="pool broke under another job"))
                self.store.release(job_id, attempt)
            else:
                self._requeues.pop(job_id, None)
                log.error(_event("job", id=job_id, status="failed", reason="worker died", exit_code=code))
                self.store.finish(
                    job_id,
                    attempt,
                    "failed",
                    error=f"the worker process running the job died (exit code {code}: crash or out of memory)",
                )
            with self._lock:
                if self._pool is pool:
                    self._pool = self._new_pool()
        else:
            log.error(_event("job", id=job_id, status="failed", error=f"{type(exc).__name__}: {exc}"))
            self.store.finish(job_id, attempt, "failed", error=f"{type(exc).__name__}: {exc}")
        self._wake.set()

    @staticmethod
    def _exit_code(pool: ProcessPoolExecutor | None, pid: int | None) -> int | None:
        """Exit code of a job's worker if it died by itself (None while it lives, or if unknown).

        The pool may notice the broken pipe a moment before the dead worker can be reaped, so
        poll for up to 2 s; a worker still alive then did not crash (its job is innocent).
        """
        if pid is None:
            return None
        procs = getattr(pool, "_processes", None) or {}
        proc = procs.get(pid)
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            if proc is not None:
                if proc.exitcode is not None:
                    return proc.exitcode
            else:  # not in the pool's table any more: ask the kernel (Linux)
                try:
                    state = Path(f"/proc/{pid}/stat").read_text().split()[2]
                except OSError:
                    return -signal.SIGKILL  # gone
                if state in ("Z", "X"):
                    return -signal.SIGKILL
            time.sleep(0.02)
        return None

    def _worker_of(self, job_id: str, attempt: int) -> int | None:
        """The pid the worker of this attempt reported (None before it did, or for another attempt)."""
        job = self.store.get(job_id)
        return job.worker_pid if job is not None and job.attempt == attempt else None

    def _watch_timeouts(self) -> None:
        """A worker stops its job at the limit itself (it checks every half second); one that
        has not done so ``TIMEOUT_GRACE_S`` later is stuck: its job fails and the worker is
        killed with everything it started (the pool then breaks: the other running jobs are
        queued again). A worker whose job is no longer its own (cancelled, purged, run again
        under a new attempt) stops at its next progress report; one that has not done so
        ``CANCEL_GRACE_S`` later is killed the same way, so it cannot hold its slot for ever."""
        now = time.monotonic()
        with self._lock:
            items = list(self._running.items())
        for fut, (job_id, attempt, t0) in items:
            job = self.store.get(job_id)
            mine = job is not None and job.attempt == attempt and job.status == "running"
            if mine and fut not in self._pids and job is not None and job.worker_pid is not None:
                self._pids[fut] = job.worker_pid  # kept: once the job is gone the store no longer says
            if not mine:
                since = self._orphaned.setdefault(fut, now)
                pid = self._pids.get(fut)
                if now - since > CANCEL_GRACE_S and pid is not None and not fut.done():
                    log.error(_event("job", id=job_id, status="stopped", reason="no longer its job", worker=pid))
                    self._pids.pop(fut, None)
                    kill_tree(pid)
                continue
            if now - t0 > self.timeout_s + TIMEOUT_GRACE_S:
                stopped = self.store.finish(
                    job_id,
                    attempt,
                    "failed",
                    error=f"the job ran past the runtime limit of {self.timeout_s:g} s "
                    "(setting DROPPERLIFE_JOB_TIMEOUT_S); its worker did not stop and was killed",
                )
                pid = self.store.worker_pid(job_id)
                if stopped and pid is not None:
                    log.error(_event("job", id=job_id, status="failed", reason="stuck past the limit", worker=pid))
                    kill_tree(pid)
