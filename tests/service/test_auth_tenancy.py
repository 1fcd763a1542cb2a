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
    if path.startswith("/api/v1/analyses/"):  # an analysis's artifacts are its JSON and figures
        ids = {**ids, "name": "analysis.json"}
    if "/view/series/" in path:  # a job view's series (every job has its position error)
        ids = {**ids, "name": "position_error"}
    return path.format(**{"frame": 0, "side": "left", **ids})


#: a second cheap embodiment for the analysis (an analysis compares ≥ 2): the stick figure under another name
TWIN_FILES = {
    "egosim_twin_stick.py": 'from egosim.plugin import Manifest\nMANIFEST = Manifest(name="twin", version="0.1.0", '
                            'runtime="egosim_twin_stick_runtime:Twin", modalities=("proprioception", "vestibular"), '
                            'default_options={"bone_scale": 1.0, "pace": 0.0, "face_touch_m": 0.06, "hold_until": ""}, '
                            'api_version=2)\n',
    "egosim_twin_stick_runtime.py": "from egosim_example_stick.embodiment import StickFigure\n"
                                    "from egosim_twin_stick import MANIFEST\n\n\nclass Twin(StickFigure):\n"
                                    "    manifest = MANIFEST\n",
    "egosim_twin_stick-0.1.0.dist-info/METADATA": "Metadata-Version: 2.1\nName: egosim-twin-stick\nVersion: 0.1.0\n",
    "egosim_twin_stick-0.1.0.dist-info/entry_points.txt": "[egosim.embodiments]\ntwin = egosim_twin_stick:MANIFEST\n",
}


@pytest.fixture(scope="module")
def twin(tmp_path_factory, stick_plugin):
    import importlib
    import sys

    from egosim import registry

    folder = tmp_path_factory.mktemp("twin-plugin")
    for name, text in TWIN_FILES.items():
        (folder / name).parent.mkdir(exist_ok=True)
        (folder / name).write_text(text)
    sys.path.insert(0, str(folder))
    importlib.invalidate_caches()
    registry.refresh()
    yield "twin"
    sys.path.remove(str(folder))
    importlib.invalidate_caches()
    registry.refresh()


@pytest.fixture(scope="module")
def embedded(tmp_path_factory, serve):
    """The embedded default (as conftest's), with the failed-key limit out of the way: this module presents 40+
    bad keys from one address on purpose, and asserts the 401 each gets (the 429 is tested in test_load.py)."""
    from egosim.settings import Settings

    settings = Settings(data_dir=tmp_path_factory.mktemp("egosim-data"), broker_url=None, database_url=None,
                        max_upload_bytes=4 * 1024 * 1024, heartbeat_s=0.5, stale_after_s=3.0, workers=1,
                        auth_fail_limit=10_000)
    with serve(settings) as server:
        yield server


@pytest.fixture(scope="module")
def lab_a_objects(embedded, session_file, stick_plugin, twin, wait_job, upload_file):
    with embedded.client("a") as client:
        sid = upload_file(client, session_file).json()["id"]
        coding = client.post(f"/api/v1/sessions/{sid}/codings", files=[("files", ("coding.csv", CODING, "text/csv"))])
        assert coding.status_code == 201, coding.text
        job = wait_job(client, client.post("/api/v1/jobs", json={"session_id": sid, "embodiment": stick_plugin}).json()["id"])
        batch = client.post("/api/v1/batches", json={"session_ids": [sid], "embodiments": [stick_plugin, twin]}).json()
        for member in batch["jobs"]:
            assert wait_job(client, member["id"])["status"] == "succeeded"
        options = {"window_s": 0.25, "k_max": 3, "k_headline": 2, "permutations": 20}
        r = client.post("/api/v1/analyses", json={"kind": "invariance", "batch_id": batch["id"], "options": options})
        assert r.status_code == 202, r.text
        analysis = wait_job(client, r.json()["id"])
    assert job["status"] == "succeeded" and job["coding_id"] == coding.json()["id"]
    assert analysis["status"] == "succeeded", analysis
    return {"session_id": sid, "job_id": job["id"], "name": "report.json", "coding_id": job["coding_id"],
            "batch_id": batch["id"], "analysis_id": analysis["id"]}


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
    # (a job or batch on another lab's session, routes without an id in the path, is in the test below)
    with embedded.client("b") as client:
        r = client.request(method, _fill(path, lab_a_objects))
    assert r.status_code == 404, (method, path, r.status_code, r.text)
    with embedded.client("a") as client:  # and the owner still sees it (the 404 was about tenancy)
        if method == "GET":
            mine = client.request(method, _fill(path, lab_a_objects))
            if path.endswith("/comparison"):  # the stick has no touch: the owner is told why there is nothing
                assert mine.status_code == 404 and "has no behaviour annotation" in mine.json()["detail"], mine.text
            elif path.endswith("/link"):  # local storage has no direct links: the owner is told where to download
                assert mine.status_code == 409 and "no direct links" in mine.json()["detail"], mine.text
            elif "/eyes/" in path:  # the stick has no eyes: the owner is told to run with vision
                assert mine.status_code == 404 and "no left eye images" in mine.json()["detail"], mine.text
            else:
                assert mine.status_code == 200, (path, mine.text)


def test_other_labs_data_is_not_listed(embedded, lab_a_objects):
    with embedded.client("b") as client:
        assert lab_a_objects["session_id"] not in [s["id"] for s in client.get("/api/v1/sessions").json()["data"]]
        assert lab_a_objects["job_id"] not in [j["id"] for j in client.get("/api/v1/jobs").json()["data"]]
        assert lab_a_objects["job_id"] not in [r["job_id"] for r in client.get("/api/v1/reports").json()["data"]]
        r = client.post("/api/v1/jobs", json={"session_id": lab_a_objects["session_id"], "embodiment": "stick"})
        assert r.status_code == 404  # a job on another lab's session
        assert lab_a_objects["batch_id"] not in [b["id"] for b in client.get("/api/v1/batches").json()["data"]]
        assert lab_a_objects["analysis_id"] not in [a["id"] for a in client.get("/api/v1/analyses").json()["data"]]
        r = client.post("/api/v1/batches", json={"session_ids": [lab_a_objects["session_id"]], "embodiments": ["stick"]})
        assert r.status_code == 404  # a batch of another lab's session
        for body in ({"job_ids": [lab_a_objects["job_id"]]}, {"batch_id": lab_a_objects["batch_id"]}):
            r = client.post("/api/v1/analyses", json={"kind": "invariance", **body})
            assert r.status_code == 404, r.text  # an analysis of another lab's jobs or batch


def test_same_file_in_two_labs_gives_two_sessions(embedded, session_file, upload_file, lab_a_objects):
    with embedded.client("b") as client:
        r = upload_file(client, session_file)
    assert r.status_code == 201 and r.json()["id"] != lab_a_objects["session_id"]
