"""Batches (studies) and analyses as jobs (issue #13, CONTRACT §9), through the real API: fan-out, a corrupt session
that does not stop the others, resume that re-runs nothing that succeeded (attempts counted), cancel, the summary
as JSON and CSV, lab isolation, analysis validation and one analysis job end to end; on SQLite and PostgreSQL
(in-process pool), and on PostgreSQL + Redis with a real `egosim worker`. Plus `egosim batch` on a folder.

A worker SIGKILLed in the middle of a batch job loses nothing: a batch job is an ordinary row of the jobs table,
so the recovery tests cover it (test_celery_postgres.py::test_sigkilled_worker_job_is_rerun_exactly_once,
test_embedded_restart.py, test_faults.py).

Two embodiments are needed for an analysis; the second, `twin`, is the example `stick` plugin under another
name, registered for this module from a temporary folder on sys.path (and PYTHONPATH for worker processes).
"""

from __future__ import annotations

import csv
import importlib
import io
import json
import os
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

ANALYSIS_OPTIONS = {"window_s": 0.5, "k_max": 4, "k_headline": 2, "permutations": 20}
TWIN_MANIFEST = '''
from egosim.plugin import Manifest
MANIFEST = Manifest(name="twin", version="0.1.0", runtime="egosim_twin_stick_runtime:Twin",
                    modalities=("proprioception", "vestibular"),
                    default_options={"bone_scale": 1.0, "pace": 0.0, "face_touch_m": 0.06, "hold_until": ""},
                    api_version=2)
'''
TWIN_RUNTIME = '''
from egosim_example_stick.embodiment import StickFigure
from egosim_twin_stick import MANIFEST

class Twin(StickFigure):
    manifest = MANIFEST
'''


def register_twin(folder: Path) -> Path:
    """A second cheap embodiment `twin` (the stick figure again), visible to this process after
    `registry.refresh()` and to subprocesses with `folder` on PYTHONPATH."""
    (folder / "egosim_twin_stick.py").write_text(TWIN_MANIFEST)
    (folder / "egosim_twin_stick_runtime.py").write_text(TWIN_RUNTIME)
    dist = folder / "egosim_twin_stick-0.1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: egosim-twin-stick\nVersion: 0.1.0\n")
    (dist / "entry_points.txt").write_text("[egosim.embodiments]\ntwin = egosim_twin_stick:MANIFEST\n")
    return folder


@pytest.fixture(scope="module")
def twin(tmp_path_factory, stick_plugin):
    from egosim import registry

    folder = register_twin(tmp_path_factory.mktemp("twin-plugin"))
    sys.path.insert(0, str(folder))
    importlib.invalidate_caches()
    registry.refresh()
    assert "twin" in registry.available()
    yield folder
    sys.path.remove(str(folder))
    importlib.invalidate_caches()
    registry.refresh()


@pytest.fixture(scope="module")
def sqlite_server(tmp_path_factory, serve, twin):
    from egosim.settings import Settings

    settings = Settings(data_dir=tmp_path_factory.mktemp("egosim-data"), broker_url=None, database_url=None,
                        heartbeat_s=0.5, stale_after_s=3.0, workers=1)
    with serve(settings) as server:
        yield server


@pytest.fixture(scope="module")
def postgres_server(tmp_path_factory, serve, twin, new_postgres_schema):
    from egosim.settings import Settings

    for url in new_postgres_schema("egosim_batches"):
        settings = Settings(data_dir=tmp_path_factory.mktemp("egosim-data"), broker_url=None, database_url=url,
                            heartbeat_s=0.5, stale_after_s=3.0, workers=1)
        with serve(settings) as server:
            yield server


@pytest.fixture(params=["sqlite", "postgres"])
def server(request):
    return request.getfixturevalue(f"{request.param}_server")


@pytest.fixture(scope="module")
def sessions(new_session_file):
    """Session files: short ones for batches, one long enough for an analysis's windows."""
    return {"a": new_session_file(45, seed=11), "b": new_session_file(45, seed=12), "c": new_session_file(45, seed=13),
            "long": new_session_file(90, seed=14)}


