"""A coding set is stored whole or not at all, on both backends (#20: codings were stored file by file): a reader
during the upload sees no files, an upload that dies half-way (its clean-up failing too) leaves a set that lists
no files, and a published set lists exactly its files."""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import pytest
from egosim.jobs.storage import LocalStorage, Storage, StorageUnavailable

pytestmark = pytest.mark.integration

FILES = {"coding.csv": "onset,offset\n1,2\n", "coding_meta.json": "{}", "notes.txt": "x"}


def _id() -> str:
    return uuid.uuid4().hex


def _s3(store, tmp_path: Path) -> Storage:
    from egosim.jobs.s3_storage import S3Storage

    return S3Storage(store.new_bucket(), "egosim/test", endpoint_url=store.endpoint, scratch=tmp_path / "scratch")


@pytest.fixture(params=["local", "s3"])
def storage(request, tmp_path) -> Storage:
    if request.param == "local":
        return LocalStorage(tmp_path / "store")
    return _s3(request.getfixturevalue("seaweedfs"), tmp_path)


def _folder(storage: Storage) -> Path:
    folder = storage.upload_dir / _id()
    folder.mkdir()
    for name, text in FILES.items():
        (folder / name).write_text(text)
    return folder


def _names(storage: Storage, key: str) -> list[str]:
    return [p.name for p in storage.coding_files(key)]


def test_a_reader_during_the_upload_sees_no_files(storage, monkeypatch):
    session_id, set_id = _id(), _id()
    key = f"codings/{session_id}/{set_id}"
    seen: list[list[str]] = []
    if isinstance(storage, LocalStorage):
        real = os.replace

        def replace(src, dst):  # the moment before the one rename that publishes
            seen.append(_names(storage, key))
            return real(src, dst)

        monkeypatch.setattr("egosim.jobs.storage.os.replace", replace)
    else:
        real = storage._upload

        def upload(path, object_key, what):
            real(path, object_key, what)
            seen.append(_names(storage, key))  # after each file: some are up, the set is not

        monkeypatch.setattr(storage, "_upload", upload)
    assert storage.put_coding(session_id, set_id, _folder(storage)) == key
    assert seen and all(names == [] for names in seen), seen
    assert _names(storage, key) == sorted(FILES)
    storage.delete_coding(key)
    assert _names(storage, key) == []


def test_an_upload_to_the_object_store_that_dies_half_way_lists_nothing(seaweedfs, tmp_path, monkeypatch):
    """(The local backend publishes a set with one rename: it has no half-way.)"""
    storage = _s3(seaweedfs, tmp_path)
    session_id, set_id = _id(), _id()
    key = f"codings/{session_id}/{set_id}"
    real, calls = storage._upload, []

    def upload(path, object_key, what):
        calls.append(path.name)
        if len(calls) == 2:
            raise StorageUnavailable("the store went away")
        real(path, object_key, what)

    def cleanup_fails(prefix):  # what botocore raises (not an OSError): the upload's own error must still show
        from botocore.exceptions import EndpointConnectionError

        raise EndpointConnectionError(endpoint_url="http://127.0.0.1:1")

    monkeypatch.setattr(storage, "_upload", upload)
    monkeypatch.setattr(storage, "_delete_prefix", cleanup_fails)
    with pytest.raises(StorageUnavailable):
        storage.put_coding(session_id, set_id, _folder(storage))
    monkeypatch.undo()
    leftover = list(storage._keys(storage._key("codings", session_id) + "/"))
    assert any(k.endswith(f"{set_id}/{calls[0]}") for k in leftover), "the first file should still be in the store"
    assert _names(storage, key) == [], "a half-stored set lists files"
    storage.delete_codings(session_id)
    assert list(storage._keys(storage._key("codings", session_id) + "/")) == []
