"""Artifact storage: a small interface and the local-filesystem implementation (the default).

Keys are built here from server-made ids and fixed file names, never from anything a client sends. A job writes
into a private workspace and `commit_job` moves the whole folder into place with one rename, so readers see
either no artifacts or all of them, and a retried job (acks_late redelivery) can simply start again.

The object-storage implementation (S3-compatible stores) is `egosim.jobs.s3_storage.S3Storage`: the same
interface, with local scratch for uploads and workspaces and a manifest object as the atomic publish.
`open_storage(settings)` picks one from ``EGOSIM_STORAGE_URL`` (CONTRACT §12).
"""

from __future__ import annotations

import abc
import contextlib
import os
import re
import shutil
import stat
import uuid
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

if TYPE_CHECKING:
    from egosim.settings import Settings

_SAFE_ID = re.compile(r"^[0-9a-f]{32}$")
_SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,199}$")

MEDIA_TYPES = {
    ".mcap": "application/x-mcap",
    ".json": "application/json",
    ".npz": "application/octet-stream",
    ".csv": "text/csv",
    ".txt": "text/plain",
    ".mot": "text/plain",  # OpenSim motion (egosim.exports)
    ".trc": "text/plain",
    ".rrd": "application/octet-stream",
    ".png": "image/png",
    ".svg": "image/svg+xml",  # served as an attachment (FileResponse with a file name), never rendered inline
}


def _plain_dir(path: Path) -> bool:
    """A real folder, not a link to one (never followed)."""
    try:
        return stat.S_ISDIR(os.lstat(path).st_mode)
    except OSError:
        return False


def _plain_file(folder: Path, name: str) -> Path | None:
    """`folder/name` when it is a regular file inside a real `folder`: no symlinks (checked with lstat, never
    followed) and nothing resolving outside the folder; None otherwise."""
    path = folder / name
    try:
        if not _plain_dir(folder) or not stat.S_ISREG(os.lstat(path).st_mode):
            return None
        if path.resolve(strict=True).parent != folder.resolve(strict=True):
            return None
    except (OSError, RuntimeError):
        return None
    return path


def media_type(name: str) -> str:
    return MEDIA_TYPES.get(Path(name).suffix.lower(), "application/octet-stream")


def _check_id(value: str) -> str:
    if not _SAFE_ID.match(value):
        raise ValueError(f"not a storage id: {value!r}")
    return value


def _check_name(value: str) -> str:
    if not _SAFE_NAME.match(value) or ".." in value:
        raise ValueError(f"not a safe artifact name: {value!r}")
    return value


#: what `Storage.stored_ids` lists
STORED_KINDS = ("sessions", "codings", "jobs")


class StorageUnavailable(ConnectionError):
    """The store does not answer (or answers "try later"): a transient fault, retried by the job runner."""


