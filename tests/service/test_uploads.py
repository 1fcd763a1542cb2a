"""Upload limits and bad files: 413 without reading the body, 4xx (never 5xx) for files that are not sessions."""

from __future__ import annotations

import json
import socket
import time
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
    sent = {"bytes": 0}

    def body():
        yield _multipart_head(boundary)
        for _ in range(64):  # up to 16 MiB, well past the limit; the server stops us early
            sent["bytes"] += 256 * 1024
            yield b"\0" * (256 * 1024)
        yield f"\r\n--{boundary}--\r\n".encode()

    headers = {"Content-Type": f"multipart/form-data; boundary={boundary}", "X-API-Key": embedded.keys["a"]}
    try:
        r = httpx.post(f"{embedded.url}/api/v1/sessions", content=body(), headers=headers, timeout=30)
    except (httpx.WriteError, httpx.RemoteProtocolError, httpx.ReadError):
        return  # the server closed the connection mid-upload: also a refusal, before reading it all
    assert r.status_code == 413, r.text
    assert r.json()["detail"]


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


def test_server_keeps_serving_after_refusals(embedded, session_file, upload_file):
    time.sleep(0.1)
    with embedded.client() as client:
        assert upload_file(client, session_file).status_code == 201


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