def wait_batch(client, batch_id: str, timeout: float = 60.0) -> dict:
    deadline = time.monotonic() + timeout
    while True:
        r = client.get(f"/api/v1/batches/{batch_id}")
        assert r.status_code == 200, r.text
        batch = r.json()
        if batch["status"] not in ("queued", "running"):
            return batch
        if time.monotonic() > deadline:
            pytest.fail(f"batch {batch_id} still {batch['status']} after {timeout} s: {batch['counts']}")
        time.sleep(0.1)


def wait_analysis(client, analysis_id: str, timeout: float = 60.0) -> dict:
    deadline = time.monotonic() + timeout
    while True:
        r = client.get(f"/api/v1/analyses/{analysis_id}")
        assert r.status_code == 200, r.text
        if r.json()["status"] not in ("queued", "running"):
            return r.json()
        if time.monotonic() > deadline:
            pytest.fail(f"analysis {analysis_id} still {r.json()['status']} after {timeout} s")
        time.sleep(0.1)


def _corrupt(server, session_id: str, data: bytes = b"not a session file") -> bytes:
    """Overwrite a stored session (uploads are checked, so a bad file can only get there like this); the old bytes."""
    from egosim.db.engine import Database
    from egosim.db.models import SessionRecord
    from egosim.jobs.storage import LocalStorage

    db = Database(server.settings.resolved_database_url)
    with db.session() as s:
        key = s.get(SessionRecord, session_id).storage_key
    db.dispose()
    path = LocalStorage(server.settings.artifacts_dir).session_path(key)
    old = path.read_bytes()
    path.write_bytes(data)
    return old


def test_fan_out_corrupt_session_resume_and_summary(server, sessions, upload_file):
    with server.client() as client:
        ids = [upload_file(client, sessions[k]).json()["id"] for k in ("a", "b", "c")]
        original = _corrupt(server, ids[1])
        body = {"session_ids": ids, "embodiments": ["stick", "twin"], "modalities": ["proprioception"]}
        r = client.post("/api/v1/batches", json=body)
        assert r.status_code == 202, r.text
        created = r.json()
        assert created["jobs_total"] == 6 and len({j["id"] for j in created["jobs"]}) == 6
        assert {(j["session_id"], j["embodiment"]) for j in created["jobs"]} == {(s, e) for s in ids for e in ("stick", "twin")}
        batch = wait_batch(client, created["id"])
        assert batch["status"] == "failed" and batch["progress"] == 1.0, batch
        assert batch["counts"]["succeeded"] == 4 and batch["counts"]["failed"] == 2, batch["counts"]
        for job in batch["jobs"]:
            assert job["status"] == ("failed" if job["session_id"] == ids[1] else "succeeded"), job
            assert job["attempts"] == 1
        failed = [j for j in batch["jobs"] if j["status"] == "failed"]
        assert all(j["error"] and "\n" not in j["error"] for j in failed), failed

        summary = client.get(f"/api/v1/batches/{batch['id']}/summary")
        assert summary.status_code == 200, summary.text
        rows = summary.json()["rows"]
        assert len(rows) == 6 and summary.json()["columns"][:4] == ["job_id", "session_id", "session", "embodiment"]
        for row in rows:
            report = client.get(f"/api/v1/jobs/{row['job_id']}").json().get("report")
            if row["status"] == "succeeded":
                assert row["mae_position_mm"] == report["mae_position_mm"] and row["frames"] == 45
                assert row["total_seconds"] == report["timings"]["total"] and row["error"] is None
            else:
                assert row["mae_position_mm"] is None and row["error"]
        as_csv = client.get(f"/api/v1/batches/{batch['id']}/summary", params={"format": "csv"})
        assert as_csv.status_code == 200 and as_csv.headers["content-type"].startswith("text/csv")
        table = list(csv.DictReader(io.StringIO(as_csv.text)))
        assert [r["job_id"] for r in table] == [r["job_id"] for r in rows]
        assert [float(r["mae_position_mm"]) for r in table if r["status"] == "succeeded"] == \
            [r["mae_position_mm"] for r in rows if r["status"] == "succeeded"]

        # resume: the same batch again re-runs the failed jobs only (the session is repaired first)
        _corrupt(server, ids[1], original)
        r = client.post("/api/v1/batches", json={**body, "session_ids": list(reversed(ids))})  # same set, same batch
        assert r.status_code == 202 and r.json()["id"] == batch["id"] and r.json()["resumed"] is True, r.text
        assert r.json()["requeued"] == 2
        again = wait_batch(client, batch["id"])
        assert again["status"] == "succeeded", again["counts"]
        before = {j["id"]: j for j in batch["jobs"]}
        for job in again["jobs"]:
            assert job["id"] in before  # the same jobs, none added
            assert job["attempts"] == (2 if before[job["id"]]["status"] == "failed" else 1), job
        # and once everything succeeded, a retry queues nothing
        r = client.post(f"/api/v1/batches/{batch['id']}/retry")
        assert r.status_code == 202 and r.json()["requeued"] == 0 and r.json()["status"] == "succeeded"
        assert all(j["attempts"] == a["attempts"] for j, a in zip(r.json()["jobs"], again["jobs"], strict=True))

    with server.client("b") as other:  # another lab sees nothing of it
        for path in ("", "/summary"):
            assert other.get(f"/api/v1/batches/{batch['id']}{path}").status_code == 404
        for path in ("/cancel", "/retry"):
            assert other.post(f"/api/v1/batches/{batch['id']}{path}").status_code == 404
        assert batch["id"] not in [b["id"] for b in other.get("/api/v1/batches").json()["data"]]
        r = other.post("/api/v1/batches", json={"session_ids": ids[:1], "embodiments": ["stick"]})
        assert r.status_code == 404 and ids[0] in r.json()["detail"]


