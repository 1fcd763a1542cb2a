"""Videos through the API (#16 item 4): POST /sessions with videos -> a session "processing" and a pose job on
the queue -> a lifted (one video) or triangulated (several, calibrated) 3D session, ready for retarget jobs; bad
inputs refused at the door (4xx naming the problem); cancel. Real footage: the first frames of the Pose2Sim demo
videos (cached by `scripts/dev setup`), cut without re-encoding; the job's child process has every HTTP(S)
request sent to a closed port, so a model download would fail."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from egosim.settings import Settings
from egosim.testing.video_data import require_demo_videos, require_mediapipe

SHARED = Path(os.environ.get("EGOSIM_SHARED", Path(__file__).resolve().parents[2] / ".." / "shared")).resolve()
CALIBRATION = SHARED / "data" / "pose2sim_demo" / "S00_Demo_Session" / "S00_Calibration" / "Calib_qualisys.toml"
FRAMES = 8
#: the triangulation of these clips finds no person on fewer than 15 frames (measured: 12 fail, 15 and 20 work)
TRI_FRAMES = 20
VIDEO_LIMIT = 8 * 1024 * 1024


def cut(source: Path, target: Path, frames: int) -> Path:
    """The first `frames` packets of the video stream, remuxed (same codec, size and times)."""
    import av

    with av.open(str(source)) as src, av.open(str(target), "w") as out:
        stream = src.streams.video[0]
        copy = out.add_stream_from_template(stream)
        n = 0
        for packet in src.demux(stream):
            if packet.dts is None:
                continue
            packet.stream = copy
            out.mux(packet)
            n += 1
            if n >= frames:
                break
    return target


def encode(path: Path, frames: int = 4, size: tuple[int, int] = (320, 240)) -> Path:
    """A small H.264 clip of flat grey frames (nobody in it), written with PyAV."""
    import av

    w, h = size
    with av.open(str(path), "w") as out:
        stream = out.add_stream("libx264", rate=30)
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        for i in range(frames):
            frame = av.VideoFrame.from_ndarray(np.full((h, w, 3), 40 + 10 * i, np.uint8), format="rgb24")
            for packet in stream.encode(frame):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)
    return path


@pytest.fixture(scope="module")
def clips(tmp_path_factory) -> dict[str, Path]:
    videos = require_demo_videos()
    require_mediapipe()
    folder = tmp_path_factory.mktemp("clips")
    (folder / "long").mkdir()
    return {p.stem: cut(p, folder / p.name, FRAMES) for p in videos} | {
        f"{p.stem}-long": cut(p, folder / "long" / p.name, TRI_FRAMES) for p in videos}


@pytest.fixture(scope="module")
def calibration() -> Path:
    from egosim.testing.services import unavailable

    if not CALIBRATION.is_file():
        unavailable(f"the Pose2Sim demo calibration is not at {CALIBRATION} (set EGOSIM_SHARED)")
    return CALIBRATION


@pytest.fixture(scope="module")
def server(tmp_path_factory, serve) -> Iterator:
    offline = {"HTTP_PROXY": "http://127.0.0.1:9", "HTTPS_PROXY": "http://127.0.0.1:9", "NO_PROXY": "127.0.0.1,localhost"}
    saved = {k: os.environ.get(k) for k in offline}
    os.environ.update(offline)  # the job children inherit it; this process's client talks to 127.0.0.1 only
    settings = Settings(data_dir=tmp_path_factory.mktemp("egosim-video"), broker_url=None, database_url=None,
                        max_upload_bytes=4 * 1024 * 1024, max_video_upload_bytes=VIDEO_LIMIT, heartbeat_s=0.5,
                        stale_after_s=30.0, workers=1)  # fmt: skip
    try:
        with serve(settings) as running:
            yield running
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def post_videos(client, paths, calibration=None, **fields):
    files = [("videos", (p.name, p.read_bytes(), "video/mp4")) for p in paths]
    if calibration is not None:
        files.append(("calibration", (calibration.name, calibration.read_bytes(), "application/toml")))
    return client.post("/api/v1/sessions", files=files, data={k: str(v) for k, v in fields.items()})


def test_one_video_is_lifted_and_retargeted(server, clips, wait_job, stick_plugin):
    with server.client() as client:
        with open(clips["cam01"], "rb") as fh:  # one video as file=, like any session file
            r = client.post("/api/v1/sessions", files={"file": ("cam01.mp4", fh, "video/mp4")}, data={"age_months": "12"})
        assert r.status_code == 202, r.text
        created = r.json()
        assert created["status"] == "processing" and created["job_id"] and created["frames"] == 0
        job = wait_job(client, created["job_id"], timeout=300)
        assert job["status"] == "succeeded", job.get("error")
        assert job["kind"] == "pose" and job["progress"] == 1.0
        report = job["report"]
        assert report["method"] == "lifting" and report["lift"]["intrinsics"] == "default"
        assert report["cameras"]["cam01"]["detected_frames"] > 0
        assert report["timings"]["pose_cpu_s"] > 0 and report["timings"]["lift_s"] > 0, report["timings"]
        session = client.get(f"/api/v1/sessions/{created['id']}").json()
        assert session["status"] == "ready" and session["frames"] == FRAMES and session["keypoints"] >= 8, session
        assert session["format"] == "video:mediapipe" and session["job_id"] == job["id"]
        assert any("lifted from one camera" in n for n in session["notes"]), session["notes"]
        assert not any("/" in n and "egosim-video" in n for n in session["notes"])  # no server paths
        stored = server.settings.artifacts_dir / "sessions" / f"{created['id']}.npz"
        from egosim.session import load_session

        assert load_session(stored).n_frames == FRAMES
        with np.load(stored) as arrays:  # the lift's depth uncertainty travels with the session file
            assert arrays["depth_uncertainty"].shape == (FRAMES,)
        names = {a["name"] for a in client.get(f"/api/v1/jobs/{job['id']}/artifacts").json()}
        assert names == {"pose.json", "cam01.2d.npz"}
        # the uploaded video is gone once the 3D session is stored
        assert not any((server.settings.artifacts_dir / "codings" / created["id"]).glob("*/*.mp4"))
        # the same videos again: the same session
        again = post_videos(client, [clips["cam01"]], age_months=12)
        assert again.status_code == 202 and again.json()["id"] == created["id"] and again.json()["duplicate"]

        retarget = client.post("/api/v1/jobs", json={"session_id": created["id"], "embodiment": stick_plugin})
        assert retarget.status_code == 202, retarget.text
        done = wait_job(client, retarget.json()["id"], timeout=120)
        assert done["status"] == "succeeded" and done["report"]["frames"] == FRAMES, done


def test_calibrated_videos_are_triangulated(server, clips, calibration, wait_job):
    with server.client() as client:
        r = post_videos(client, [clips["cam01-long"], clips["cam03-long"]], calibration)
        assert r.status_code == 202, r.text
        job = wait_job(client, r.json()["job_id"], timeout=300)
        assert job["status"] == "succeeded", job.get("error")
        assert job["report"]["method"] == "triangulation"
        assert set(job["report"]["cameras"]) == {"cam01", "cam03"}
        session = client.get(f"/api/v1/sessions/{r.json()['id']}").json()
        assert session["status"] == "ready" and session["frames"] == TRI_FRAMES and session["keypoints"] >= 8, session
        assert any("matched to cameras by name" in n for n in session["notes"]), session["notes"]
        pose = client.get(f"/api/v1/jobs/{job['id']}/artifacts/pose.json")
        assert pose.status_code == 200 and pose.json()["triangulation"]["cameras_with_video"] == 2
        assert pose.json()["triangulation"]["pose_cpu_ms_per_frame_per_camera"] > 0
        assert str(server.settings.data_dir) not in pose.text and str(server.settings.data_dir) not in str(session)


def test_bad_inputs_are_refused_at_the_door(server, clips, calibration, tmp_path):
    text = tmp_path / "cam01.mp4"
    text.write_bytes(b"this is not a video at all\n" * 100)
    toml = tmp_path / "broken.toml"
    toml.write_text("[cam01\nnot toml")
    big = tmp_path / "big.mp4"
    big.write_bytes(b"\0" * (VIDEO_LIMIT + 1024))
    with server.client() as client:
        before = client.get("/api/v1/sessions").json()["count"]
        r = post_videos(client, [text])
        assert r.status_code == 415 and "cam01.mp4" in r.json()["detail"], r.text
        assert "egosim-video" not in r.json()["detail"]  # the client's name, not the server's path
        odd = encode(tmp_path / "odd.mkv")  # a Matroska track whose codec id no decoder knows
        odd.write_bytes(odd.read_bytes().replace(b"V_MPEG4/ISO/AVC", b"V_QQQQQ/ISO/ZZZ"))
        r = post_videos(client, [odd])
        assert r.status_code == 415 and "unsupported codec" in r.json()["detail"] and "odd.mkv" in r.json()["detail"], r.text
        r = post_videos(client, [clips["cam01"], clips["cam02"]])
        assert r.status_code == 422 and "calibration" in r.json()["detail"], r.text
        r = post_videos(client, [clips["cam01"], clips["cam02"]], toml)
        assert r.status_code == 422 and "broken.toml" in r.json()["detail"], r.text
        assert str(tmp_path) not in r.json()["detail"]
        one_camera = tmp_path / "one.toml"  # the demo calibration cut to one camera: fewer cameras than videos
        sections = calibration.read_text().split("\n[")  # [cam_01] ... [cam_04], [metadata]
        one_camera.write_text("\n[".join([sections[0], sections[-1]]))
        r = post_videos(client, [clips["cam01"], clips["cam03"]], one_camera)
        assert r.status_code == 422 and "camera" in r.json()["detail"], r.text
        r = post_videos(client, [clips["cam01"]], age_months=30)
        assert r.status_code == 422 and "age_months=30" in r.json()["detail"], r.text
        r = post_videos(client, [clips["cam01"]], estimator="no-such-estimator")
        assert r.status_code == 422 and "mediapipe" in r.json()["detail"], r.text
        r = post_videos(client, [big])
        assert r.status_code == 413 and "EGOSIM_MAX_VIDEO_UPLOAD_BYTES" in r.json()["detail"], r.text
        # a keypoint file keeps its own (smaller) limit on the same route
        r = client.post("/api/v1/sessions", files={"file": ("big.npz", b"\0" * (4 * 1024 * 1024 + 1), "application/octet-stream")})
        assert r.status_code == 413 and "EGOSIM_MAX_UPLOAD_BYTES" in r.json()["detail"], r.text
        assert client.get("/api/v1/sessions").json()["count"] == before  # nothing of them was kept


def test_no_person_fails_the_job_and_the_session(server, tmp_path, wait_job):
    require_mediapipe()
    path = encode(tmp_path / "empty-room.mp4")
    with server.client() as client:
        r = post_videos(client, [path])
        assert r.status_code == 202, r.text
        job = wait_job(client, r.json()["job_id"], timeout=300)
        assert job["status"] == "failed" and "no person detected" in job["error"], job
        assert "internal error" not in job["error"]
        session = client.get(f"/api/v1/sessions/{r.json()['id']}").json()
        assert session["status"] == "failed" and "no person detected" in session["error"], session


def test_a_session_not_ready_takes_no_jobs_and_its_pose_job_cancels(server, clips, wait_job, stick_plugin,
                                                                     new_session_file, upload_file, tmp_path):  # fmt: skip
    """The server has one worker; a retarget job held until a file that never appears keeps it busy, so the pose
    job stays queued for as long as the test needs (no race with it)."""
    with server.client() as client:
        sid = upload_file(client, new_session_file(20)).json()["id"]
        held = client.post("/api/v1/jobs", json={"session_id": sid, "embodiment": stick_plugin,
                                                 "options": {"hold_until": str(tmp_path / "never")}}).json()["id"]  # fmt: skip
        wait_job(client, held, until=("running",))
        r = post_videos(client, [clips["cam04"]])
        assert r.status_code == 202, r.text
        video_session, pose_job = r.json()["id"], r.json()["job_id"]
        assert client.get(f"/api/v1/jobs/{pose_job}").json()["status"] == "queued"
        listed = {s["id"]: s for s in client.get("/api/v1/sessions").json()["data"]}
        assert listed[video_session]["status"] == "processing"
        r = client.post("/api/v1/jobs", json={"session_id": video_session, "embodiment": stick_plugin})
        assert r.status_code == 409 and "still processing" in r.json()["detail"] and pose_job in r.json()["detail"], r.text
        coding = b"limb,location,onset,offset,behaviour\nLH,5L,0.1,0.6,touch\n"  # its length is not known yet
        r = client.post(f"/api/v1/sessions/{video_session}/codings", files={"files": ("coding.csv", coding)})
        assert r.status_code == 409 and "still processing" in r.json()["detail"], r.text

        r = client.post(f"/api/v1/jobs/{pose_job}/cancel")
        assert r.status_code == 200 and r.json()["status"] == "cancelled"
        session = client.get(f"/api/v1/sessions/{video_session}").json()
        assert session["status"] == "failed" and "cancelled" in session["error"], session
        r = client.post("/api/v1/jobs", json={"session_id": video_session, "embodiment": stick_plugin})
        assert r.status_code == 409 and "upload the videos again" in r.json()["detail"], r.text

        assert client.post(f"/api/v1/jobs/{held}/cancel").status_code == 200
        assert client.delete(f"/api/v1/sessions/{video_session}").status_code == 204
        assert not (server.settings.artifacts_dir / "codings" / video_session).exists()  # its videos went with it


def test_videos_through_object_storage(seaweedfs, serve, clips, tmp_path, wait_job, stick_plugin):
    """The same path on an S3-compatible store (a real SeaweedFS): the videos are stored as objects, the pose job
    reads them from there (no shared file system), stores the 3D session and removes the videos."""
    from egosim.jobs.s3_storage import S3Storage

    bucket, prefix = seaweedfs.new_bucket(), "egosim/video"
    settings = Settings(data_dir=tmp_path / "data", broker_url=None, database_url=None, workers=1,
                        storage_url=f"s3://{bucket}/{prefix}", s3_endpoint_url=seaweedfs.endpoint,
                        max_video_upload_bytes=VIDEO_LIMIT)  # fmt: skip
    storage = S3Storage(bucket, prefix, endpoint_url=seaweedfs.endpoint, scratch=tmp_path / "look")
    with serve(settings) as running, running.client() as client:
        r = post_videos(client, [clips["cam02"]])  # VP9
        assert r.status_code == 202, r.text
        sid = r.json()["id"]
        job = wait_job(client, r.json()["job_id"], timeout=300)
        assert job["status"] == "succeeded", job.get("error")
        keys = list(storage._keys(f"{prefix}/"))
        assert f"{prefix}/sessions/{sid}.npz" in keys, keys
        assert not [k for k in keys if k.endswith(".video") or k.endswith(".mp4")], keys  # the videos went
        assert client.get(f"/api/v1/sessions/{sid}").json()["status"] == "ready"
        done = wait_job(client, client.post("/api/v1/jobs", json={"session_id": sid, "embodiment": stick_plugin}).json()["id"])
        assert done["status"] == "succeeded" and done["report"]["frames"] == FRAMES, done


@pytest.mark.integration
def test_videos_on_a_celery_worker_with_postgres(deployed, clips, calibration, wait_job):
    """The deployed topology (API over HTTP, PostgreSQL, Redis, an `egosim worker` process): the pose job travels
    the same queue as retarget jobs, and migration 0006 holds on PostgreSQL."""
    deployed.start_worker()
    with deployed.client() as client:
        r = post_videos(client, [clips["cam01-long"], clips["cam03-long"]], calibration)
        assert r.status_code == 202, r.text
        job = wait_job(client, r.json()["job_id"], timeout=300)
        assert job["status"] == "succeeded" and job["report"]["method"] == "triangulation", job.get("error")
        session = client.get(f"/api/v1/sessions/{r.json()['id']}").json()
        assert session["status"] == "ready" and session["frames"] == TRI_FRAMES, session


def test_videos_with_the_broker_down_leave_nothing(tmp_path, serve, clips):
    """The queue refuses the pose job: 503, and neither the session nor its stored videos are left behind (the
    same upload can simply be sent again)."""
    settings = Settings(data_dir=tmp_path, broker_url="redis://127.0.0.1:1/0")  # nothing listens on port 1
    with serve(settings) as running, running.client() as client:
        r = post_videos(client, [clips["cam01"]])
        assert r.status_code == 503 and "no job was created" in r.json()["detail"], r.text
        assert client.get("/api/v1/sessions").json()["count"] == 0
        assert client.get("/api/v1/jobs").json()["count"] == 0
        assert not any((settings.artifacts_dir / "codings").iterdir())
