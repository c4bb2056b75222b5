"""Schemathesis against `/openapi.json` of a live server: every operation, every check (no 500,
responses as documented, bad input refused, good input accepted, auth enforced), a short
profile (`SCHEMATHESIS_EXAMPLES`, default 12 per operation; `bench/` runs long ones)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, given
from hypothesis import settings as hypothesis_settings
from schemathesis import GenerationMode
from schemathesis.specs.openapi.checks import positive_data_acceptance
from server_helpers import TEST_TOKEN, uvicorn_in_thread

from server.app import create_app
from server.core.config import Settings

EXAMPLES = int(os.environ.get("SCHEMATHESIS_EXAMPLES", "12"))
STATEFUL = {"POST /api/goal", "POST /api/missions", "POST /api/velocity"}
"""Operations whose schema-valid requests may be refused by the state (422 with a reason): a
goal outside the current map, a waypoint mission's return home before any pose, a full queue,
a speed beyond the configured limits. For them schemathesis's positive-acceptance check is
replaced by: a 422 of a schema-valid body says why, as `server.api.guards.unprocessable` does."""
AUTH = {"Authorization": f"Bearer {TEST_TOKEN}"}


@pytest.fixture(scope="module")
def live_api(module_lcm_url: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A real uvicorn with the app (no nodes, its own bus and data directory)."""
    settings = Settings(
        lcm_url=module_lcm_url,
        nodes=[],
        viser_enabled=False,
        token=TEST_TOKEN,
        data_dir=tmp_path_factory.mktemp("schemathesis") / "data",
    )
    with uvicorn_in_thread(settings) as port:
        yield f"http://127.0.0.1:{port}"


def _operations() -> list[Any]:
    """Every operation of the app's OpenAPI (made without starting the app)."""
    spec = create_app(Settings(nodes=[], viser_enabled=False, token=TEST_TOKEN)).openapi()
    schema = schemathesis.openapi.from_dict(spec)
    return [result.ok() for result in schema.get_all_operations()]


OPERATIONS = _operations()


@pytest.mark.parametrize("operation", OPERATIONS, ids=lambda op: op.label)
def test_every_operation_keeps_its_contract(operation: Any, live_api: str) -> None:
    """Valid and invalid requests of one operation, every check of schemathesis."""
    strategy = operation.as_strategy(GenerationMode.POSITIVE) | operation.as_strategy(
        GenerationMode.NEGATIVE
    )

    @hypothesis_settings(
        max_examples=EXAMPLES,
        deadline=None,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(case=strategy)
    def check(case: Any) -> None:
        if operation.label not in STATEFUL:
            case.call_and_validate(base_url=live_api, headers=AUTH)
            return
        response = case.call_and_validate(
            base_url=live_api, headers=AUTH, excluded_checks=[positive_data_acceptance]
        )
        if response.status_code == 422:
            detail = response.json()["detail"]
            # pydantic's errors (a field, or the whole body missing / not JSON) vs the server's
            # own refusals of a schema-valid body, which must state the robot's reason
            refusals = [d for d in detail if d["loc"] == ["body"] and d["type"] == "value_error"]
            schema_errors = [d for d in detail if d not in refusals]
            assert schema_errors or (refusals and all(d["msg"] for d in refusals))

    check()