def test_cancel_and_retry(sqlite_server, sessions, upload_file, wait_job, tmp_path):
    release = tmp_path / "release"
    with sqlite_server.client() as client:
        sid = upload_file(client, sessions["a"]).json()["id"]
        r = client.post("/api/v1/batches", json={"session_ids": [sid], "embodiments": ["stick", "twin"],
                                                 "options": {"hold_until": str(release)}})
        assert r.status_code == 202, r.text
        batch_id = r.json()["id"]
        deadline = time.monotonic() + 30
        while client.get(f"/api/v1/batches/{batch_id}").json()["counts"]["running"] < 1:  # one held, one queued
            assert time.monotonic() < deadline
            time.sleep(0.05)
        r = client.post(f"/api/v1/batches/{batch_id}/cancel")
        assert r.status_code == 200 and r.json()["status"] == "cancelled" and r.json()["counts"]["cancelled"] == 2, r.text
        assert r.json()["cancelled_at"]
        assert client.post(f"/api/v1/batches/{batch_id}/cancel").status_code == 200  # twice is fine
        # The held run sees the cancel at its next progress step and stops. The server has one worker, so a job
        # sent now runs only once that run has really stopped: after it, nothing of the batch may have moved.
        assert sqlite_server.settings.workers == 1
        probe = client.post("/api/v1/jobs", json={"session_id": sid, "embodiment": "stick", "frames": {"start": 0, "stop": 5}})
        assert wait_job(client, probe.json()["id"])["status"] == "succeeded"
        batch = client.get(f"/api/v1/batches/{batch_id}").json()
        assert batch["status"] == "cancelled" and batch["counts"]["cancelled"] == 2, batch
        release.write_text("go")
        r = client.post(f"/api/v1/batches/{batch_id}/retry")
        assert r.status_code == 202 and r.json()["requeued"] == 2 and r.json().get("cancelled_at") is None, r.text
        batch = wait_batch(client, batch_id)
        assert batch["status"] == "succeeded", batch


def test_batch_validation(sqlite_server, sessions, upload_file):
    with sqlite_server.client() as client:
        sid = upload_file(client, sessions["a"]).json()["id"]
        count = client.get("/api/v1/batches").json()["count"]
        for body, status, words in [
            ({"session_ids": [sid], "embodiments": ["nope"]}, 422, "unknown embodiment"),
            ({"session_ids": [sid], "embodiments": ["stick"], "modalities": ["touch"]}, 422, "has no touch"),
            ({"session_ids": [sid], "embodiments": ["stick"], "options": {"bogus": 1}}, 422, "unknown option"),
            ({"session_ids": ["0" * 32], "embodiments": ["stick"]}, 404, "no session"),
            ({"session_ids": [], "embodiments": ["stick"]}, 422, ""),
        ]:
            r = client.post("/api/v1/batches", json=body)
            assert r.status_code == status and words in str(r.json()["detail"]), (body, r.text)
        assert client.get("/api/v1/batches").json()["count"] == count  # refused batches leave nothing behind


