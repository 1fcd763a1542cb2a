"""The job-view read endpoints (egosim.api.routes.views) through a real `egosim serve`, on a real MIMo job of the
bundled sample: every series against the job's own streams.mcap and report, decimation, paging, single frames,
eye images, lab isolation and the 4xx answers."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest


@pytest.fixture(scope="module")
def other_key(served) -> str:
    import subprocess

    from egosim.testing.services import egosim_command

    created = subprocess.run([*egosim_command(), "keys", "create", "--lab", "elsewhere"], env=served.env,
                             capture_output=True, text=True, timeout=60, check=True)
    return created.stdout.strip().splitlines()[-1]


def read_streams(path, topic):
    """(log time ns, message) on `topic`, JSON or protobuf (the writer's own reader, egosim.streams)."""
    from egosim.streams import read_messages

    return read_messages(path, topic)


def test_overview_lists_what_the_streams_hold(served, mimo_job):
    job_id, files = mimo_job
    with served.client() as api:
        view = api.get(f"/api/v1/jobs/{job_id}/view").json()
        report = api.get(f"/api/v1/jobs/{job_id}").json()["report"]
    assert view["frames"] == report["frames"] == 150
    assert view["duration_s"] == pytest.approx(149 / report["fps"], abs=1e-6)
    names = {s["name"]: s for s in view["series"]}
    assert {"position_error", "keypoint_error", "joint_angles", "joint_limits", "vestibular_acc", "vestibular_gyro",
            "touch_locations", "touch_all_locations", "touch_bodies", "hand_regard"} <= names.keys()
    assert names["vestibular_acc"]["unit"] == "m/s²" and names["joint_angles"]["unit"] == "deg"
    assert view["eyes"] == ["left", "right", "anaglyph"]
    assert view["topics"] == report["streams"]
    assert view["session"]["name"] == "sample 0:150" and view["session"]["age_months"] == 4.0
    detected = [e for e in view["episodes"] if e["kind"] == "self_touch"]
    assert len(detected) == sum(report["annotations"]["self_touch"]["episodes"].values())
    assert view["flagged"]["frames"] == sum(b - a for a, b in view["flagged"]["ranges"])
    assert view["flagged"]["error_threshold_mm"] == report["quality"]["error_threshold_mm"]


def test_series_agree_with_the_mcap_and_the_report(served, mimo_job):
    job_id, files = mimo_job
    with served.client() as api:
        report = api.get(f"/api/v1/jobs/{job_id}").json()["report"]
        err = api.get(f"/api/v1/jobs/{job_id}/view/series/position_error").json()
        per_kp = api.get(f"/api/v1/jobs/{job_id}/view/series/keypoint_error").json()
        acc = api.get(f"/api/v1/jobs/{job_id}/view/series/vestibular_acc").json()
        joints = api.get(f"/api/v1/jobs/{job_id}/view/series/joint_angles").json()
    assert err["bucket"] == 1 and len(err["t"]) == 150
    # the per-frame error averages to the report's MAE; per keypoint to its per-keypoint MAE
    assert np.nanmean(np.array(err["values"][0], dtype=float)) == pytest.approx(report["mae_position_mm"], rel=0.02)
    for name, series in zip(per_kp["columns"], per_kp["values"], strict=True):
        assert np.nanmean(np.array(series, dtype=float)) == pytest.approx(report["per_keypoint_mae_mm"][name], rel=0.02, abs=0.05)
    imu = read_streams(files / "streams.mcap", "/vestibular/imu")
    assert acc["values"][2][17] == pytest.approx(imu[17][1]["linear_acceleration"][2], abs=1e-4)
    assert acc["t"][17] == pytest.approx(imu[17][0] / 1e9, abs=1e-4)
    states = read_streams(files / "streams.mcap", "/proprioception/joints")
    k = joints["columns"].index(states[0][1]["name"][3])
    assert joints["values"][k][40] == pytest.approx(np.degrees(states[40][1]["position"][3]), abs=1e-3)


def test_series_are_decimated_paged_and_picked(served, mimo_job):
    job_id, _ = mimo_job
    with served.client() as api:
        full = api.get(f"/api/v1/jobs/{job_id}/view/series/vestibular_gyro").json()
        small = api.get(f"/api/v1/jobs/{job_id}/view/series/vestibular_gyro", params={"max_points": 20}).json()
        window = api.get(f"/api/v1/jobs/{job_id}/view/series/vestibular_gyro",
                         params={"start": 30, "stop": 60, "columns": "z"}).json()
        raster = api.get(f"/api/v1/jobs/{job_id}/view/series/touch_locations", params={"max_points": 15}).json()
        full_raster = api.get(f"/api/v1/jobs/{job_id}/view/series/touch_locations").json()
    assert len(small["t"]) <= 20 and small["bucket"] == 15
    for col, values in enumerate(small["values"]):  # min and max per bucket: the extremes survive
        whole = np.array(full["values"][col], dtype=float)
        assert np.nanmax(np.array(values, dtype=float)) == pytest.approx(np.nanmax(whole))
        assert np.nanmin(np.array(values, dtype=float)) == pytest.approx(np.nanmin(whole))
    assert (window["start"], window["stop"], window["columns"]) == (30, 60, ["z"])
    assert window["values"][0] == full["values"][2][30:60] and window["t"] == full["t"][30:60]
    assert len(raster["t"]) == 15 and raster["bucket"] == 10  # rasters: the largest per bucket
    for col, values in enumerate(raster["values"]):
        whole = [v for v in full_raster["values"][col] if v is not None]
        got = [v for v in values if v is not None]
        assert (max(got) if got else None) == (max(whole) if whole else None)


def test_skeleton_pages_and_eye_images(served, mimo_job):
    from PIL import Image

    job_id, files = mimo_job
    with served.client() as api:
        page = api.get(f"/api/v1/jobs/{job_id}/view/skeleton", params={"start": 10, "stop": 13}).json()
        every = api.get(f"/api/v1/jobs/{job_id}/view/skeleton", params={"step": 50, "bodies": "false"}).json()
        left = api.get(f"/api/v1/jobs/{job_id}/view/frames/75/eyes/left")
        right = api.get(f"/api/v1/jobs/{job_id}/view/frames/75/eyes/right")
        anaglyph = api.get(f"/api/v1/jobs/{job_id}/view/frames/75/eyes/anaglyph")
    assert page["frames"] == [10, 11, 12] and every["frames"] == [0, 50, 100] and "bodies" not in every or every["bodies"] is None
    inputs = read_streams(files / "streams.mcap", "/keypoints/input")
    wrist = page["names"].index("RWrist")
    assert page["input"][1][wrist] == pytest.approx(inputs[11][1]["points"][inputs[11][1]["names"].index("RWrist")], abs=1e-4)
    assert ["MidHip", "Neck"] in [[page["names"][a], page["names"][b]] for a, b in page["bones"]]
    assert page["bodies"] and len(page["body_points"][0]) == len(page["bodies"])
    stored = read_streams(files / "streams.mcap", "/vision/left")[75][1]
    if stored.get("format"):  # foxglove.CompressedImage
        expected = np.asarray(Image.open(io.BytesIO(bytes(stored["data"]))).convert("RGB"))
    else:  # foxglove.RawImage, base64 in JSON
        import base64

        raw = stored["data"] if isinstance(stored["data"], bytes) else base64.b64decode(stored["data"])
        expected = np.frombuffer(raw, np.uint8).reshape(stored["height"], stored["width"], 3)
    for answer in (left, right, anaglyph):
        assert answer.status_code == 200 and answer.headers["content-type"] == "image/png", answer.text[:200]
        assert answer.headers["x-egosim-frame"] == "75"
    shown = np.asarray(Image.open(io.BytesIO(left.content)).convert("RGB"))
    assert np.array_equal(shown, expected)
    red = np.asarray(Image.open(io.BytesIO(anaglyph.content)).convert("RGB"))[..., 0].astype(int)
    assert np.abs(red - expected.mean(axis=2).astype(np.uint8)).max() <= 1  # red channel = the left eye


def test_other_labs_and_bad_requests_get_4xx(served, mimo_job, other_key):
    import httpx

    job_id, _ = mimo_job
    with httpx.Client(base_url=served.url, headers={"X-API-Key": other_key}, timeout=30) as stranger:
        for path in ("", "/series/position_error", "/skeleton", "/frames/0/eyes/left"):
            r = stranger.get(f"/api/v1/jobs/{job_id}/view{path}")
            assert r.status_code == 404 and "no job" in r.json()["detail"], (path, r.text)
    with served.client() as api:
        cases = {
            "/series/nope": (404, "has no series 'nope'"),
            "/series/position_error?start=500": (422, "past the job's 150 frames"),
            "/series/position_error?start=20&stop=10": (422, "must be greater than start"),
            "/series/vestibular_acc?columns=w": (422, "has no column 'w'"),
            "/series/position_error?max_points=1": (422, ""),
            "/frames/150/eyes/left": (422, "past the job's 150 frames"),
            "/frames/0/eyes/top": (422, ""),
        }
        for path, (status, text) in cases.items():
            r = api.get(f"/api/v1/jobs/{job_id}/view{path}")
            assert r.status_code == status, (path, r.status_code, r.text)
            assert "detail" in r.json() and text in json.dumps(r.json()["detail"]), (path, r.text)
        assert api.get("/api/v1/jobs/0123456789abcdef0123456789abcdef/view").status_code == 404
    assert "/api/v1/jobs/{job_id}/view/series/{name}" in served.client().get("/openapi.json").json()["paths"]
