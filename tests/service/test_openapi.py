"""The OpenAPI document: committed file up to date; schemathesis finds no 5xx, no violation."""

from __future__ import annotations

import json
from pathlib import Path

import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis.specs.openapi.checks import positive_data_acceptance

from service import openapi
from service.main import create_app
from service.settings import Settings
from tests.service.conftest import live_server, server_settings


def test_committed_openapi_matches_the_app() -> None:
    committed = openapi.DEFAULT_PATH.read_text()
    assert committed == openapi.render(), "openapi/openapi.json drifted: python -m service.openapi"


def test_operation_ids_are_stable() -> None:
    document = create_app(Settings(), run_workers=False).openapi()
    ids = sorted(
        operation["operationId"]
        for path in document["paths"].values()
        for operation in path.values()
    )
    assert ids == [
        "createJob",
        "createStreamToken",
        "deleteJob",
        "getJob",
        "getJobLayerPoints",
        "getJobLayerSvg",
        "getJobResult",
        "getJobResult3mf",
        "getJobResultCli",
        "getJobResultFormat",
        "getJobResultSheetSvg",
        "getJobResultSvg",
        "getJobResultZip",
        "healthz",
        "listJobs",
        "metrics",
        "readyz",
        "streamJobEvents",
    ]


def test_every_error_is_documented_as_problem_json() -> None:
    document = json.loads(openapi.DEFAULT_PATH.read_text())
    for path in document["paths"].values():
        for operation in path.values():
            for status, response in operation["responses"].items():
                if status.startswith(("4", "5")):
                    assert list(response["content"]) == ["application/problem+json"]


KEY = "schema-test-key"


def test_api_conforms_to_its_schema(tmp_path: Path) -> None:
    """Every operation, a few examples each: no 5xx, every response matches the document.

    Auth is on (the same key for the API and /metrics), so schemathesis also checks that
    bad credentials are refused.
    """
    settings_ = server_settings(tmp_path / "data", api_keys=frozenset({KEY}), metrics_key=KEY)
    with live_server(settings_) as live:
        loaded = schemathesis.openapi.from_url(f"{live.url}/openapi.json")
        operations = [result.ok() for result in loaded.get_all_operations()]
        assert len(operations) == 18
        for operation in operations:
            _check(operation)


def _check(operation: schemathesis.APIOperation) -> None:
    @given(case=operation.as_strategy())
    @settings(
        max_examples=10,
        deadline=None,
        database=None,
        derandomize=True,
        suppress_health_check=list(HealthCheck),
    )
    def conforms(case: schemathesis.Case) -> None:
        # a schema-valid upload may still hold no readable cloud: 422 is right there
        case.call_and_validate(
            headers={"Authorization": f"Bearer {KEY}"},
            excluded_checks=[positive_data_acceptance],
        )

    conforms()
