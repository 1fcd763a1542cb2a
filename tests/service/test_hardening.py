"""Hardening (issue #19): error details never show server paths or internals, links in storage are never
followed, the docs page loads nothing from a CDN, and every answer carries the security headers."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

EXTENSIONS = [".trc", ".csv", ".json", ".bvh", ".c3d", ".npy", ".npz", ".nwb", ".mot", ".sto", ".txt", ""]


def _bad_files() -> list[tuple[str, bytes]]:
    """Malformed inputs of every importer (the hand-picked cases of tests/io/test_malformed.py, as uploads)."""
    import io

    junk = np.random.default_rng(7).bytes(3000)
    cases: list[tuple[str, bytes]] = []
    for ext in EXTENSIONS:
        cases += [(f"junk{ext}", junk), (f"zip{ext}", b"PK\x03\x04" + junk[:200]), (f"text{ext}", b"hello\nworld\n")]
    cases.append(("cut.json", json.dumps({"images": [{"id": 1}], "annotations": [{"keypoints": [1, 2]}]}).encode()[:-9]))
    for name, arr in [("wrong.npy", np.zeros((5, 25, 7))), ("nan.npy", np.full((5, 25, 3), np.nan)),
                      ("inf.npy", np.full((5, 25, 3), np.inf)), ("str.npy", np.array(["a", "b"]))]:
        buf = io.BytesIO()
        np.save(buf, arr)
        cases.append((name, buf.getvalue()))
    head = io.BytesIO()
    np.lib.format.write_array_header_1_0(head, {"descr": "<f8", "fortran_order": False, "shape": (10**9, 25, 3)})
    cases.append(("huge.npy", head.getvalue() + b"\0" * 64))
    cases.append(("gaps.trc", b"PathFileType\t4\t(X/Y/Z)\tx.trc\nDataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\n"
                              b"30\t30\t2\t1\tm\nFrame#\tTime\tRKnee\t\t\n\t\tX1\tY1\tZ1\n\n1\t0\tabc\t1\t1\n"))
    cases.append(("huge.bvh", b"HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\n}\n"
                              b"MOTION\nFrames: 1000000000000\nFrame Time: 0.01\n0 0 0\n"))
    return cases


def _clean(detail, root: str) -> None:
    text = json.dumps(detail)
    assert root not in text and "/tmp" not in text and "Traceback" not in text and "uploads/" not in text, text


def test_no_error_detail_shows_server_paths_or_internals(embedded, stick_plugin, session_file, upload_file):
    root = str(Path(embedded.settings.data_dir).resolve())
    answers = []
    with embedded.client() as client:
        for name, content in _bad_files():
            r = client.post("/api/v1/sessions", files={"file": (name, content, "application/octet-stream")})
            answers.append((name, r))
            if r.status_code >= 400:
                assert name in r.json()["detail"] or name.startswith(("junk", "zip", "text")), (name, r.text)
        for fmt in ("egosim", "trc", "c3d", "nwb", "bvh", "npz", "vasc", "nope"):
            r = client.post("/api/v1/sessions", files={"file": ("x.bin", b"\x00\x01junk" * 40, "application/octet-stream")},
                            data={"format": fmt})
            answers.append((f"format={fmt}", r))
        sid = upload_file(client, session_file).json()["id"]
        for body in ({"session_id": sid, "embodiment": stick_plugin, "options": {"bone_scale": "abc"}},
                     {"session_id": sid, "embodiment": "nope"}, {"session_id": "0" * 32, "embodiment": stick_plugin},
                     {"session_id": sid, "embodiment": stick_plugin, "frames": {"start": 10**6}},
                     {"session_id": sid, "embodiment": stick_plugin, "frames": {"stop": 10**30}}):
            answers.append((str(body)[:60], client.post("/api/v1/jobs", json=body)))
        answers.append(("not json", client.post("/api/v1/jobs", content=b"{nope", headers={"Content-Type": "application/json"})))
        for path in ("/api/v1/jobs/" + "z" * 32, "/api/v1/sessions/../../etc/passwd", "/api/v1/jobs/x/artifacts/..%2f..%2fetc"):
            answers.append((path, client.get(path)))
    for what, r in answers:
        assert r.status_code < 500, (what, r.status_code, r.text)
        if r.status_code >= 400:
            _clean(r.json()["detail"], root)


def test_scrub_detail_cuts_paths_and_tracebacks():
    from egosim.api.errors import scrub_detail

    assert scrub_detail("/srv/egosim/uploads/ab/upload.npz: bad", {"/srv/egosim/uploads/ab/upload.npz": "walk.npz"}) == "walk.npz: bad"
    assert scrub_detail("cannot open '/etc/x/y.trc' now") == "cannot open 'y.trc' now"
    assert scrub_detail("see POST /api/v1/sessions/{id}/codings") == "see POST /api/v1/sessions/{id}/codings"
    assert scrub_detail("boom\nTraceback (most recent call last):\n  File x") == "boom"
    assert scrub_detail("bad \udcb1 byte") == "bad \\udcb1 byte"


def test_a_link_planted_in_a_job_folder_is_neither_listed_nor_served(embedded, stick_plugin, session_file, upload_file, wait_job):
    with embedded.client() as client:
        sid = upload_file(client, session_file).json()["id"]
        job = wait_job(client, client.post("/api/v1/jobs", json={"session_id": sid, "embodiment": stick_plugin}).json()["id"])
        assert job["status"] == "succeeded", job
        folder = Path(embedded.settings.artifacts_dir) / "jobs" / job["id"]
        assert folder.is_dir()
        (folder / "hostname.txt").symlink_to("/etc/hostname")
        report = folder / "report.json"
        report.unlink()
        report.symlink_to("/etc/hostname")  # a recorded artifact swapped for a link
        names = [a["name"] for a in client.get(f"/api/v1/jobs/{job['id']}/artifacts").json()]
        assert "hostname.txt" not in names
        for name in ("hostname.txt", "report.json"):
            r = client.get(f"/api/v1/jobs/{job['id']}/artifacts/{name}")
            assert r.status_code == 404, (name, r.status_code, r.text[:200])


def test_security_headers_on_every_answer_and_no_server_header(embedded):
    with embedded.client() as client:
        for path, lab in (("/api/v1/sessions", "a"), ("/api/v1/sessions", None), ("/api/v1/nope", "a"), ("/healthz", None)):
            r = client.get(path, headers={} if lab else {"X-API-Key": ""})
            h = r.headers
            assert h["x-content-type-options"] == "nosniff" and h["referrer-policy"] == "no-referrer", (path, h)
            assert h["x-frame-options"] == "DENY" and "server" not in h, (path, h)
            if h.get("content-type", "").startswith("application/json"):
                assert h["cache-control"] == "no-store", (path, h)
        page = client.get("/dashboard/")
        assert "default-src 'self'" in page.headers["content-security-policy"]  # the dashboard's own CSP is kept
        assert page.headers["x-content-type-options"] == "nosniff"


def test_docs_are_served_from_local_files(embedded):
    with embedded.client(lab=None) as client:
        page = client.get("/docs")
        assert page.status_code == 200 and "/docs/assets/swagger-ui-bundle.js" in page.text, page.text[:300]
        assert "cdn." not in page.text and "unpkg" not in page.text and "https://" not in page.text.replace("https://fastapi.tiangolo.com", "")
        assert client.get("/docs/assets/swagger-ui-bundle.js").status_code == 200
        assert client.get("/docs/assets/swagger-ui.css").status_code == 200
        assert client.get("/redoc").status_code == 404
        assert client.get("/openapi.json").status_code == 200


def test_a_request_the_http_layer_cannot_parse_gets_a_json_400(embedded):
    """uvicorn answers these before the app sees them; egosim's protocol class makes that answer JSON too."""
    import socket
    from urllib.parse import urlparse

    port = urlparse(embedded.url).port
    for content_length in (b"abc", b"-5", b"1, 2"):
        with socket.create_connection(("127.0.0.1", port), timeout=10) as conn:
            conn.sendall(b"POST /api/v1/sessions HTTP/1.1\r\nHost: x\r\nContent-Length: " + content_length + b"\r\n\r\n")
            answer = b""
            while chunk := conn.recv(4096):
                answer += chunk
        head, _, body = answer.partition(b"\r\n\r\n")
        assert head.startswith(b"HTTP/1.1 400"), answer
        assert b"content-type: application/json" in head.lower() and b"x-content-type-options: nosniff" in head.lower()
        assert "Content-Length" in json.loads(body)["detail"]
