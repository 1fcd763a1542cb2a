"""No key, no data: every /api/v1 route answers 401 without a valid key, and 404 for another lab's ids."""

from __future__ import annotations

import pytest
from egosim.api import create_app

ROUTES = [
    (method.upper(), path)
    for path, item in create_app().openapi()["paths"].items()
    for method in item
    if path.startswith("/api/v1")
]


#: a manual coding of the 2 s test session (plain CSV)
CODING = b"limb,location,onset,offset,behaviour\nLH,5L,0.1,0.6,touch\nRH,13R,0.4,1.2,touch\n"


def _fill(path: str, ids: dict[str, str]) -> str:
    return path.format(**ids)


@pytest.fixture(scope="module")
def lab_a_objects(embedded, session_file, stick_plugin, wait_job, upload_file):
    with embedded.client("a") as client:
        sid = upload_file(client, session_file).json()["id"]
        coding = client.post(f"/api/v1/sessions/{sid}/codings", files=[("files", ("coding.csv", CODING, "text/csv"))])
        assert coding.status_code == 201, coding.text
        job = wait_job(client, client.post("/api/v1/jobs", json={"session_id": sid, "embodiment": stick_plugin}).json()["id"])
    assert job["status"] == "succeeded" and job["coding_id"] == coding.json()["id"]
    return {"session_id": sid, "job_id": job["id"], "name": "report.json", "coding_id": job["coding_id"]}


def test_every_route_is_covered():
    assert len(ROUTES) >= 12
    assert ("POST", "/api/v1/sessions") in ROUTES and ("GET", "/api/v1/jobs/{job_id}/artifacts/{name}") in ROUTES


@pytest.mark.parametrize(("method", "path"), ROUTES)
@pytest.mark.parametrize("key", [None, "", "egk_not-a-real-key", "x" * 300])
def test_missing_or_invalid_key_is_401(embedded, lab_a_objects, method, path, key):
    headers = {} if key is None else {"X-API-Key": key}
    with embedded.client(lab=None) as client:
        r = client.request(method, _fill(path, lab_a_objects), headers=headers)
    assert r.status_code == 401, (method, path, r.status_code, r.text)
    assert "detail" in r.json()


def test_revoked_key_is_401(embedded):
    from egosim.db.engine import Database
    from egosim.db.keys import revoke_key

    key = embedded.new_key("revoked-lab")
    with embedded.client(lab=None) as client:
        assert client.get("/api/v1/sessions", headers={"X-API-Key": key}).status_code == 200
        db = Database(embedded.settings.resolved_database_url)
        with db.session() as s:
            revoke_key(s, key[:12])
        db.dispose()
        assert client.get("/api/v1/sessions", headers={"X-API-Key": key}).status_code == 401


@pytest.mark.parametrize(("method", "path"), [r for r in ROUTES if "{" in r[1]])
def test_other_labs_ids_are_404(embedded, lab_a_objects, method, path):
    with embedded.client("b") as client:
        kwargs = {"json": {"session_id": lab_a_objects["session_id"], "embodiment": "stick"}} if method == "POST" and path == "/api/v1/jobs" else {}
        r = client.request(method, _fill(path, lab_a_objects), **kwargs)
    assert r.status_code == 404, (method, path, r.status_code, r.text)
    with embedded.client("a") as client:  # and the owner still sees it (the 404 was about tenancy)
        if method == "GET":
            mine = client.request(method, _fill(path, lab_a_objects))
            if path.endswith("/comparison"):  # the stick has no touch: the owner is told why there is nothing
                assert mine.status_code == 404 and "has no behaviour annotation" in mine.json()["detail"], mine.text
            else:
                assert mine.status_code == 200, (path, mine.text)


def test_other_labs_data_is_not_listed(embedded, lab_a_objects):
    with embedded.client("b") as client:
        assert lab_a_objects["session_id"] not in [s["id"] for s in client.get("/api/v1/sessions").json()["data"]]
        assert lab_a_objects["job_id"] not in [j["id"] for j in client.get("/api/v1/jobs").json()["data"]]
        assert lab_a_objects["job_id"] not in [r["job_id"] for r in client.get("/api/v1/reports").json()["data"]]
        r = client.post("/api/v1/jobs", json={"session_id": lab_a_objects["session_id"], "embodiment": "stick"})
        assert r.status_code == 404  # a job on another lab's session


def test_same_file_in_two_labs_gives_two_sessions(embedded, session_file, upload_file, lab_a_objects):
    with embedded.client("b") as client:
        r = upload_file(client, session_file)
    assert r.status_code == 201 and r.json()["id"] != lab_a_objects["session_id"]