def test_analysis_validation_and_end_to_end(sqlite_server, sessions, upload_file, tmp_path):
    with sqlite_server.client() as client:
        long_id = upload_file(client, sessions["long"]).json()["id"]
        other_id = upload_file(client, sessions["b"]).json()["id"]
        r = client.post("/api/v1/batches", json={"session_ids": [long_id, other_id], "embodiments": ["stick", "twin"]})
        batch = wait_batch(client, r.json()["id"])
        assert batch["status"] == "succeeded", batch
        jobs = {(j["session_id"], j["embodiment"]): j["id"] for j in batch["jobs"]}
        held = client.post("/api/v1/jobs", json={"session_id": long_id, "embodiment": "stick",
                                                  "options": {"hold_until": str(tmp_path / "never")}}).json()["id"]
        for body, status, words in [
            ({"kind": "invariance"}, 422, "either as job_ids"),
            ({"kind": "invariance", "job_ids": [jobs[(long_id, "stick")]], "batch_id": batch["id"]}, 422, "not both"),
            ({"kind": "nope", "batch_id": batch["id"]}, 422, ""),
            ({"kind": "invariance", "job_ids": [jobs[(long_id, "stick")], jobs[(other_id, "stick")]]}, 422, "≥ 2 embodiments"),
            ({"kind": "invariance", "job_ids": [jobs[(long_id, "stick")], "f" * 32]}, 404, "no job"),
            ({"kind": "invariance", "batch_id": batch["id"]}, 422, "add session_id"),
            ({"kind": "invariance", "batch_id": batch["id"], "session_id": "e" * 32}, 422, "has no jobs of session"),
            ({"kind": "invariance", "batch_id": "d" * 32}, 404, "no batch"),
            ({"kind": "invariance", "batch_id": batch["id"], "session_id": long_id, "options": {"k_maxx": 3}}, 422,
             "unknown invariance option"),
            ({"kind": "invariance", "job_ids": [jobs[(long_id, "stick")], jobs[(long_id, "twin")], jobs[(other_id, "twin")]]},
             422, "more than once"),
        ]:
            r = client.post("/api/v1/analyses", json=body)
            assert r.status_code == status and words in str(r.json()["detail"]), (body, r.text)
        r = client.post("/api/v1/analyses", json={"kind": "invariance", "job_ids": [jobs[(long_id, "twin")], held]})
        assert r.status_code == 409 and "succeeded jobs only" in r.json()["detail"], r.text
        assert client.post(f"/api/v1/jobs/{held}/cancel").json()["status"] == "cancelled"
        r = client.post("/api/v1/analyses", json={"kind": "invariance", "job_ids": [jobs[(long_id, "twin")], held]})
        assert r.status_code == 409 and "is cancelled" in r.json()["detail"], r.text

        r = client.post("/api/v1/analyses", json={"kind": "invariance", "batch_id": batch["id"], "session_id": long_id,
                                                  "options": ANALYSIS_OPTIONS})
        assert r.status_code == 202, r.text
        analysis = wait_analysis(client, r.json()["id"])
        assert analysis["status"] == "succeeded", analysis
        assert analysis["embodiments"] == ["stick", "twin"] and analysis["batch_id"] == batch["id"]
        assert sorted(analysis["job_ids"]) == sorted([jobs[(long_id, "stick")], jobs[(long_id, "twin")]])
        result = analysis["result"]
        assert result["spearman"]["stick|twin"] == pytest.approx(1.0)  # the same body twice: identical streams
        assert [i["embodiment"] for i in result["inputs"]] == ["stick", "twin"]
        names = {a["name"]: a for a in client.get(f"/api/v1/analyses/{analysis['id']}/artifacts").json()}
        assert "analysis.json" in names and any(n.endswith(".png") for n in names) and any(n.endswith(".svg") for n in names)
        assert names[next(n for n in names if n.endswith(".png"))]["media_type"] == "image/png"
        r = client.get(f"/api/v1/analyses/{analysis['id']}/artifacts/analysis.json")
        assert r.status_code == 200 and r.json()["spearman"] == result["spearman"]
        assert client.get(f"/api/v1/jobs/{analysis['id']}").json()["kind"] == "analysis"  # a job like any other
        assert client.post(f"/api/v1/analyses/{analysis['id']}/cancel").status_code == 409  # already finished
        # an analysis is no input of another
        r = client.post("/api/v1/analyses", json={"kind": "invariance", "job_ids": [analysis["id"], jobs[(long_id, "twin")]]})
        assert r.status_code == 422 and "is an analysis" in r.json()["detail"]
        assert analysis["id"] in [a["id"] for a in client.get("/api/v1/analyses").json()["data"]]

    with sqlite_server.client("b") as other:
        for path in ("", "/artifacts", "/artifacts/analysis.json"):
            assert other.get(f"/api/v1/analyses/{analysis['id']}{path}").status_code == 404
        assert other.post(f"/api/v1/analyses/{analysis['id']}/cancel").status_code == 404
        r = other.post("/api/v1/analyses", json={"kind": "invariance", "job_ids": analysis["job_ids"]})
        assert r.status_code == 404
        assert other.get("/api/v1/analyses").json()["count"] == 0