class Storage(abc.ABC):
    """Where uploaded sessions and job artifacts live.

    Every method takes keys and ids, never client paths. The methods with a body below are what callers that
    must work on any backend use (`local_session`, `stage_job`, `fetch_artifacts`, `artifact_size`,
    `local_artifact`, `read_artifact`); the local backend answers them from its files, others override them.
    """

    #: what /readyz reports as the storage kind
    kind = "local"

    @property
    @abc.abstractmethod
    def upload_dir(self) -> Path:
        """Local scratch space for incoming uploads (on the same file system as the sessions)."""

    @abc.abstractmethod
    def put_session(self, session_id: str, source: Path) -> str:
        """Move the canonical session file `source` into storage; returns its key."""

    @abc.abstractmethod
    def session_path(self, key: str) -> Path:
        """A local path to read the stored session from."""

    @abc.abstractmethod
    def delete_session(self, key: str) -> None: ...

    @abc.abstractmethod
    def put_coding(self, session_id: str, set_id: str, folder: Path) -> str:
        """Move a folder of uploaded coding files (safe names only) into storage; returns its key."""

    @abc.abstractmethod
    def coding_files(self, key: str) -> list[Path]:
        """Local paths of a stored coding's files."""

    @abc.abstractmethod
    def delete_coding(self, key: str) -> None: ...

    @abc.abstractmethod
    def delete_codings(self, session_id: str) -> None:
        """Remove every stored coding of a session (the session is being deleted)."""

    @abc.abstractmethod
    def job_workspace(self, job_id: str) -> Path:
        """A fresh empty folder private to one attempt of a job."""

    @abc.abstractmethod
    def commit_job(self, job_id: str, workspace: Path) -> None:
        """Publish a finished workspace as the job's artifacts, atomically."""

    @abc.abstractmethod
    def discard(self, workspace: Path) -> None: ...

    @abc.abstractmethod
    def discard_workspaces(self, job_id: str) -> None:
        """Remove workspaces left by earlier attempts of a job."""

    @abc.abstractmethod
    def list_artifacts(self, job_id: str) -> list[tuple[str, int]]:
        """(name, size) of every committed artifact of a job."""

    @abc.abstractmethod
    def artifact_path(self, job_id: str, name: str) -> Path:
        """A local path of a committed artifact (served with its Content-Length)."""

    @abc.abstractmethod
    def open_artifact(self, job_id: str, name: str) -> BinaryIO: ...

    @abc.abstractmethod
    def delete_job(self, job_id: str) -> None: ...

    @abc.abstractmethod
    def check(self) -> None:
        """Raise OSError if the storage cannot be written (readiness)."""

    @abc.abstractmethod
    def stored_ids(self, kind: str) -> dict[str, datetime]:
        """What is stored, for housekeeping (`egosim.jobs.housekeeping`): for kind "sessions", "codings" (by
        session id) or "jobs", each id with anything stored and when it was last written (naive UTC)."""

    # -- backend-neutral access (what the API and the job runner use) ---------------------------------------
    # A session uploaded as videos keeps its source files (videos, calibration) until its pose job has made the 3D
    # file (egosim.jobs.pose). They are stored as a file set of the session under the session's own id, through the
    # codings' machinery: published whole, deleted with the session (delete_codings), orphans swept with it
    # (housekeeping's "codings"); annotation sets have ids of their own, so nothing lists them as a coding.
    def put_inputs(self, session_id: str, folder: Path) -> str:
        """Move a folder of a session's source files (safe names only) into storage; returns its key."""
        return self.put_coding(session_id, session_id, folder)

    @contextlib.contextmanager
    def local_inputs(self, key: str) -> Iterator[list[Path]]:
        """Local paths of a session's stored source files for the duration of the block (the stored files here;
        copies in local scratch, removed afterwards, for object storage)."""
        paths = self.coding_files(key)
        try:
            yield paths
        finally:
            if self.kind != "local":
                for folder in {p.parent for p in paths}:
                    shutil.rmtree(folder, ignore_errors=True)

    def delete_inputs(self, key: str) -> None:
        self.delete_coding(key)

    @contextlib.contextmanager
    def local_session(self, key: str) -> Iterator[Path]:
        """A local file of the stored session for the duration of the block (the stored file itself here; a
        copy in local scratch, removed afterwards, for object storage)."""
        yield self.session_path(key)

    def stage_job(self, job_id: str, workspace: Path) -> None:
        """Make a finished workspace ready to publish (object storage uploads it here, outside the database
        transaction); nothing to do for local files. Publishing stays `commit_job`'s, and staged data stays
        invisible until then."""
        return None

    def fetch_artifacts(self, job_id: str, names: list[str], scratch: Path) -> Path:
        """A local folder holding the committed artifacts `names` of job `job_id`: the job's own folder when the
        storage keeps them together on this machine, else links to (or copies of) each under `scratch/<job_id>/`."""
        paths = [self.artifact_path(job_id, name) for name in names]
        parents = {p.parent for p in paths}
        if paths and all(p.is_file() for p in paths) and len(parents) == 1:
            return parents.pop()
        folder = scratch / job_id
        folder.mkdir(parents=True, exist_ok=True)
        for name, path in zip(names, paths, strict=True):
            if path.is_file():
                os.symlink(path, folder / name)
        return folder

    def local_artifact(self, job_id: str, name: str) -> Path | None:
        """A local regular file of the committed artifact to serve as it is, or None (missing, or a backend
        without local files: then `artifact_size` and `read_artifact` serve it)."""
        path = self.artifact_path(job_id, name)
        return path if path.is_file() else None

    def presigned_url(self, job_id: str, name: str, expires_s: int) -> str | None:
        """A short-lived URL that downloads the artifact straight from the store, or None when the backend has
        no such thing (local files: they are served by the API only)."""
        return None

    def artifact_size(self, job_id: str, name: str) -> int | None:
        """The committed artifact's size in bytes, or None when it is missing."""
        path = self.local_artifact(job_id, name)
        return os.lstat(path).st_size if path is not None else None

    def read_artifact(self, job_id: str, name: str, start: int = 0, end: int | None = None,
                      chunk: int = 1 << 20) -> Iterator[bytes]:
        """Bytes `start`..`end` (inclusive; None = to the end) of a committed artifact, in chunks."""
        with self.open_artifact(job_id, name) as fh:
            fh.seek(start)
            left = None if end is None else end - start + 1
            while left is None or left > 0:
                data = fh.read(chunk if left is None else min(chunk, left))
                if not data:
                    return
                if left is not None:
                    left -= len(data)
                yield data


