"""The committed openapi.json is what the app serves (regenerate: python -m egosim.api.openapi > openapi.json)."""

from __future__ import annotations

import json
from pathlib import Path

from egosim.api.openapi import openapi_document

COMMITTED = Path(__file__).resolve().parents[2] / "openapi.json"


def test_committed_openapi_has_not_drifted():
    assert COMMITTED.is_file(), "openapi.json is missing: python -m egosim.api.openapi > openapi.json"
    assert json.loads(COMMITTED.read_text()) == json.loads(openapi_document()), (
        "the API changed: regenerate with python -m egosim.api.openapi > openapi.json and commit it"
    )


def test_served_openapi_matches(embedded):
    with embedded.client(lab=None) as client:
        served = client.get("/openapi.json").json()
    assert served == json.loads(COMMITTED.read_text())


def test_contract_routes_are_documented():
    paths = json.loads(COMMITTED.read_text())["paths"]
    for path, method in [
        ("/api/v1/sessions", "post"), ("/api/v1/sessions", "get"), ("/api/v1/sessions/{session_id}", "get"),
        ("/api/v1/sessions/{session_id}", "delete"), ("/api/v1/jobs", "post"), ("/api/v1/jobs/{job_id}", "get"),
        ("/api/v1/jobs/{job_id}/cancel", "post"), ("/api/v1/jobs/{job_id}/artifacts", "get"),
        ("/api/v1/jobs/{job_id}/artifacts/{name}", "get"), ("/api/v1/plugins", "get"), ("/healthz", "get"),
    ]:
        assert method in paths[path], (method, path)
    assert "413" in paths["/api/v1/sessions"]["post"]["responses"]
