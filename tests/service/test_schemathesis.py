"""Property-based API testing against the committed OpenAPI document: no 5xx, responses match the schema.

Half of the generated requests get the ids of real objects of the caller's lab, so the success answers (job,
artifact list, file download) are checked against the schema too, not only the 404s of random ids.
"""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import pytest

try:  # in the test extra: only a bare install lacks it, and CI (EGOSIM_REQUIRE_SERVICES=1) must run this module
    import schemathesis
    from hypothesis import HealthCheck, settings
    from schemathesis.checks import not_a_server_error
    from schemathesis.specs.openapi.checks import (
        content_type_conformance,
        response_headers_conformance,
        response_schema_conformance,
        status_code_conformance,
    )
except ImportError as exc:
    if os.environ.get("EGOSIM_REQUIRE_SERVICES"):
        raise
    pytest.skip(f"pip install schemathesis (in the test extra): {exc}", allow_module_level=True)

SPEC = Path(__file__).resolve().parents[2] / "openapi.json"
schema = schemathesis.openapi.from_path(str(SPEC))
CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance, response_headers_conformance,
          response_schema_conformance]
_turn = itertools.count()
#: examples per operation and backend: a few in the suite, thousands of requests in bench/bench_schemathesis.py
EXAMPLES = int(os.environ.get("EGOSIM_SCHEMATHESIS_EXAMPLES", "10"))
#: where the bench learns how many requests were made (one line per request)
COUNT_FILE = os.environ.get("EGOSIM_SCHEMATHESIS_COUNT_FILE")


@pytest.fixture(scope="module")
def real_objects(request):
    """Per backend: a session and a job of lab "a" (the job has finished on the embedded backend)."""
    made: dict[str, dict[str, str]] = {}

    def get(backend: str, server) -> dict[str, str]:
        if backend not in made:
            session_file = request.getfixturevalue("session_file")
            upload = request.getfixturevalue("upload_file")
            with server.client() as client:
                sid = upload(client, session_file).json()["id"]
                job = client.post("/api/v1/jobs", json={"session_id": sid, "embodiment": "stick"}).json()["id"]
                if backend == "embedded":
                    request.getfixturevalue("wait_job")(client, job)
            made[backend] = {"session_id": sid, "job_id": job, "name": "report.json"}
        return made[backend]

    return get


@pytest.mark.parametrize("backend", ["embedded", "deployed"])  # SQLite + pool; PostgreSQL + Celery/Redis
@schema.parametrize()
@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
def test_api_never_fails_on_generated_requests(case, backend, request, real_objects, stick_plugin):
    server = request.getfixturevalue(backend)
    if case.path_parameters and case.method.upper() != "DELETE" and next(_turn) % 2 == 0:
        real = real_objects(backend, server)
        case.path_parameters = {k: real.get(k, v) for k, v in case.path_parameters.items()}
    case.call_and_validate(base_url=server.url, headers={"X-API-Key": server.keys["a"]}, checks=CHECKS)
    if COUNT_FILE:
        with open(COUNT_FILE, "a") as out:
            out.write(f"{backend} {case.method.upper()} {case.path}\n")
