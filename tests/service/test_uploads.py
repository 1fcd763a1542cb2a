"""Upload limits and bad files: 413 without reading the body, 4xx (never 5xx) for files that are not sessions."""

from __future__ import annotations

import json
import socket
from urllib.parse import urlparse

import httpx

LIMIT = 4 * 1024 * 1024  # the embedded fixture's EGOSIM_MAX_UPLOAD_BYTES


def _multipart_head(boundary: str) -> bytes:
    return (f"--{boundary}\r\nContent-Disposition: form-data; name=\"file\"; filename=\"big.npz\"\r\n"
            "Content-Type: application/octet-stream\r\n\r\n").encode()


def test_declared_oversize_is_413_before_the_body_is_read(embedded):
    """Claim 10 GB, send 1 KB: the answer comes at once, so the server did not wait for (or read) the rest."""
    host = urlparse(embedded.url)
    boundary = "egosimboundary"
    with socket.create_connection((host.hostname, host.port), timeout=10) as sock:
        head = (f"POST /api/v1/sessions HTTP/1.1\r\nHost: {host.netloc}\r\nX-API-Key: {embedded.keys['a']}\r\n"
                f"Content-Type: multipart/form-data; boundary={boundary}\r\nContent-Length: {10 * 1024**3}\r\n\r\n")
        sock.sendall(head.encode() + _multipart_head(boundary) + b"\0" * 1024)
        response = b""
        while b"\r\n\r\n" not in response or not response.rstrip().endswith(b"}"):
            chunk = sock.recv(65536)
            if not chunk:
                break
            response += chunk
    status_line, _, rest = response.partition(b"\r\n")
    assert b" 413 " in status_line, response[:300]
    body = json.loads(rest.split(b"\r\n\r\n", 1)[1])
    assert "limit" in body["detail"]


def test_oversize_upload_with_content_length_is_413(embedded):
    with embedded.client() as client:
        r = client.post("/api/v1/sessions", files={"file": ("big.npz", b"\0" * (LIMIT + 1), "application/octet-stream")})
    assert r.status_code == 413 and "limit" in r.json()["detail"]


def test_chunked_oversize_upload_is_413_while_streaming(embedded):
    boundary = "egosimboundary"
    chunk, chunks = 256 * 1024, 256  # 64 MiB: far past the limit, and past what the sockets' buffers can hold
    sent = {"bytes": 0}

    def body():
        yield _multipart_head(boundary)
        for _ in range(chunks):
            sent["bytes"] += chunk
            yield b"\0" * chunk
        yield f"\r\n--{boundary}--\r\n".encode()

    with embedded.client() as client:
        before = client.get("/api/v1/sessions").json()["count"]
    headers = {"Content-Type": f"multipart/form-data; boundary={boundary}", "X-API-Key": embedded.keys["a"]}
    try:
        r = httpx.post(f"{embedded.url}/api/v1/sessions", content=body(), headers=headers, timeout=30)
    except (httpx.WriteError, httpx.RemoteProtocolError, httpx.ReadError):
        # the server closed the connection mid-upload: a refusal too, and it came before the body was all sent
        assert sent["bytes"] < chunk * chunks, f"the server read all {sent['bytes']} bytes before refusing"
    else:
        assert r.status_code == 413, r.text
        assert "limit" in r.json()["detail"]
    with embedded.client() as client:
        assert client.get("/api/v1/sessions").json()["count"] == before  # nothing of it was kept


def test_files_that_are_not_sessions_are_4xx(embedded, tmp_path, upload_file):
    cases = {
        "notes.txt": b"hello, this is not motion data\n",
        "broken.npz": b"PK\x03\x04 definitely not a zip",
        "empty.npz": b"",
        "random.c3d": bytes(range(256)) * 8,
    }
    with embedded.client() as client:
        for name, content in cases.items():
            path = tmp_path / name
            path.write_bytes(content)
            r = upload_file(client, path)
            assert 400 <= r.status_code < 500 and r.status_code not in (401, 404), (name, r.status_code, r.text)
            assert isinstance(r.json()["detail"], str) and r.json()["detail"], name
        r = upload_file(client, tmp_path / "notes.txt", fps=-3)
        assert r.status_code == 422


def test_server_keeps_serving_after_refusals(embedded, new_session_file, tmp_path, upload_file):
    """Refusals of each kind (too big, not a session, no key), then an upload on the same server succeeds."""
    notes = tmp_path / "notes.txt"
    notes.write_bytes(b"not motion data\n")
    with embedded.client() as client:
        r = client.post("/api/v1/sessions", files={"file": ("big.npz", b"\0" * (LIMIT + 1), "application/octet-stream")})
        assert r.status_code == 413, r.text
        assert upload_file(client, notes).status_code == 422
    with embedded.client(lab=None) as anonymous:
        assert upload_file(anonymous, notes).status_code == 401
    with embedded.client() as client:
        r = upload_file(client, new_session_file(20, seed=21))
        assert r.status_code == 201 and r.json()["frames"] == 20, r.text


