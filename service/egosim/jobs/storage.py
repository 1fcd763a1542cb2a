"""Artifact storage: a small interface and the local-filesystem implementation (the default).

Keys are built here from server-made ids and fixed file names, never from anything a client sends. A job writes
into a private workspace and `commit_job` moves the whole folder into place with one rename, so readers see
either no artifacts or all of them, and a retried job (acks_late redelivery) can simply start again.
"""

from __future__ import annotations

import abc
import os
import re
import shutil
import stat
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

_SAFE_ID = re.compile(r"^[0-9a-f]{32}$")
_SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,199}$")

MEDIA_TYPES = {
    ".mcap": "application/x-mcap",
    ".json": "application/json",
    ".npz": "application/octet-stream",
    ".csv": "text/csv",
    ".txt": "text/plain",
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


class Storage(abc.ABC):
    """Where uploaded sessions and job artifacts live."""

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


def make_storage(root: str | os.PathLike[str]) -> LocalStorage:
    return LocalStorage(root)
