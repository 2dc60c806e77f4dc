"""Long Schemathesis run over the whole OpenAPI schema (the README's Reliability section).

    .venv/bin/python scripts/fuzz.py --examples 1500

Every operation gets ``--examples`` generated requests, valid and invalid (positive and
negative generation), with a fixed seed (hypothesis ``derandomize``), against the app in
process without job workers (submissions are queued, never run). Counted: requests by status
code, 5xx answers and responses outside their schema; the failures are printed with the
request that caused them. The exit status is 1 if there was any.
"""

from __future__ import annotations

import argparse
import collections
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import schemathesis
from hypothesis import HealthCheck, Phase, given, settings
from schemathesis import GenerationMode
from schemathesis.checks import not_a_server_error, response_schema_conformance, status_code_conformance

from service.app import create_app
from service.settings import Settings


def checks_for(operation: Any) -> list[Any]:
    """No 5xx, and every response as documented; /ready answers its documented 503 here, where
    the app runs without job workers (not ready by design)."""
    conformance = [response_schema_conformance, status_code_conformance]
    return conformance if operation.label == "GET /ready" else [not_a_server_error, *conformance]


def fuzz_operation(
    op: Any, examples: int, counts: collections.Counter[tuple[str, int]], failures: list[dict[str, Any]]
) -> None:
    """``examples`` generated requests of one operation, counted by status; failures recorded."""

    @given(case=op.as_strategy())
    @settings(
        max_examples=examples,
        derandomize=True,
        deadline=None,
        database=None,
        suppress_health_check=list(HealthCheck),
        phases=[Phase.explicit, Phase.generate],
    )
    def run(case: Any) -> None:
        response = case.call()
        counts[(op.label, response.status_code)] += 1
        try:
            case.validate_response(response, checks=checks_for(op))
        except Exception as exc:  # every failure is counted and printed
            failures.append({"operation": op.label, "status": response.status_code, "failure": str(exc)[:600]})

    run()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--examples", type=int, default=1500, help="generated requests per operation")
    args = parser.parse_args()
    app = create_app(Settings(data_dir=Path(tempfile.mkdtemp()), max_queue=10_000_000), start_runner=False)
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    schema.config.generation.update(modes=[GenerationMode.POSITIVE, GenerationMode.NEGATIVE])
    counts: collections.Counter[tuple[str, int]] = collections.Counter()
    failures: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    for result in schema.get_all_operations():
        op = result.ok()
        fuzz_operation(op, args.examples, counts, failures)
        n = sum(v for (label, _), v in counts.items() if label == op.label)
        print(f"{op.label}: {n} requests", flush=True)
    by_status: collections.Counter[int] = collections.Counter()
    server_errors = 0
    for (label, status), v in counts.items():
        by_status[status] += v
        if status >= 500 and label != "GET /ready":  # /ready's 503: not ready without workers, as documented
            server_errors += v
    summary = {
        "requests": sum(counts.values()),
        "operations": len({label for label, _ in counts}),
        "seconds": round(time.perf_counter() - t0),
        "by_status": {str(k): v for k, v in sorted(by_status.items())},
        "server_errors": server_errors,
        "failures": len(failures),
    }
    print(json.dumps(summary))
    for f in failures[:50]:
        print(json.dumps(f))
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