def test_anonymous_upload_is_refused_before_the_body_is_read(embedded):
    """A big (but allowed) upload with a bad key gets its 401 at once, without waiting for the body."""
    host = urlparse(embedded.url)
    boundary = "egosimboundary"
    for key_header in ("", "X-API-Key: egk_wrong\r\n"):
        with socket.create_connection((host.hostname, host.port), timeout=10) as sock:
            head = (f"POST /api/v1/sessions HTTP/1.1\r\nHost: {host.netloc}\r\n{key_header}"
                    f"Content-Type: multipart/form-data; boundary={boundary}\r\nContent-Length: {LIMIT - 10}\r\n\r\n")
            sock.sendall(head.encode() + _multipart_head(boundary))  # and nothing more: the server must not wait
            response = sock.recv(65536)
        assert b" 401 " in response.split(b"\r\n", 1)[0], response[:200]


# -- validation at the door (issue #19) -------------------------------------------------------------------
def _bad_canonical(path, field: str, value, index) -> None:
    import numpy as np
    from egosim.keypoints import BODY_25
    from egosim.session import FORMAT_TAG, write_npz

    rng = np.random.default_rng(4)
    arrays = {"positions": rng.uniform(-0.3, 0.3, (20, 25, 3)), "confidence": np.ones((20, 25), np.float32),
              "timestamps": np.arange(20) / 30.0}
    arrays[field] = arrays[field].copy()
    arrays[field][index] = value
    write_npz(path, {"format": FORMAT_TAG, "fps": 30.0, "subject": {}, "provenance": {}, "notes": []},
              names=np.array(BODY_25), **arrays)


def test_uploads_with_bad_values_are_422_naming_the_field_and_the_file(embedded, tmp_path, upload_file):
    cases = [("positions", float("inf"), (3, 4, 0), "±inf"), ("positions", 1e300, (3, 4, 0), "beyond"),
             ("timestamps", float("nan"), 5, "timestamps must be finite"),
             ("timestamps", 0.0, 5, "timestamps must increase strictly"),
             ("confidence", float("inf"), (2, 2), "confidence")]
    with embedded.client() as client:
        for n, (field, value, index, match) in enumerate(cases):
            path = tmp_path / f"walk-{n}.npz"
            _bad_canonical(path, field, value, index)
            r = upload_file(client, path)
            assert r.status_code == 422, (field, r.text)
            detail = r.json()["detail"]
            assert match in detail and detail.startswith(f"walk-{n}.npz: "), detail
            assert "upload.npz" not in detail and str(embedded.settings.data_dir) not in detail


def test_npz_that_inflates_past_the_limit_is_refused(embedded, tmp_path, upload_file):
    import zipfile

    import numpy as np

    path = tmp_path / "bomb.npz"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf, zf.open("positions.npy", "w", force_zip64=True) as m:
        np.lib.format.write_array_header_1_0(m, {"descr": "<f8", "fortran_order": False, "shape": (600_000, 25, 3)})
        for _ in range(343):
            m.write(b"\0" * (1 << 20))
    assert path.stat().st_size < LIMIT
    with embedded.client() as client:
        r = upload_file(client, path, fps=30)
    assert r.status_code == 422 and "MiB egosim accepts" in r.json()["detail"], r.text


def test_job_options_are_checked_at_submit(embedded, session_file, stick_plugin, upload_file):
    bad = [
        ({"bone_scale": "abc"}, "bone_scale must be a number"),
        ({"bone_scale": True}, "bone_scale must be a number"),
        ({"bone_scale": 1e30}, "bone_scale"),
        ({"hold_until": 5}, "hold_until must be a string"),
        ({"hold_until": "x" * 5000}, "hold_until is a string of 5000"),
        ({"hold_until": ["a"]}, "hold_until"),
        ({"nope": 1}, "unknown option"),
        ({"bone_scale": 0}, "option bone_scale=0 is out of range: it must be a number in (0, 10]"),  # declared range
        ({"pace": -1}, "option pace=-1 is out of range"),
    ]
    with embedded.client() as client:
        sid = upload_file(client, session_file).json()["id"]
        for options, match in bad:
            r = client.post("/api/v1/jobs", json={"session_id": sid, "embodiment": stick_plugin, "options": options})
            assert r.status_code == 422 and match in r.json()["detail"], (options, r.text)
        for raw in ('{"bone_scale": NaN}', '{"bone_scale": Infinity}', '{"bone_scale": 1e400}'):
            body = f'{{"session_id": "{sid}", "embodiment": "{stick_plugin}", "options": {raw}}}'
            r = client.post("/api/v1/jobs", content=body, headers={"Content-Type": "application/json"})
            assert r.status_code == 422 and "finite" in r.json()["detail"], (raw, r.text)
        huge = json.dumps({"session_id": sid, "embodiment": stick_plugin, "options": {"hold_until": "y" * 2_000_000}})
        r = client.post("/api/v1/jobs", content=huge, headers={"Content-Type": "application/json"})
        assert r.status_code == 422 and len(r.text) < 2000, r.text[:300]
        for frames in ({"stop": 10**30}, {"start": 10**12}, {"start": 2**31}):
            r = client.post("/api/v1/jobs", json={"session_id": sid, "embodiment": stick_plugin, "frames": frames})
            assert r.status_code == 422, (frames, r.text)
        ok = client.post("/api/v1/jobs", json={"session_id": sid, "embodiment": stick_plugin,
                                               "options": {"bone_scale": 1, "pace": 0.0}, "frames": {"stop": 10**9}})
        assert ok.status_code == 202, ok.text
