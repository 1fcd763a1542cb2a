"""Several machines, simulated on one (issue #20 §3): two `egosim worker` processes and an API that share nothing
but PostgreSQL, Redis and the S3-compatible object store (a real SeaweedFS). Each has an EGOSIM_DATA_DIR of its
own, so its own scratch; a batch is spread across both workers, and then:

* both workers took jobs (each job's `worker` column names a pool process of one of the two worker processes);
* every artifact is downloadable through the API, also after both workers' data directories are deleted;
* the API's data directory never holds a job's artifacts, and each worker's scratch is empty after its jobs.

All three processes run as one user on one machine, so a worker *could* read another's directory; what the test
shows is that nothing needs to: the data directories are disjoint, hold nothing once the jobs are done, and can
be deleted without any download failing.
"""

from __future__ import annotations

import json
import os
import shutil
import time
import uuid
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

SESSIONS = 6


@pytest.fixture
def cluster_schema(new_postgres_schema):
    yield from new_postgres_schema("egosim_cluster")


def _wait_ready(workers, timeout: float = 40.0) -> None:
    """Until every worker's log says it is consuming (Celery's "ready." line), so both get a share of the batch."""
    deadline = time.monotonic() + timeout
    while True:
        logs = [w.log.read_text(errors="replace") if w.log.exists() else "" for w in workers]
        if all(" ready." in log for log in logs):
            return
        for worker, log in zip(workers, logs, strict=True):
            if worker.proc.poll() is not None:
                pytest.fail(f"worker exited with {worker.proc.returncode}: {log[-2000:]}")
        if time.monotonic() > deadline:
            pytest.fail(f"workers not ready after {timeout:g} s: {[log[-500:] for log in logs]}")
        time.sleep(0.2)


def _files(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file() or p.is_symlink())


def test_two_workers_and_an_api_share_only_postgres_redis_and_the_store(
        tmp_path, seaweedfs, cluster_schema, redis_url, serve, egosim_cli, worker_process, stick_plugin,
        new_session_file, upload_file):
    from egosim.db.engine import Database
    from egosim.db.models import Job
    from egosim.settings import Settings

    bucket = seaweedfs.new_bucket()
    shared = {
        "EGOSIM_DATABASE_URL": cluster_schema,
        "EGOSIM_BROKER_URL": redis_url,
        "EGOSIM_QUEUE_PREFIX": f"egosim-cluster-{uuid.uuid4().hex[:10]}",  # queues of its own on the shared Redis
        "EGOSIM_STORAGE_URL": f"s3://{bucket}/egosim",
        "EGOSIM_S3_ENDPOINT_URL": seaweedfs.endpoint,
        "EGOSIM_HEARTBEAT_S": "0.5",
        "EGOSIM_STALE_AFTER_S": "4",
    }
    machines = {name: tmp_path / name for name in ("api", "worker-0", "worker-1")}
    for folder in machines.values():
        folder.mkdir()
    api_data = machines["api"] / "data"
    settings = Settings(**{k.removeprefix("EGOSIM_").lower(): v for k, v in shared.items()}, data_dir=api_data)
    base_env = {k: v for k, v in os.environ.items() if not k.startswith("EGOSIM_")} | shared  # AWS_* included
    sessions = [new_session_file(45, seed=40 + i) for i in range(SESSIONS)]

    workers = []
    try:
        for name in ("worker-0", "worker-1"):
            env = base_env | {"EGOSIM_DATA_DIR": str(machines[name] / "data")}
            workers.append(worker_process(egosim_cli, env, machines[name] / "worker.log"))  # the log beside, not in, it
        with serve(settings) as server, server.client() as client:
            ids = []
            for path in sessions:
                r = upload_file(client, path)
                assert r.status_code in (200, 201), r.text
                ids.append(r.json()["id"])
            _wait_ready(workers)
            r = client.post("/api/v1/batches", json={"session_ids": ids, "embodiments": [stick_plugin],
                                                     "modalities": ["proprioception"]})
            assert r.status_code == 202, r.text
            batch_id = r.json()["id"]
            deadline = time.monotonic() + 45
            while (batch := client.get(f"/api/v1/batches/{batch_id}").json())["status"] in ("queued", "running"):
                if time.monotonic() > deadline:
                    pytest.fail(f"batch still {batch['status']}: {batch['counts']}")
                time.sleep(0.2)
            logs = "\n".join(w.log.read_text(errors="replace")[-1500:] for w in workers)
            assert batch["status"] == "succeeded", (batch["counts"], logs)
            job_ids = [j["id"] for j in batch["jobs"]]
            assert len(job_ids) == SESSIONS

            # both workers took jobs: each job's worker is "<host>:<pid>" of a pool process in one worker's group
            db = Database(settings.resolved_database_url)
            with db.session() as s:
                ran_by = {j: s.get(Job, j).worker for j in job_ids}
            db.dispose()
            groups = {w.proc.pid: i for i, w in enumerate(workers)}
            took: dict[int, list[str]] = {0: [], 1: []}
            for job_id, name in ran_by.items():
                assert name and not name.endswith(":api"), ran_by  # the API ran none itself
                pid = int(name.rsplit(":", 1)[1])
                try:
                    group = os.getpgid(pid)
                except ProcessLookupError:
                    pytest.fail(f"job {job_id} ran in process {pid}, no longer alive (pool child replaced?)")
                assert group in groups, (name, group, groups)
                took[groups[group]].append(job_id)
            assert took[0] and took[1], took

            # scratch emptied after the jobs; the API's data dir never held an artifact
            for name in ("worker-0", "worker-1"):
                left = _files(machines[name] / "data")
                assert left == [], (name, left)
            api_files = _files(api_data)
            assert not [f for f in api_files if any(j in f for j in job_ids) or f.endswith((".mcap", ".npz"))], api_files
            assert not (api_data / "storage").exists()  # no local storage root was ever made

            # the workers go away with their data dirs: every artifact still comes through the API
            for worker in workers:
                worker.stop()
            for name in ("worker-0", "worker-1"):
                shutil.rmtree(machines[name] / "data")
            downloaded = 0
            for job_id in job_ids:
                listed = client.get(f"/api/v1/jobs/{job_id}/artifacts")
                assert listed.status_code == 200, listed.text
                artifacts = {a["name"]: a["size"] for a in listed.json()}
                assert {"streams.mcap", "report.json"} <= set(artifacts), artifacts
                for artifact, size in artifacts.items():
                    r = client.get(f"/api/v1/jobs/{job_id}/artifacts/{artifact}")
                    assert r.status_code == 200, (job_id, artifact, r.status_code)
                    assert len(r.content) == size, (job_id, artifact)
                    downloaded += 1
                report = json.loads(client.get(f"/api/v1/jobs/{job_id}/artifacts/report.json").content)
                assert report["frames"] == 45 and report["embodiment"] == stick_plugin, report
            assert downloaded >= 2 * SESSIONS
            assert _files(api_data) == api_files  # downloads stream from the store: nothing cached locally
    finally:
        for worker in workers:
            worker.stop()
        import redis

        client = redis.Redis.from_url(redis_url)
        client.delete(shared["EGOSIM_QUEUE_PREFIX"], shared["EGOSIM_QUEUE_PREFIX"] + ".heavy")
