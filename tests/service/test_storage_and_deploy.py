"""Local storage never builds paths from client names and publishes a job's files in one rename; the compose
file describes the deployed topology (Docker cannot run here, so its shape is checked)."""

from __future__ import annotations

from pathlib import Path

import pytest
from egosim.jobs.storage import LocalStorage, media_type
from egosim.testing.services import unavailable

ROOT = Path(__file__).resolve().parents[2]


def test_unsafe_names_and_ids_are_refused(tmp_path):
    storage = LocalStorage(tmp_path)
    for bad in ("../x", "..", "a/b", ".hidden", "", "x" * 300):
        with pytest.raises(ValueError):
            storage.artifact_path("0" * 32, bad)
    for bad in ("../../etc", "0" * 31, "Z" * 32):
        with pytest.raises(ValueError):
            storage.job_workspace(bad)
    with pytest.raises(ValueError):
        storage.session_path("../sessions/x.npz/../../../etc/passwd")


def test_commit_is_all_or_nothing_and_repeatable(tmp_path):
    storage = LocalStorage(tmp_path)
    job = "a" * 32
    first = storage.job_workspace(job)
    (first / "report.json").write_text("{}")
    storage.commit_job(job, first)
    second = storage.job_workspace(job)  # a retried attempt publishes over the first one
    (second / "report.json").write_text('{"n": 2}')
    (second / "streams.mcap").write_bytes(b"x")
    storage.commit_job(job, second)
    assert sorted(storage.list_artifacts(job)) == [("report.json", 8), ("streams.mcap", 1)]
    storage.delete_job(job)
    assert storage.list_artifacts(job) == [] and not list((tmp_path / "work").iterdir())
    assert media_type("streams.mcap") == "application/x-mcap" and media_type("report.json") == "application/json"


def test_compose_has_the_topology_with_health_checks():
    try:
        import yaml
    except ImportError:
        unavailable("PyYAML is not installed (schemathesis, in the test extra, brings it): pip install pyyaml")
    compose = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    services = compose["services"]
    assert {"api", "worker", "redis", "postgres"} <= set(services)
    assert all("healthcheck" in services[name] for name in ("api", "worker", "redis", "postgres"))
    assert services["api"]["command"][:2] == ["egosim", "serve"] and services["worker"]["command"][:2] == ["egosim", "worker"]
    env = (ROOT / ".env.example").read_text()
    for setting in ("EGOSIM_MAX_UPLOAD_BYTES", "EGOSIM_STALE_AFTER_S", "POSTGRES_PASSWORD"):
        assert setting in env


def test_links_in_a_job_folder_are_never_listed_nor_served(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "secret.txt").write_text("not yours")
    storage = LocalStorage(tmp_path / "store")
    job = "b" * 32
    work = storage.job_workspace(job)
    (work / "report.json").write_text("{}")
    storage.commit_job(job, work)
    folder = tmp_path / "store" / "jobs" / job
    (folder / "hostname.txt").symlink_to("/etc/hostname")
    (folder / "secret.txt").symlink_to(outside / "secret.txt")
    (folder / "inside.json").symlink_to(folder / "report.json")  # even a link to a sibling is refused
    (folder / "sub").symlink_to(outside, target_is_directory=True)
    assert storage.list_artifacts(job) == [("report.json", 2)]
    for name in ("hostname.txt", "secret.txt", "inside.json", "sub"):
        assert not storage.artifact_path(job, name).exists(), name
        with pytest.raises(OSError):
            storage.open_artifact(job, name)
    with storage.open_artifact(job, "report.json") as fh:
        assert fh.read() == b"{}"
    # a job folder that is itself a link (to a folder outside) lists and serves nothing
    other = "c" * 32
    (tmp_path / "store" / "jobs" / other).symlink_to(outside, target_is_directory=True)
    assert storage.list_artifacts(other) == []
    assert not storage.artifact_path(other, "secret.txt").exists()
    # coding files: the same rule
    coding = tmp_path / "incoming"
    coding.mkdir()
    (coding / "codes.csv").write_text("a,b\n")
    key = storage.put_coding("d" * 32, "e" * 32, coding)
    (tmp_path / "store" / key / "evil.csv").symlink_to(outside / "secret.txt")
    assert [p.name for p in storage.coding_files(key)] == ["codes.csv"]
