"""With the broker unreachable, readiness says so and job creation answers 503 quickly, leaving no job behind (the
client got no id: a retry must not end up with a second, invisible copy)."""

from __future__ import annotations


def test_unreachable_broker_is_503_not_a_hang(tmp_path, serve, session_file, upload_file, stick_plugin):
    import time

    from egosim.settings import Settings

    settings = Settings(data_dir=tmp_path, broker_url="redis://127.0.0.1:1/0")  # nothing listens on port 1
    with serve(settings) as server, server.client() as client:
        ready = client.get("/readyz")
        assert ready.status_code == 503 and ready.json()["checks"]["broker"]["ok"] is False
        sid = upload_file(client, session_file).json()["id"]
        started = time.monotonic()
        r = client.post("/api/v1/jobs", json={"session_id": sid, "embodiment": stick_plugin})
        assert r.status_code == 503 and "broker" in r.json()["detail"] and "no job was created" in r.json()["detail"]
        assert time.monotonic() - started < 30  # seconds (a short retry policy), not a hang
        assert client.get("/api/v1/jobs").json() == {"data": [], "count": 0}
