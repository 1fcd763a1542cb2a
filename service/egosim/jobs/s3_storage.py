"""Object storage: the `Storage` interface on any S3-compatible store (AWS S3, SeaweedFS, MinIO, Ceph RGW, ...).

Why boto3: the reference S3 client, maintained by AWS, talks to every S3-compatible store; its transfer manager
(s3transfer) streams files in and out in bounded parts (multipart upload above `MULTIPART_BYTES`, ranged
parallel downloads) and its "standard" retry mode retries throttling, 5xx and connection faults with backoff.

Layout under ``s3://BUCKET/PREFIX/`` (keys are built here from server-made ids and fixed names only)::

    sessions/<session-id>.npz
    codings/<session-id>/<set-id>/<name>
    codings/<session-id>/<set-id>.json   # {"state": "writing"} first, {"state": "published", "files"} last
    jobs/<job-id>/a/<attempt>/<name>     # the files of one attempt (staged: invisible by themselves)
    jobs/<job-id>/manifest.json          # {"attempt", "files": {name: size}}: written last, the publish

Publishing is atomic because a single PUT of an object is: an attempt uploads its files under its own prefix,
then writes the manifest, and readers go through the manifest only (listing = the manifest, a download = the
manifest's attempt prefix). A reader therefore sees all of a job's artifacts or none; a worker killed
mid-upload leaves only unreferenced staged objects, removed by the next attempt (`discard_workspaces`).

Nothing needs a shared file system: uploads are spooled to local scratch (``<data_dir>/scratch``) and uploaded;
a worker downloads the session to its scratch, writes artifacts to a scratch workspace and uploads them.
Faults of the store (unreachable, timeouts, 5xx after retries) raise `StorageUnavailable`, a ConnectionError:
the job runner treats it as transient (the job is queued again; after its attempts it fails naming the store).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import stat
import threading
import uuid
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, BinaryIO
from urllib.parse import urlparse

from egosim.jobs.storage import (
    _SAFE_ID,
    _SAFE_NAME,
    STORED_KINDS,
    Storage,
    StorageUnavailable,
    _check_id,
    _check_name,
)

#: files above this go up as multipart uploads, in parts of this size (at most MAX_CONCURRENCY parts in memory)
MULTIPART_BYTES = 8 * 1024 * 1024
MAX_CONCURRENCY = 4
_MANIFEST = "manifest.json"
#: error codes that mean "the store is struggling", worth retrying later
_TRANSIENT_CODES = frozenset({"SlowDown", "ServiceUnavailable", "InternalError", "RequestTimeout", "Throttling",
                              "ThrottlingException", "RequestTimeTooSkewed", "500", "502", "503", "504"})
_MISSING_CODES = frozenset({"NoSuchKey", "404", "NotFound"})


class S3Storage(Storage):
    """Sessions, codings and artifacts as objects in one bucket (under an optional prefix)."""

    kind = "s3"

    def __init__(self, bucket: str, prefix: str = "", *, endpoint_url: str | None = None,
                 scratch: str | os.PathLike[str] = "./egosim-data/scratch", client: Any = None) -> None:
        import boto3
        from boto3.s3.transfer import TransferConfig
        from botocore.config import Config

        if not bucket:
            raise ValueError("an s3:// storage URL needs a bucket: s3://BUCKET[/PREFIX]")
        self.bucket = bucket
        self.prefix = prefix.strip("/") + "/" if prefix.strip("/") else ""
        self.endpoint_url = endpoint_url
        self.scratch = Path(scratch).resolve()
        for sub in ("uploads", "work", "fetch"):
            (self.scratch / sub).mkdir(parents=True, exist_ok=True)
        session = boto3.session.Session()
        region = os.environ.get("AWS_REGION") or os.environ.get("AWS_DEFAULT_REGION") or session.region_name or "us-east-1"
        extra: dict[str, Any] = {}
        if endpoint_url and session.get_credentials() is None:
            # A non-AWS store without credentials configured (SeaweedFS's default): unsigned requests.
            from botocore import UNSIGNED

            extra["signature_version"] = UNSIGNED
        else:  # SigV4 everywhere: botocore would presign with SigV2, which AWS retired and stores reject
            extra["signature_version"] = "s3v4"
        common = dict(
            s3={"addressing_style": "path"} if endpoint_url else {},
            # Stores other than AWS may not know the newer default checksums: only when an operation needs them.
            request_checksum_calculation="when_required", response_checksum_validation="when_required", **extra,
        )
        config = Config(retries={"mode": "standard", "max_attempts": 4}, connect_timeout=3, read_timeout=60,
                        max_pool_connections=32, **common)
        quick = Config(retries={"mode": "standard", "max_attempts": 1}, connect_timeout=2, read_timeout=2, **common)
        self.client = client or session.client("s3", endpoint_url=endpoint_url, region_name=region, config=config)
        self._quick = session.client("s3", endpoint_url=endpoint_url, region_name=region, config=quick)
        self.transfer = TransferConfig(multipart_threshold=MULTIPART_BYTES, multipart_chunksize=MULTIPART_BYTES,
                                       max_concurrency=MAX_CONCURRENCY, use_threads=True)
        self._lock = threading.Lock()
        self._bucket_ready = False
        self._staged: dict[str, dict[str, Any]] = {}  # workspace -> its manifest, staged but not yet published

    @classmethod
    def from_url(cls, url: str, *, endpoint_url: str | None = None, scratch: str | os.PathLike[str]) -> S3Storage:
        parsed = urlparse(url)
        if parsed.scheme != "s3":
            raise ValueError(f"not an s3:// URL: {url!r}")
        return cls(parsed.netloc, parsed.path, endpoint_url=endpoint_url, scratch=scratch)

    def __repr__(self) -> str:
        return f"S3Storage(s3://{self.bucket}/{self.prefix}, endpoint={self.endpoint_url or 'AWS'})"

    # -- plumbing ---------------------------------------------------------------------------------------------
    def _key(self, *parts: str) -> str:
        return self.prefix + "/".join(parts)

    @contextlib.contextmanager
    def _errors(self, what: str) -> Iterator[None]:
        """botocore's exceptions as the ones the service understands: FileNotFoundError for a missing object,
        StorageUnavailable (transient) for an unreachable or struggling store, OSError for the rest."""
        from boto3.exceptions import S3TransferFailedError, S3UploadFailedError
        from botocore.exceptions import BotoCoreError, ClientError, HTTPClientError, NoCredentialsError
        from botocore.exceptions import ConnectionError as BotoConnectionError

        where = f"s3://{self.bucket}/{self.prefix} at {self.endpoint_url or 'AWS'}"
        try:
            yield
        except ClientError as exc:
            code = str(exc.response.get("Error", {}).get("Code", ""))
            status = int(exc.response.get("ResponseMetadata", {}).get("HTTPStatusCode") or 0)
            if code in _MISSING_CODES:
                raise FileNotFoundError(f"{what}: no such object in {where}") from exc
            if code in _TRANSIENT_CODES or status >= 500:
                raise StorageUnavailable(f"object store {where} failed while {what}: {code or status}") from exc
            raise OSError(f"object store {where} refused {what}: {code} {exc}") from exc
        except (BotoConnectionError, HTTPClientError, S3UploadFailedError, S3TransferFailedError) as exc:  # network
            raise StorageUnavailable(f"object store {where} unreachable while {what}: {exc}") from exc
        except NoCredentialsError as exc:
            raise OSError(f"no credentials for {where}: set AWS_ACCESS_KEY_ID / AWS_SECRET_ACCESS_KEY") from exc
        except BotoCoreError as exc:
            raise OSError(f"object store {where} failed while {what}: {exc}") from exc

    def _ensure_bucket(self) -> None:
        """Create the bucket on first use when it does not exist (a fresh SeaweedFS or MinIO)."""
        if self._bucket_ready:
            return
        from botocore.exceptions import ClientError

        with self._errors("checking the bucket"):
            try:
                self.client.head_bucket(Bucket=self.bucket)
            except ClientError as exc:
                if str(exc.response.get("Error", {}).get("Code")) not in ("404", "NoSuchBucket", "NotFound"):
                    raise
                with contextlib.suppress(self.client.exceptions.BucketAlreadyOwnedByYou):
                    self.client.create_bucket(Bucket=self.bucket)
        self._bucket_ready = True

    def _upload(self, path: Path, key: str, what: str) -> None:
        self._ensure_bucket()
        with self._errors(what):
            self.client.upload_file(str(path), self.bucket, key, Config=self.transfer)

    def _download(self, key: str, path: Path, what: str) -> Path:
        path.parent.mkdir(parents=True, exist_ok=True)
        with self._errors(what):
            self.client.download_file(self.bucket, key, str(path), Config=self.transfer)
        return path

    def _keys(self, prefix: str) -> Iterator[str]:
        with self._errors(f"listing {prefix}"):
            for page in self.client.get_paginator("list_objects_v2").paginate(Bucket=self.bucket, Prefix=prefix):
                for item in page.get("Contents", []):
                    yield item["Key"]

    def _delete_keys(self, keys: list[str]) -> None:
        for i in range(0, len(keys), 1000):
            batch = keys[i:i + 1000]
            with self._errors("deleting objects"):
                answer = self.client.delete_objects(Bucket=self.bucket, Delete={"Objects": [{"Key": k} for k in batch],
                                                                                "Quiet": True})
            if answer.get("Errors"):
                raise OSError(f"could not delete {len(answer['Errors'])} object(s): {answer['Errors'][0]}")

    def _delete_prefix(self, prefix: str) -> None:
        self._delete_keys(list(self._keys(prefix)))

    # -- sessions ---------------------------------------------------------------------------------------------
    @property
    def upload_dir(self) -> Path:
        return self.scratch / "uploads"

    def put_session(self, session_id: str, source: Path) -> str:
        key = f"sessions/{_check_id(session_id)}.npz"
        self._upload(source, self._key(key), "storing a session")
        source.unlink(missing_ok=True)
        return key

    def _session_key(self, key: str) -> str:
        parts = key.split("/")
        if len(parts) != 2 or parts[0] != "sessions" or not parts[1].endswith(".npz"):
            raise ValueError(f"not a session key: {key!r}")
        _check_id(parts[1].removesuffix(".npz"))
        return self._key(key)

    def session_path(self, key: str) -> Path:
        raise NotImplementedError("object storage has no local session paths; use local_session(key)")

    @contextlib.contextmanager
    def local_session(self, key: str) -> Iterator[Path]:
        folder = self.scratch / "fetch" / uuid.uuid4().hex
        try:
            yield self._download(self._session_key(key), folder / "session.npz", "fetching a session")
        finally:
            shutil.rmtree(folder, ignore_errors=True)

    def delete_session(self, key: str) -> None:
        with self._errors("deleting a session"):
            self.client.delete_object(Bucket=self.bucket, Key=self._session_key(key))

    # -- codings ----------------------------------------------------------------------------------------------
    def put_coding(self, session_id: str, set_id: str, folder: Path) -> str:
        """The set's files, published as one: its manifest (``codings/<session>/<set>.json``) says "writing" before
        the first file goes up and lists the files once the last one is up (one PUT), and readers go through it,
        so a set is seen whole or not at all, also when the upload dies half-way."""
        files = sorted(folder.iterdir())
        for path in files:
            _check_name(path.name)
        key = f"codings/{_check_id(session_id)}/{_check_id(set_id)}"
        self._put_json(self._key(f"{key}.json"), {"state": "writing"}, "storing a coding")
        try:
            sizes = {}
            for path in files:
                self._upload(path, self._key(key, path.name), "storing a coding")
                sizes[path.name] = path.stat().st_size
            self._put_json(self._key(f"{key}.json"), {"state": "published", "files": sizes}, "storing a coding")
        except BaseException:
            # All files or none (a "writing" manifest left behind lists none). A store that fails the clean-up too
            # must not hide why the upload failed: its errors go through `_errors` (OSError) and are dropped.
            with contextlib.suppress(OSError), self._errors("removing a half-stored coding"):
                self._delete_prefix(self._key(key) + "/")
                self.client.delete_object(Bucket=self.bucket, Key=self._key(f"{key}.json"))
            raise
        return key

    def _put_json(self, key: str, value: dict[str, Any], what: str) -> None:
        self._ensure_bucket()
        with self._errors(what):
            self.client.put_object(Bucket=self.bucket, Key=key, Body=json.dumps(value, sort_keys=True).encode(),
                                   ContentType="application/json")  # fmt: skip

    def _coding_manifest(self, prefix: str) -> dict[str, Any] | None:
        from botocore.exceptions import ClientError

        with self._errors("reading a coding's manifest"):
            try:
                body = self.client.get_object(Bucket=self.bucket, Key=prefix.rstrip("/") + ".json")["Body"]
            except ClientError as exc:
                if str(exc.response.get("Error", {}).get("Code")) in _MISSING_CODES:
                    return None
                raise
            with body:
                manifest = json.loads(body.read())
        return manifest if isinstance(manifest, dict) else {"state": "damaged"}

    def _coding_prefix(self, key: str) -> str:
        parts = key.split("/")
        if len(parts) != 3 or parts[0] != "codings":
            raise ValueError(f"not a coding key: {key!r}")
        return self._key("codings", _check_id(parts[1]), _check_id(parts[2])) + "/"

    def coding_files(self, key: str) -> list[Path]:
        """Local copies (in scratch) of a stored coding's files: the ones its manifest lists once published (none
        while it is written or after a failed upload); sets stored before manifests existed, as listed."""
        prefix = self._coding_prefix(key)
        folder = self.scratch / "fetch" / uuid.uuid4().hex
        manifest = self._coding_manifest(prefix)
        if manifest is None:  # stored file by file by an older version
            names = [k[len(prefix):] for k in self._keys(prefix)]
        elif manifest.get("state") == "published" and isinstance(manifest.get("files"), dict):
            names = [str(n) for n in manifest["files"]]
        else:
            names = []
        return sorted(self._download(prefix + n, folder / n, "fetching a coding") for n in names if _SAFE_NAME.fullmatch(n))

    def delete_coding(self, key: str) -> None:
        prefix = self._coding_prefix(key)
        with self._errors("deleting a coding"):  # the manifest first: the set vanishes at once
            self.client.delete_object(Bucket=self.bucket, Key=prefix.rstrip("/") + ".json")
        self._delete_prefix(prefix)

    def delete_codings(self, session_id: str) -> None:
        self._delete_prefix(self._key("codings", _check_id(session_id)) + "/")

    # -- jobs -------------------------------------------------------------------------------------------------
    def job_workspace(self, job_id: str) -> Path:
        path = self.scratch / "work" / f"{_check_id(job_id)}.{uuid.uuid4().hex}"
        path.mkdir(parents=True)
        return path

    @staticmethod
    def _attempt(job_id: str, workspace: Path) -> str:
        job, _, attempt = workspace.name.partition(".")
        if job != job_id or not attempt:
            raise ValueError(f"{workspace.name!r} is not a workspace of job {job_id}")
        return _check_id(attempt)

    def _manifest(self, job_id: str) -> dict[str, Any] | None:
        from botocore.exceptions import ClientError

        with self._errors("reading a job's manifest"):
            try:
                body = self.client.get_object(Bucket=self.bucket, Key=self._key("jobs", _check_id(job_id), _MANIFEST))["Body"]
            except ClientError as exc:
                if str(exc.response.get("Error", {}).get("Code")) in _MISSING_CODES:
                    return None
                raise
            with body:
                manifest = json.loads(body.read())
        if not isinstance(manifest, dict) or not isinstance(manifest.get("files"), dict):
            return None
        return manifest

    def stage_job(self, job_id: str, workspace: Path) -> None:
        """Upload the workspace's files under this attempt's own prefix (invisible until `commit_job`)."""
        attempt = self._attempt(job_id, workspace)
        files: dict[str, int] = {}
        for path in sorted(workspace.iterdir()):
            info = os.lstat(path)
            # as describe_files: regular files only (links are never served), dotfiles are temporary
            if not stat.S_ISREG(info.st_mode) or path.name.startswith(".") or not _SAFE_NAME.fullmatch(path.name):
                continue
            self._upload(path, self._key("jobs", job_id, "a", attempt, path.name), "publishing artifacts")
            files[path.name] = info.st_size
        with self._lock:
            self._staged[str(workspace)] = {"attempt": attempt, "files": files}

    def commit_job(self, job_id: str, workspace: Path) -> None:
        with self._lock:
            manifest = self._staged.get(str(workspace))
        if manifest is None:
            self.stage_job(job_id, workspace)
            with self._lock:
                manifest = self._staged[str(workspace)]
        with self._errors("publishing artifacts"):  # the publish: one PUT, all files or none
            self.client.put_object(Bucket=self.bucket, Key=self._key("jobs", job_id, _MANIFEST),
                                   Body=json.dumps(manifest, sort_keys=True).encode(), ContentType="application/json")
        with self._lock:
            self._staged.pop(str(workspace), None)
        shutil.rmtree(workspace, ignore_errors=True)
        with contextlib.suppress(OSError):  # earlier attempts' objects; a later discard_workspaces also removes them
            self._drop_attempts(job_id, keep=manifest["attempt"])

    def _drop_attempts(self, job_id: str, keep: str | None) -> None:
        prefix = self._key("jobs", job_id, "a") + "/"
        self._delete_keys([k for k in self._keys(prefix) if keep is None or not k.startswith(f"{prefix}{keep}/")])

    def discard(self, workspace: Path) -> None:
        with self._lock:
            staged = self._staged.pop(str(workspace), None)
        shutil.rmtree(workspace, ignore_errors=True)
        if staged is not None:  # staged, never published (the attempt failed or lost its claim)
            job_id = workspace.name.partition(".")[0]
            with contextlib.suppress(OSError):
                self._delete_prefix(self._key("jobs", job_id, "a", staged["attempt"]) + "/")

    def discard_workspaces(self, job_id: str) -> None:
        for path in (self.scratch / "work").glob(f"{_check_id(job_id)}.*"):
            shutil.rmtree(path, ignore_errors=True)
        manifest = self._manifest(job_id)
        self._drop_attempts(job_id, keep=manifest["attempt"] if manifest else None)

    def list_artifacts(self, job_id: str) -> list[tuple[str, int]]:
        manifest = self._manifest(job_id)
        return sorted((str(n), int(s)) for n, s in manifest["files"].items()) if manifest else []

    def _artifact(self, job_id: str, name: str) -> tuple[str, int] | None:
        """(object key, size) of a published artifact, or None."""
        name = _check_name(name)
        manifest = self._manifest(job_id)
        if not manifest or name not in manifest["files"]:
            return None
        return self._key("jobs", job_id, "a", _check_id(str(manifest["attempt"])), name), int(manifest["files"][name])

    def artifact_path(self, job_id: str, name: str) -> Path:
        raise NotImplementedError("object storage has no local artifact paths; use read_artifact or fetch_artifacts")

    def local_artifact(self, job_id: str, name: str) -> Path | None:
        return None

    def presigned_url(self, job_id: str, name: str, expires_s: int) -> str | None:
        found = self._artifact(job_id, name)
        if found is None:
            raise FileNotFoundError(f"job {job_id} has no artifact {name!r}")
        with self._errors("signing a download link"):  # signed locally: no request to the store
            return self.client.generate_presigned_url(
                "get_object", ExpiresIn=int(expires_s),
                Params={"Bucket": self.bucket, "Key": found[0],
                        "ResponseContentDisposition": f'attachment; filename="{_check_name(name)}"'})

    def artifact_size(self, job_id: str, name: str) -> int | None:
        found = self._artifact(job_id, name)
        return found[1] if found else None

    def open_artifact(self, job_id: str, name: str) -> BinaryIO:
        found = self._artifact(job_id, name)
        if found is None:
            raise FileNotFoundError(f"job {job_id} has no artifact {name!r}")
        with self._errors("reading an artifact"):
            return self.client.get_object(Bucket=self.bucket, Key=found[0])["Body"]

    def read_artifact(self, job_id: str, name: str, start: int = 0, end: int | None = None,
                      chunk: int = 1 << 20) -> Iterator[bytes]:
        found = self._artifact(job_id, name)
        if found is None:
            raise FileNotFoundError(f"job {job_id} has no artifact {name!r}")
        key, size = found
        if size == 0 or start >= size:
            return
        end = size - 1 if end is None else min(end, size - 1)
        with self._errors("reading an artifact"):
            body = self.client.get_object(Bucket=self.bucket, Key=key, Range=f"bytes={start}-{end}")["Body"]
        with body:
            with self._errors("reading an artifact"):
                yield from body.iter_chunks(chunk)

    def fetch_artifacts(self, job_id: str, names: list[str], scratch: Path) -> Path:
        folder = scratch / job_id
        folder.mkdir(parents=True, exist_ok=True)
        for name in names:
            found = self._artifact(job_id, name)
            if found is not None:
                self._download(found[0], folder / name, "fetching an artifact")
        return folder

    def delete_job(self, job_id: str) -> None:
        with self._errors("deleting a job's artifacts"):  # the manifest first: the job's files vanish at once
            self.client.delete_object(Bucket=self.bucket, Key=self._key("jobs", _check_id(job_id), _MANIFEST))
        self._delete_prefix(self._key("jobs", job_id) + "/")
        for path in (self.scratch / "work").glob(f"{job_id}.*"):
            shutil.rmtree(path, ignore_errors=True)

    def stored_ids(self, kind: str) -> dict[str, datetime]:
        if kind not in STORED_KINDS:
            raise ValueError(f"unknown kind {kind!r}")
        prefix = self._key(kind) + "/"
        found: dict[str, datetime] = {}
        self._ensure_bucket()
        with self._errors(f"listing {prefix}"):
            for page in self.client.get_paginator("list_objects_v2").paginate(Bucket=self.bucket, Prefix=prefix):
                for item in page.get("Contents", []):
                    first = item["Key"][len(prefix):].split("/", 1)[0]
                    key = first.removesuffix(".npz") if kind == "sessions" else first
                    if not _SAFE_ID.fullmatch(key):
                        continue
                    written = item["LastModified"].astimezone(UTC).replace(tzinfo=None)
                    found[key] = max(found.get(key, written), written)
        return found

    def check(self) -> None:
        """Readiness: the bucket answers and takes a write (quick client: one try, 2 s timeouts)."""
        key = self._key(".probe", uuid.uuid4().hex)
        with self._errors("the readiness probe"):
            if not self._bucket_ready:
                self._ensure_bucket()
            self._quick.put_object(Bucket=self.bucket, Key=key, Body=b"ok")
            self._quick.delete_object(Bucket=self.bucket, Key=key)
