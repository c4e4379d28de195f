"""The viewer's API fuzzed from its own OpenAPI schema (schemathesis).

Schemathesis reads the schema FastAPI generates for the app (request bodies
from the pydantic models, the documented error statuses of every route) and
sends valid and invalid requests built from it, in this process (ASGI).  The
property: no 5xx but the documented 503 (queue full) and 504 (time limit);
every status is one the schema documents (or FastAPI's own 422 for a body
it cannot parse), with the content type it documents; every error is JSON
``{"error": "..."}``; no floating-point warning on the way.  Bounded
examples per route (derandomized for CI; ``bench/fuzz_readers.py`` runs more).
"""

from __future__ import annotations

import os

import pytest

schemathesis = pytest.importorskip("schemathesis")
from hypothesis import HealthCheck, Phase, settings  # noqa: E402
from schemathesis.checks import not_a_server_error, positive_data_acceptance  # noqa: E402

from rangeloc import load_workspace  # noqa: E402
from rangeloc.viewer import create_app  # noqa: E402

from conftest import MAPS  # noqa: E402

EXAMPLES = int(os.environ.get("RANGELOC_FUZZ_EXAMPLES", "0")) or 40

APP = create_app(load_workspace(MAPS / "paper" / "square5.geojson"))
# A body that violates the schema must be refused: 422, or 413 when it is over the size
# limit (schemathesis's default list lacks 413).
CONFIG = schemathesis.config.SchemathesisConfig.from_dict(
    {"checks": {"negative_data_rejection": {"expected-statuses": [400, 404, 405, 413, 415, 422]}}}
)
SCHEMA = schemathesis.openapi.from_dict(APP.openapi(), config=CONFIG)
SCHEMA.app = APP


def test_schema_documents_the_error_statuses():
    post = APP.openapi()["paths"]["/api/locate"]["post"]
    assert {"413", "415", "422", "503", "504"} <= set(post["responses"])
    assert "requestBody" in post


@pytest.mark.parametrize("route", ["LocateRequest", "SimulateRequest", "LocalRequest"])
def test_documented_examples_are_answered(route):
    from starlette.testclient import TestClient

    path = {"LocateRequest": "/api/locate", "SimulateRequest": "/api/simulate", "LocalRequest": "/api/local"}[route]
    examples = APP.openapi()["components"]["schemas"][route]["examples"]
    assert examples
    with TestClient(APP) as client:
        for body in examples:
            r = client.post(path, json=body)
            assert r.status_code == 200, (body, r.text[:300])


@pytest.mark.filterwarnings("error::RuntimeWarning")  # numpy's floating-point warnings, in the app's threads too
@SCHEMA.parametrize()
@settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
          suppress_health_check=list(HealthCheck), phases=(Phase.explicit, Phase.generate))
def test_api_from_its_schema(case):
    response = case.call()
    status = response.status_code
    # 503 is for a full queue, which one request at a time never fills.
    assert status < 500 or status == 504, f"{status} for {case.method} {case.path}: {response.text[:300]}"
    if status >= 400:
        body = response.json()
        assert isinstance(body, dict) and isinstance(body.get("error"), str) and body["error"], response.text[:300]
    # Excluded: the 5xx check (503/504 are documented; checked above), and "schema-valid data is
    # accepted": the schema cannot say that readings must match the beams or fit the map, so
    # such bodies get the documented 422.
    case.validate_response(response, excluded_checks=[not_a_server_error, positive_data_acceptance])