def test_summary_columns_are_the_reports_top_level_numbers():
    from egosim.batch import REPORT_COLUMNS, report_numbers
    from egosim.pipeline import top_level

    keys = ("embodiment", "frames", "mae_position_mm", "mae_orientation_deg", "mae_velocity_deg_per_step",
            "position_scale", "retarget_seconds", "frames_per_second", "timings", "other")
    top = top_level(dict.fromkeys(keys, 1.5) | {"embodiment": "x", "timings": {"total": 2.0}})
    assert set(top) - {"embodiment", "timings"} == set(REPORT_COLUMNS) - {"total_seconds"}
    assert report_numbers(top)["total_seconds"] == 2.0 and report_numbers(None)["frames"] is None


def test_unreachable_broker_creates_and_requeues_nothing(tmp_path, serve, twin, sessions, upload_file):
    """As POST /jobs: a 503 means nothing was created, or (a retry) nothing was queued again."""
    from egosim.settings import Settings

    embedded = Settings(data_dir=tmp_path, broker_url=None, database_url=None, heartbeat_s=0.5, stale_after_s=3.0)
    with serve(embedded) as server, server.client() as client:  # a batch whose jobs failed, made with no broker
        sid = upload_file(client, sessions["c"]).json()["id"]
        _corrupt(server, sid)
        batch = wait_batch(client, client.post("/api/v1/batches", json={"session_ids": [sid], "embodiments": ["stick"]}).json()["id"])
        assert batch["status"] == "failed"
    keys = server.keys
    with serve(embedded.model_copy(update={"broker_url": "redis://127.0.0.1:1/0"})) as server:  # nothing on port 1
        server.keys = keys
        with server.client() as client:
            r = client.post("/api/v1/batches", json={"session_ids": [sid], "embodiments": ["stick", "twin"]})
            assert r.status_code == 503 and "no batch was created" in r.json()["detail"], r.text
            assert client.get("/api/v1/batches").json()["count"] == 1
            assert client.get("/api/v1/jobs").json()["count"] == 1
            r = client.post(f"/api/v1/batches/{batch['id']}/retry")
            assert r.status_code == 503 and "nothing was queued again" in r.json()["detail"], r.text
            after = client.get(f"/api/v1/batches/{batch['id']}").json()
            assert after["jobs"] == batch["jobs"] and after["status"] == "failed"


# -- PostgreSQL + Redis + a real `egosim worker` -----------------------------------------------------------
@pytest.fixture(scope="module")
def celery_server(tmp_path_factory, serve, twin, new_postgres_schema, redis_url, egosim_cli):
    import redis
    from egosim.settings import Settings

    for url in new_postgres_schema("egosim_batches_celery"):
        data_dir = tmp_path_factory.mktemp("egosim-celery-data")
        env_settings = {"EGOSIM_DATA_DIR": str(data_dir), "EGOSIM_DATABASE_URL": url, "EGOSIM_BROKER_URL": redis_url,
                        "EGOSIM_QUEUE_PREFIX": f"egosim-batches-{uuid.uuid4().hex[:10]}", "EGOSIM_HEARTBEAT_S": "0.5",
                        "EGOSIM_STALE_AFTER_S": "4"}
        settings = Settings(**{k.removeprefix("EGOSIM_").lower(): v for k, v in env_settings.items()})
        env = {k: v for k, v in os.environ.items() if not k.startswith("EGOSIM_")} | env_settings
        env["PYTHONPATH"] = os.pathsep.join([str(twin), *filter(None, [os.environ.get("PYTHONPATH")])])
        with serve(settings) as server, open(data_dir / "worker.log", "ab") as log:
            worker = subprocess.Popen([*egosim_cli, "worker", "--concurrency", "1"], env=env, stdout=log,
                                      stderr=subprocess.STDOUT, start_new_session=True)
            try:
                server.log = data_dir / "worker.log"
                yield server
            finally:
                os.killpg(worker.pid, 15)
                try:
                    worker.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    os.killpg(worker.pid, 9)
                    worker.wait(timeout=10)
                client = redis.Redis.from_url(redis_url)
                client.delete(settings.queue_prefix, settings.heavy_queue)


