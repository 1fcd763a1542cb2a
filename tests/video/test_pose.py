"""A video -> a 2D session: MediaPipe on a few frames of the Pose2Sim demo (VP9 and H.264), against the OpenPose
JSON of the same frames; times from the container; no person; the `egosim pose` command."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
from egosim.errors import InputError
from egosim.io.canonical import load_session2d
from egosim.keypoints import INDEX
from egosim.testing.services import egosim_command
from egosim.video.pose import estimate_video

from .conftest import offline_env, write_video

LIMBS = ("RWrist", "LWrist", "RElbow", "LElbow", "RKnee", "LKnee", "RAnkle", "LAnkle", "RShoulder", "LShoulder")


@pytest.mark.parametrize("camera", [1, 2])  # cam02 is VP9
def test_demo_frames_match_openpose(demo_videos, demo_trial, mediapipe_ready, camera):
    from egosim.io.openpose import read_openpose

    s = estimate_video(demo_videos[camera - 1], max_frames=6)
    assert s.n_cameras == 1 and s.n_frames == 6 and s.camera_names == (f"cam0{camera}",)
    np.testing.assert_allclose(s.timestamps[0], np.arange(6) / 60.0, atol=1e-6)
    assert s.fps == pytest.approx(60.0)
    openpose = read_openpose(demo_trial / "pose" / f"cam0{camera}_json")
    # video frame f is OpenPose frame f - 1 (the reference note); compare frames 1..5
    ours = s.pixels[0, 1:6]
    theirs = openpose.pixels[0, 0:5]
    # MediaPipe's left/right may be swapped in a view: compare each pair as a set
    errors = []
    for name in LIMBS[::2]:
        r, left = INDEX[name], INDEX["L" + name[1:]]
        same = np.linalg.norm(ours[:, r] - theirs[:, r], axis=-1) + np.linalg.norm(ours[:, left] - theirs[:, left], axis=-1)
        cross = np.linalg.norm(ours[:, r] - theirs[:, left], axis=-1) + np.linalg.norm(ours[:, left] - theirs[:, r], axis=-1)
        errors.append(np.minimum(same, cross) / 2)
    assert np.nanmedian(errors) < 25.0  # px, on a 1080x1920 picture
    assert s.provenance["video_info"]["codec"] == ("vp9" if camera == 2 else "h264")
    assert s.provenance["estimator"]["name"] == "mediapipe"


def test_no_person_is_refused(tmp_path, mediapipe_ready):
    frames = [np.full((240, 320, 3), 90 + i, dtype=np.uint8) for i in range(5)]
    path = write_video(tmp_path / "empty_room.mp4", frames)
    with pytest.raises(InputError, match="no person detected"):
        estimate_video(path)


def test_pose_command(tmp_path, demo_videos, mediapipe_ready):
    out = tmp_path / "cam02.npz"
    run = subprocess.run([*egosim_command(), "pose", str(demo_videos[1]), "--max-frames", "4", "-o", str(out)],
                         capture_output=True, text=True, timeout=300, env=offline_env())  # fmt: skip
    assert run.returncode == 0, run.stderr
    line = json.loads(run.stdout.strip().splitlines()[-1])
    assert line["frames"] == 4 and line["detected_frames"] == 4 and line["codec"] == "vp9"
    assert "TensorFlow" not in run.stderr  # the model library's start-up lines are kept out
    s = load_session2d(out)
    assert s.pixels.shape == (1, 4, 25, 2)
    np.testing.assert_allclose(s.timestamps[0], np.arange(4) / 60.0, atol=1e-6)


@pytest.mark.parametrize(("make", "message"), [
    ("text", "not a readable video"),
    ("odd_codec", "unsupported codec"),
    ("missing", "no such video file"),
    ("blank", "no person detected"),
    ("unknown_estimator", "unknown pose estimator"),
])  # fmt: skip
def test_pose_command_bad_input(tmp_path, mediapipe_ready, make, message):
    path = tmp_path / "clip.mp4"
    extra = []
    if make == "text":
        path.write_text("hello")
    elif make == "odd_codec":
        path = write_video(tmp_path / "clip.mkv", [np.full((120, 160, 3), 80, dtype=np.uint8) for _ in range(3)])
        path.write_bytes(path.read_bytes().replace(b"V_MPEG4/ISO/AVC", b"V_QQQQQ/ISO/ZZZ"))
    elif make == "blank":
        write_video(path, [np.full((120, 160, 3), 80, dtype=np.uint8) for _ in range(3)])
    elif make == "unknown_estimator":
        write_video(path, [np.full((120, 160, 3), 80, dtype=np.uint8) for _ in range(3)])
        extra = ["--estimator", "openpose_xyz"]
    run = subprocess.run([*egosim_command(), "pose", str(path), *extra, "-o", str(tmp_path / "o.npz")],
                         capture_output=True, text=True, timeout=300, env=offline_env())  # fmt: skip
    assert run.returncode == 2, run.stderr
    lines = [ln for ln in run.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in run.stderr
