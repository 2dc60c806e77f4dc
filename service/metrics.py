"""Prometheus metrics (the well-kept ``prometheus_client``), one registry per app.

Request counts and latencies are recorded by :class:`service.middleware.RequestContext`, by
route template (``/v1/assessments/{job_id}``, not the id: bounded cardinality). Job figures are
read from the job store at scrape time, so they are right whichever process ran the jobs and
survive restarts: jobs by kind and state, the queue length, and the wall time of each stage of
every job that succeeded (a summary: count and sum, running totals kept in the store, so a purge
never takes them back and they only grow, as Prometheus expects of them).
"""

from __future__ import annotations

from collections.abc import Iterator

from prometheus_client import CollectorRegistry, Counter, Histogram
from prometheus_client.core import GaugeMetricFamily, Metric, SummaryMetricFamily
from prometheus_client.registry import Collector

from .store import JobStore

KINDS = ("assessment", "study", "simulation")
STATES = ("queued", "running", "succeeded", "failed", "cancelled")


HTTP_METHODS = frozenset({"GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS", "TRACE", "CONNECT"})
"""The request methods (RFC 9110 9.1, PATCH: RFC 5789) the metrics label as themselves; any other is "other"."""


class JobCollector(Collector):
    """Job figures from the store, at each scrape."""

    def __init__(self, store: JobStore) -> None:
        self.store = store

    def collect(self) -> Iterator[Metric]:
        counts, stages = self.store.statistics()
        jobs = GaugeMetricFamily("dropperlife_jobs", "Jobs in the store by kind and state", labels=["kind", "status"])
        for kind in KINDS:
            for status in STATES:
                jobs.add_metric([kind, status], counts.get((kind, status), 0))
        yield jobs
        queue = GaugeMetricFamily("dropperlife_queue_length", "Jobs waiting for a worker")
        queue.add_metric([], sum(n for (_, status), n in counts.items() if status == "queued"))
        yield queue
        durations = SummaryMetricFamily(
            "dropperlife_stage_duration_seconds",
            "Wall time of each stage of every job that succeeded (running totals, kept through purges)",
            labels=["kind", "stage"],
        )
        for (kind, stage), (count, total) in sorted(stages.items()):
            durations.add_metric([kind, stage], count_value=count, sum_value=total)
        yield durations


class Metrics:
    """The app's registry with the HTTP request metrics and the store's job figures."""

    def __init__(self, store: JobStore) -> None:
        self.registry = CollectorRegistry()
        self.requests = Counter(
            "dropperlife_http_requests",
            "HTTP requests by method, route and status",
            ["method", "route", "status"],
            registry=self.registry,
        )
        self.latency = Histogram(
            "dropperlife_http_request_duration_seconds",
            "HTTP request latency by method and route",
            ["method", "route"],
            buckets=(0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0),
            registry=self.registry,
        )
        self.registry.register(JobCollector(store))

    def observe(self, method: str, route: str, status: int, seconds: float) -> None:
        method = method if method in HTTP_METHODS else "other"  # a client's own verb is no new series
        self.requests.labels(method, route, str(status)).inc()
        self.latency.labels(method, route).observe(seconds)