@pytest.mark.integration
def test_batch_and_analysis_on_a_celery_worker(celery_server, sessions, upload_file):
    with celery_server.client() as client:
        sid = upload_file(client, sessions["long"]).json()["id"]
        r = client.post("/api/v1/batches", json={"session_ids": [sid], "embodiments": ["stick", "twin"]})
        assert r.status_code == 202, r.text
        batch = wait_batch(client, r.json()["id"], timeout=90)
        assert batch["status"] == "succeeded", (batch, celery_server.log.read_text()[-3000:])
        assert all(j["attempts"] == 1 for j in batch["jobs"])
        rows = client.get(f"/api/v1/batches/{batch['id']}/summary").json()["rows"]
        assert [r["frames"] for r in rows] == [90, 90]
        r = client.post("/api/v1/analyses", json={"kind": "invariance", "batch_id": batch["id"], "options": ANALYSIS_OPTIONS})
        assert r.status_code == 202, r.text
        analysis = wait_analysis(client, r.json()["id"], timeout=60)
        assert analysis["status"] == "succeeded", (analysis, celery_server.log.read_text()[-3000:])
        assert analysis["result"]["spearman"]["stick|twin"] == pytest.approx(1.0)


# -- egosim batch ------------------------------------------------------------------------------------------
def test_cli_batch_with_a_corrupt_file_and_resume(tmp_path, twin, sessions, egosim_cli):
    from egosim.io import read_input, write_output

    folder = tmp_path / "in"
    folder.mkdir()
    (folder / "first.npz").write_bytes(sessions["a"].read_bytes())
    write_output(read_input(sessions["b"]), folder / "second.trc")  # mixed formats
    (folder / "broken.c3d").write_bytes(b"\x00\x01 this is no C3D file")
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(twin), *filter(None, [os.environ.get("PYTHONPATH")])])}
    command = [*egosim_cli, "batch", str(folder), "--embodiments", "stick,twin", "--out", str(out),
               "--modalities", "proprioception"]

    run = subprocess.run(command, env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    line = json.loads(run.stdout.strip().splitlines()[-1])
    assert line == {"jobs": 6, "succeeded": 4, "failed": 2, "summary": str(out / "summary.csv")}
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert [(r["session"], r["embodiment"], r["status"]) for r in rows] == [
        ("broken", "stick", "failed"), ("broken", "twin", "failed"), ("first", "stick", "succeeded"),
        ("first", "twin", "succeeded"), ("second", "stick", "succeeded"), ("second", "twin", "succeeded")]
    assert "broken.c3d" in rows[0]["error"] and "\n" not in rows[0]["error"]
    for r in rows[2:]:
        report = json.loads((out / r["session"] / r["embodiment"] / "report.json").read_text())
        assert float(r["mae_position_mm"]) == pytest.approx(report["mae_position_mm"])
        assert (out / r["session"] / r["embodiment"] / "streams.mcap").is_file()
    assert "broken/stick failed" in run.stderr  # one line per job on a non-terminal stderr

    stamps = {p: p.stat().st_mtime_ns for p in out.glob("*/*/report.json")}
    (out / "first" / "twin" / "report.json").unlink()  # an unfinished job: the re-run does only that one
    again = subprocess.run(command, env=env, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout.strip().splitlines()[-1])["succeeded"] == 4
    for path, stamp in stamps.items():
        if path.parent != out / "first" / "twin":
            assert path.stat().st_mtime_ns == stamp, path  # not run again
    assert (out / "first" / "twin" / "report.json").is_file()

    bad = subprocess.run([*egosim_cli, "batch", str(folder), "--embodiments", "nope", "--out", str(out)],
                         env=env, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "unknown embodiment" in bad.stderr