class LocalStorage(Storage):
    """Files under one root folder: ``sessions/<id>.npz``, ``codings/<session-id>/<set-id>/<name>``,
    ``jobs/<id>/<name>``, ``work/<id>.<attempt-uuid>/``."""

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root).resolve()
        for sub in ("sessions", "codings", "jobs", "work", "uploads"):
            (self.root / sub).mkdir(parents=True, exist_ok=True)

    @property
    def upload_dir(self) -> Path:
        return self.root / "uploads"

    def put_session(self, session_id: str, source: Path) -> str:
        key = f"sessions/{_check_id(session_id)}.npz"
        os.replace(source, self.root / key)
        return key

    def session_path(self, key: str) -> Path:
        path = (self.root / key).resolve()
        if path.parent != self.root / "sessions":
            raise ValueError(f"not a session key: {key!r}")
        return path

    def delete_session(self, key: str) -> None:
        self.session_path(key).unlink(missing_ok=True)

    def put_coding(self, session_id: str, set_id: str, folder: Path) -> str:
        for path in folder.iterdir():
            _check_name(path.name)
        key = f"codings/{_check_id(session_id)}/{_check_id(set_id)}"
        (self.root / key).parent.mkdir(exist_ok=True)
        os.replace(folder, self.root / key)  # one rename: all files or none
        return key

    def _coding_dir(self, key: str) -> Path:
        parts = key.split("/")
        if len(parts) != 3 or parts[0] != "codings":
            raise ValueError(f"not a coding key: {key!r}")
        return self.root / "codings" / _check_id(parts[1]) / _check_id(parts[2])

    def coding_files(self, key: str) -> list[Path]:
        folder = self._coding_dir(key)
        if not _plain_dir(folder):
            return []
        found = (_plain_file(folder, p.name) for p in folder.iterdir() if _SAFE_NAME.match(p.name))
        return sorted(p for p in found if p is not None)

    def delete_coding(self, key: str) -> None:
        shutil.rmtree(self._coding_dir(key), ignore_errors=True)

    def delete_codings(self, session_id: str) -> None:
        shutil.rmtree(self.root / "codings" / _check_id(session_id), ignore_errors=True)

    def _job_dir(self, job_id: str) -> Path:
        return self.root / "jobs" / _check_id(job_id)

    def job_workspace(self, job_id: str) -> Path:
        path = self.root / "work" / f"{_check_id(job_id)}.{uuid.uuid4().hex}"
        path.mkdir(parents=True)
        return path

    def commit_job(self, job_id: str, workspace: Path) -> None:
        final = self._job_dir(job_id)
        if final.exists():
            # Left by an earlier attempt that renamed but died before recording success: this attempt wins.
            stale = self.root / "work" / f"{job_id}.old.{uuid.uuid4().hex}"
            os.replace(final, stale)
            shutil.rmtree(stale, ignore_errors=True)
        os.replace(workspace, final)

    def discard(self, workspace: Path) -> None:
        shutil.rmtree(workspace, ignore_errors=True)

    def discard_workspaces(self, job_id: str) -> None:
        for path in (self.root / "work").glob(f"{_check_id(job_id)}.*"):
            shutil.rmtree(path, ignore_errors=True)

    def _artifacts(self, job_id: str) -> Iterator[Path]:
        """The job folder's regular files; symlinks (to files or folders) and odd names are never listed."""
        folder = self._job_dir(job_id)
        if _plain_dir(self.root / "jobs") and _plain_dir(folder):
            found = (_plain_file(folder, p.name) for p in folder.iterdir() if _SAFE_NAME.match(p.name))
            yield from sorted(p for p in found if p is not None)

    def list_artifacts(self, job_id: str) -> list[tuple[str, int]]:
        return [(p.name, os.lstat(p).st_size) for p in self._artifacts(job_id)]

    def artifact_path(self, job_id: str, name: str) -> Path:
        """The artifact's path when it is a regular file in the job's folder; for a symlink or anything resolving
        outside, a path that does not exist (so it is answered as missing, never served)."""
        folder = self._job_dir(job_id)
        name = _check_name(name)
        path = _plain_file(folder, name) if _plain_dir(self.root / "jobs") else None
        return path if path is not None else self.root / "work" / f".refused-{uuid.uuid4().hex}" / name

    def open_artifact(self, job_id: str, name: str) -> BinaryIO:
        """Open a committed artifact without following a symlink (O_NOFOLLOW on the file itself)."""
        path = self.artifact_path(job_id, name)
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise FileNotFoundError(f"artifact {name!r} is not a regular file")
        return os.fdopen(fd, "rb")

    def delete_job(self, job_id: str) -> None:
        folder = self._job_dir(job_id)
        if folder.exists():
            trash = self.root / "work" / f"{job_id}.deleted.{uuid.uuid4().hex}"
            os.replace(folder, trash)
            shutil.rmtree(trash, ignore_errors=True)
        self.discard_workspaces(job_id)

    def check(self) -> None:
        probe = self.root / "work" / f".probe-{uuid.uuid4().hex}"
        probe.write_bytes(b"ok")
        probe.unlink()

    def stored_ids(self, kind: str) -> dict[str, datetime]:
        if kind not in STORED_KINDS:
            raise ValueError(f"unknown kind {kind!r}")
        found: dict[str, datetime] = {}
        for entry in (self.root / kind).iterdir():
            item = entry.name.removesuffix(".npz") if kind == "sessions" else entry.name
            if not _SAFE_ID.fullmatch(item) or entry.is_symlink():
                continue
            newest = max([entry.lstat().st_mtime, *(p.lstat().st_mtime for p in entry.rglob("*"))] if entry.is_dir()
                         else [entry.lstat().st_mtime])
            found[item] = datetime.fromtimestamp(newest, UTC).replace(tzinfo=None)
        return found


def make_storage(root: str | os.PathLike[str]) -> LocalStorage:
    return LocalStorage(root)


def open_storage(settings: Settings) -> Storage:
    """The storage ``EGOSIM_STORAGE_URL`` names: ``file:///PATH`` (default ``EGOSIM_DATA_DIR/storage``) or
    ``s3://BUCKET[/PREFIX]`` (endpoint ``EGOSIM_S3_ENDPOINT_URL``, credentials from the ``AWS_*`` variables).
    Nothing is contacted here: a store that is down shows on /readyz and in jobs, not as a failed start."""
    url = settings.resolved_storage_url
    if url.startswith("s3://"):
        from egosim.jobs.s3_storage import S3Storage

        return S3Storage.from_url(url, endpoint_url=settings.s3_endpoint_url, scratch=settings.data_dir / "scratch")
    return LocalStorage(settings.storage_path)
