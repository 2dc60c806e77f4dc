"""Schemathesis over the whole OpenAPI schema: no 5xx and no response outside its schema.

Valid and invalid requests (positive and negative generation) for every operation, with a
fixed seed (``derandomize``) so a run is reproducible, bounded to keep the suite short. The
longer run quoted in the README (section Reliability) is ``scripts/fuzz.py``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, Phase, given, settings
from schemathesis import GenerationMode
from schemathesis.checks import not_a_server_error, response_schema_conformance, status_code_conformance

from service.app import create_app
from service.settings import Settings

EXAMPLES_PER_OPERATION = 40


def _schema(data_dir: Path) -> Any:
    app = create_app(Settings(data_dir=data_dir, max_queue=1_000_000), start_runner=False)
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    schema.config.generation.update(modes=[GenerationMode.POSITIVE, GenerationMode.NEGATIVE])
    return schema


def _operations(tmp_path_factory: pytest.TempPathFactory) -> list[Any]:
    return [result.ok() for result in _schema(tmp_path_factory.mktemp("fuzz")).get_all_operations()]


@pytest.fixture(scope="module")
def operations(tmp_path_factory: pytest.TempPathFactory) -> list[Any]:
    return _operations(tmp_path_factory)


def checks_for(operation: Any) -> list[Any]:
    """No 5xx, and every response as documented; /ready answers its documented 503 here, where
    the app runs without job workers (not ready by design)."""
    conformance = [response_schema_conformance, status_code_conformance]
    return conformance if operation.label == "GET /ready" else [not_a_server_error, *conformance]


def fuzz(operation: Any, examples: int, seen: Callable[[int], None]) -> None:
    """Run ``examples`` generated cases of one operation; raise on a 5xx or a schema breach."""

    @given(case=operation.as_strategy())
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
        seen(response.status_code)
        case.validate_response(response, checks=checks_for(operation))

    run()


@pytest.mark.slow
def test_no_operation_answers_5xx_or_breaks_its_schema(operations: list[Any]) -> None:
    statuses: list[int] = []
    for op in operations:
        if op.label != "GET /ready":  # its 503 is checked as documented, above
            fuzz(op, EXAMPLES_PER_OPERATION, statuses.append)
        else:
            fuzz(op, EXAMPLES_PER_OPERATION, lambda status: None)
    assert len(operations) >= 14  # every operation was reached
    assert len(statuses) >= 5 * len(operations) and all(s < 500 for s in statuses)
    assert any(200 <= s < 300 for s in statuses) and any(s == 422 for s in statuses)
