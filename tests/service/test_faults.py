"""Faults the job service survives, on real processes (short versions of bench/bench_faults.py's scenarios):

- Redis restarted without persistence while jobs are queued: every job still succeeds, each with its effects once
  (the reconciler sends lost messages again; the claim keeps duplicates harmless), and a submission while Redis is
  down is a 503 that leaves no job;
- a full disk while a job writes its artifacts: the job fails saying so (no server path), nothing half-written
  is served or left, and the worker goes on with the next job;
- PostgreSQL restarted mid-job (a throwaway cluster of its own): the job completes.

A worker SIGKILLed mid-job is run again exactly once: tests/service/test_celery_postgres.py.
Verdicts do not depend on timing: generous deadlines, polling for states.
"""

from __future__ import annotations

import importlib.util
import threading
from datetime import timedelta
from pathlib import Path

import pytest
from egosim.testing.services import unavailable

pytestmark = [pytest.mark.integration, pytest.mark.slow]

_spec = importlib.util.spec_from_file_location("bench_faults", Path(__file__).resolve().parents[2] / "bench" / "bench_faults.py")
faults = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(faults)


@pytest.fixture
def database_url(new_postgres_schema):
    yield from new_postgres_schema("egosim_faults")


@pytest.fixture(params=["sqlite", "postgresql"])
def contexts(request, tmp_path):
    """Four job contexts (engines of their own, as four processes would have) on one database."""
    from egosim.db.migrate import ensure_schema
    from egosim.jobs.context import JobContext
    from egosim.settings import Settings

    url = None if request.param == "sqlite" else request.getfixturevalue("database_url")
    settings = Settings(data_dir=tmp_path, database_url=url, broker_url=None, requeue_after_s=60, stale_after_s=30)
    made = [JobContext.from_settings(settings, worker=f"p{i}") for i in range(4)]
    ensure_schema(made[0].db.engine, auto_migrate=True)
    yield made
    for ctx in made:
        ctx.db.dispose()


def _queued_job(ctx, age_s: float, **fields) -> str:
    from egosim.db.keys import get_or_create_lab
    from egosim.db.models import Job, SessionRecord, new_id, utcnow

    with ctx.db.session() as db:
        lab = get_or_create_lab(db, "faults-lab")
        sid = new_id()
        db.add(SessionRecord(id=sid, lab_id=lab.id, content_sha256="0" * 64, upload_key=sid * 2, format="egosim", frames=60,
                             keypoints=25, fps=30.0, size_bytes=1, storage_key=f"sessions/{sid}.npz"))
        db.flush()
        created = utcnow() - timedelta(seconds=age_s)
        job = Job(lab_id=lab.id, session_id=sid, embodiment="stick", options={}, created_at=created, **fields)
        db.add(job)
        db.flush()
        return job.id


def test_a_lost_message_is_sent_again_by_exactly_one_process(contexts):
    from egosim.db.models import Job, utcnow
    from egosim.jobs.recovery import requeue_lost

    ctx = contexts[0]
    old = _queued_job(ctx, age_s=600)  # enqueued_at NULL: as of created_at (rows from before the column)
    resent = _queued_job(ctx, age_s=600, enqueued_at=utcnow() - timedelta(seconds=120))
    fresh = _queued_job(ctx, age_s=600, enqueued_at=utcnow())  # its message is recent: left alone
    running = _queued_job(ctx, age_s=600, status="running", heartbeat_at=utcnow())
    sent: list[str] = []
    start = threading.Barrier(len(contexts))

    def reconciler(c) -> None:
        start.wait()
        requeue_lost(c, sent.append)

    threads = [threading.Thread(target=reconciler, args=(c,)) for c in contexts]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert sorted(sent) == sorted([old, resent]), "each due job sent once, by one of the four"
    assert requeue_lost(ctx, sent.append) == []  # the lease: not again within requeue_after_s
    with ctx.db.session() as db:
        assert all(db.get(Job, j).enqueued_at > utcnow() - timedelta(seconds=30) for j in (old, resent))
        assert db.get(Job, running).status == "running"
    assert fresh not in sent


def test_a_refused_send_gives_the_lease_back(contexts):
    from egosim.jobs.recovery import requeue_lost

    ctx = contexts[0]
    first, second = _queued_job(ctx, age_s=600), _queued_job(ctx, age_s=601)

    def broker_down(job_id: str) -> None:
        raise ConnectionError("broker unreachable")

    assert requeue_lost(ctx, broker_down) == []
    sent: list[str] = []
    assert requeue_lost(contexts[1], sent.append) == [second, first]  # at once, by any process, oldest first


def _run(scenario, *args, **kwargs) -> dict:
    try:
        return scenario(*args, **kwargs)
    except faults.Unavailable as exc:
        unavailable(str(exc))


def test_redis_restart_loses_no_job(tmp_path, database_url, stick_plugin):
    out = _run(faults.redis_restart, tmp_path, database_url, jobs=3, timeout=75)
    where = {k: out[k] for k in ("final", "effects", "logs")}
    assert out["held_before"]["status"] == "running"
    # The three were waiting in Redis (the one worker busy with the held job) when it restarted empty.
    assert [j["status"] for j in out["queued_before"]] == ["queued"] * 3, out["queued_before"]
    assert out["lost"] == 0, where
    assert out["duplicates"] == 0, where
    assert all(e["attempts"] == 1 for e in out["effects"].values()), where  # each run once, no rerun
    status, body = out["refused"]
    assert status == 503 and "no job was created" in body["detail"], body
    assert out["listed"] == out["jobs"], "the refused submission left a job behind"


def test_disk_full_fails_the_job_clearly_and_publishes_nothing(tmp_path, database_url, stick_plugin):
    out = _run(faults.disk_full, tmp_path, database_url, jobs=1, timeout=75)
    (job,) = out["final"].values()
    assert job["status"] == "failed", (job, out["logs"])
    assert job["error"].startswith("no space left while writing artifacts"), job["error"]
    assert out["storage"] not in job["error"] and "/" not in job["error"], job["error"]  # no server paths
    assert out["duplicates"] == 0, (out["served"], out["effects"])  # nothing served, published or left behind
    assert out["fitting"]["status"] == "succeeded", (out["fitting"], out["logs"])  # the worker goes on


def test_postgres_restart_mid_job_completes(tmp_path, stick_plugin):
    out = _run(faults.postgres_restart, tmp_path, jobs=1, timeout=75)
    assert out["lost"] == 0, (out["final"], out["logs"])
    assert out["duplicates"] == 0, out["effects"]
