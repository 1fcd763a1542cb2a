"""Several views -> 3D: frame synchronisation (given and detected offsets), left/right-swap repair, and
`egosim triangulate` on videos. The sync and swap tests run on the Pose2Sim demo's OpenPose JSON (real 2D
keypoints, no estimator needed) with offsets and swaps put in by hand, so the truth is known."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
from egosim.errors import InputError
from egosim.keypoints import INDEX, mirror
from egosim.session import Session2D
from egosim.testing.services import egosim_command
from egosim.video.multiview import parse_offsets, triangulate_videos
from egosim.video.swaps import GROUPS

from .conftest import CALIBRATION, offline_env, write_video

NAMES = ("cam01.mp4", "cam02.mp4", "cam03.mp4", "cam04.mp4")


def openpose_views(trial) -> list[Session2D]:
    from egosim.io.openpose import read_openpose

    views = []
    for i in (1, 2, 3, 4):
        s = read_openpose(trial / "pose" / f"cam0{i}_json", fps=60.0)
        s.timestamps = np.arange(s.n_frames)[None] / 60.0
        views.append(s)
    return views


def drop_first(s: Session2D, n: int) -> Session2D:
    return Session2D(pixels=s.pixels[:, n:], confidence=s.confidence[:, n:], fps=s.fps, camera_names=s.camera_names,
                     names=s.names, timestamps=s.timestamps[:, n:] - s.timestamps[0, n])  # fmt: skip


def swap_frames(s: Session2D, frames) -> Session2D:
    px, cf = s.pixels.copy(), s.confidence.copy()
    for names in GROUPS.values():
        for name in names:
            r, left = INDEX[name], INDEX[mirror(name)]
            px[:, frames, r], px[:, frames, left] = s.pixels[:, frames, left], s.pixels[:, frames, r]
            cf[:, frames, r], cf[:, frames, left] = s.confidence[:, frames, left], s.confidence[:, frames, r]
    return Session2D(pixels=px, confidence=cf, fps=s.fps, camera_names=s.camera_names, names=s.names,
                     timestamps=s.timestamps)  # fmt: skip


def test_as_recorded_matches_plain_triangulation(demo_trial):
    """Synchronised views with no offset and no swap give the plain triangulation's points."""
    from egosim.triangulation import triangulate_views

    views = openpose_views(demo_trial)
    session, report, details = triangulate_videos(CALIBRATION, NAMES, sessions2d=views, max_reprojection_px=15.0)
    plain, _ = triangulate_views(CALIBRATION, [str(demo_trial / "pose" / f"cam0{i}_json") for i in (1, 2, 3, 4)])
    assert all(d["offset_frames"] == 0 for d in details["sync"].values()), details["sync"]
    assert details["swap_repair"]["frames_repaired"] <= 2  # OpenPose's own rare swaps, not ours
    diff = np.linalg.norm(session.positions - plain.positions, axis=-1)
    assert np.nanmedian(diff) < 1e-6
    assert set(details["per_keypoint_median_px"]) >= {"RWrist", "LAnkle"}


@pytest.mark.parametrize(("camera", "late"), [(1, 6), (2, 9), (3, -5)])
def test_detects_a_constant_offset(demo_trial, camera, late):
    views = openpose_views(demo_trial)
    name = f"cam0{camera + 1}"
    if late > 0:  # started `late` frames after the others: its frame i - late shows their frame i
        views[camera] = drop_first(views[camera], late)
    else:  # started earlier: the others lose their first frames instead
        views = [v if c == camera else drop_first(v, -late) for c, v in enumerate(views)]
        late = late if camera != 0 else -late
    _, _, details = triangulate_videos(CALIBRATION, NAMES, sessions2d=views)
    got = details["sync"][name]
    assert got["how"] == "detected" and got["offset_frames"] == pytest.approx(-late, abs=1), details["sync"]
    for other in {"cam02", "cam03", "cam04"} - {name}:
        assert abs(details["sync"][other]["offset_frames"]) <= 1, details["sync"]


def test_given_offset_is_used_and_not_detected(demo_trial):
    views = openpose_views(demo_trial)
    views[2] = drop_first(views[2], 6)
    session, _, details = triangulate_videos(CALIBRATION, NAMES, sessions2d=views, offsets=["cam03=-6"])
    assert details["sync"]["cam03"] == {"offset_frames": -6.0, "offset_s": -0.1, "how": "given"}
    whole, _, _ = triangulate_videos(CALIBRATION, NAMES, sessions2d=openpose_views(demo_trial), sync="off")
    frames = slice(10, 90)  # where cam03 has frames under either alignment
    diff = np.linalg.norm(session.positions[frames] - whole.positions[frames], axis=-1)
    assert np.nanmedian(diff) < 1e-6


def test_offset_syntax():
    assert parse_offsets(["cam02=3", "cam03=-0.05s"], ["cam01", "cam02", "cam03"], [60, 60, 30]) == {
        1: pytest.approx(0.05), 2: pytest.approx(-0.05)}  # fmt: skip
    for bad, message in (("cam09=1", "no camera"), ("cam02", "must look like"), ("cam02=x", "not a number")):
        with pytest.raises(InputError, match=message):
            parse_offsets([bad], ["cam01", "cam02"], [60, 60])


def test_swap_repair_finds_the_swapped_frames(demo_trial):
    views = openpose_views(demo_trial)
    clean, _, clean_details = triangulate_videos(CALIBRATION, NAMES, sessions2d=views, sync="off")
    swapped = list(range(30, 55))
    views[1] = swap_frames(views[1], swapped)  # cam02 mirrored for 25 frames, as MediaPipe does
    broken, _, _ = triangulate_videos(CALIBRATION, NAMES, sessions2d=views, sync="off", swap_repair=False)
    fixed, _, details = triangulate_videos(CALIBRATION, NAMES, sessions2d=views, sync="off")
    found = set(details["swap_repair"]["frames"]["cam02"]) - set(clean_details["swap_repair"]["frames"]["cam02"])
    assert found == set(swapped)
    for name in ("cam01", "cam03", "cam04"):
        assert details["swap_repair"]["frames"][name] == clean_details["swap_repair"]["frames"][name]
    wrists = [INDEX["RWrist"], INDEX["LWrist"], INDEX["RAnkle"], INDEX["LAnkle"]]
    err_broken = np.linalg.norm(broken.positions[swapped][:, wrists] - clean.positions[swapped][:, wrists], axis=-1)
    err_fixed = np.linalg.norm(fixed.positions[swapped][:, wrists] - clean.positions[swapped][:, wrists], axis=-1)
    assert np.nanmedian(err_fixed) < 1e-6
    # without the repair, camera exclusion catches much of one mirrored view of four, not all of it
    assert np.nanmedian(err_broken) > 0.002 and np.nanmax(err_broken) > 0.02


def test_two_camera_swap_tie_broken_by_handedness(demo_trial):
    """Two of four cameras mirrored: the complementary pattern fits as well; the body's handedness decides."""
    views = openpose_views(demo_trial)
    clean, _, _ = triangulate_videos(CALIBRATION, NAMES, sessions2d=views, sync="off")
    frames = list(range(20, 40))
    views[0] = swap_frames(views[0], frames)
    views[3] = swap_frames(views[3], frames)
    fixed, _, details = triangulate_videos(CALIBRATION, NAMES, sessions2d=views, sync="off")
    assert set(frames) <= set(details["swap_repair"]["frames"]["cam01"]) & set(details["swap_repair"]["frames"]["cam04"])
    k = [INDEX["RWrist"], INDEX["LWrist"]]
    assert np.nanmedian(np.linalg.norm(fixed.positions[frames][:, k] - clean.positions[frames][:, k], axis=-1)) < 1e-6


def test_triangulate_command_on_videos(tmp_path, demo_videos, mediapipe_ready):
    out, report = tmp_path / "balancing.npz", tmp_path / "report.json"
    run = subprocess.run([*egosim_command(), "triangulate", "--calibration", str(CALIBRATION),
                          *map(str, demo_videos[:3]), "--max-frames", "20", "--max-offset-s", "0.05", "-o", str(out),
                          "--report", str(report)], capture_output=True, text=True, timeout=600, env=offline_env())  # fmt: skip
    assert run.returncode == 0, run.stderr
    line = json.loads(run.stdout.strip().splitlines()[-1])
    assert line["frames"] == 20 and line["cameras"] == 3 and line["median_reprojection_px"] < 25
    assert set(line["offsets_frames"]) == {"cam01", "cam02", "cam03"}
    data = json.loads(report.read_text())
    assert data["video"]["per_keypoint_median_px"]["RWrist"] is not None
    assert data["video"]["videos"]["cam02"]["codec"] == "vp9"
    from egosim.session import load_session

    s = load_session(out)
    assert s.positions.shape == (20, 25, 3) and np.isfinite(s.positions[:, INDEX["RWrist"]]).all()
    np.testing.assert_allclose(s.timestamps, np.arange(20) / 60.0, atol=1e-9)


def _run(args):
    run = subprocess.run([*egosim_command(), "triangulate", *map(str, args)], capture_output=True, text=True,
                         timeout=300, env=offline_env())  # fmt: skip
    lines = [ln for ln in run.stderr.splitlines() if ln.strip()]
    return run.returncode, lines, run.stderr


def test_bad_video_inputs(tmp_path, mediapipe_ready):
    small = [np.full((96, 54, 3), 80, dtype=np.uint8) for _ in range(3)]
    a = write_video(tmp_path / "cam01.mp4", small)
    b = write_video(tmp_path / "cam02.mp4", small)
    text = tmp_path / "cam03.mp4"
    text.write_text("not a video")
    cases = [
        ([a, b], "the video is 54x96 px but calibrated camera cam_01 is 1088x1920"),  # calibration/camera mismatch
        ([a, text], "not a readable video"),
        ([a, tmp_path / "cam05.mp4", b], "calibration"),  # a camera the calibration lacks
        ([a, tmp_path / "cam01_json"], "not both"),
    ]
    for views, message in cases:
        rc, lines, stderr = _run(["--calibration", CALIBRATION, *views, "-o", tmp_path / "x.npz"])
        assert rc == 2 and len(lines) == 1 and message in lines[0], (views, stderr)
        assert "Traceback" not in stderr


def test_resample_by_presentation_times():
    """A 30 fps camera on a 60 fps reference timeline: each of its frames serves the reference times within half
    its frame interval; a dropped frame leaves a hole instead of shifting everything after it."""
    from egosim.video.sync import resample

    times = np.array([0.0, 1, 2, 4, 5]) / 30.0  # frame at 3/30 s dropped
    pixels = np.arange(5, dtype=float)[:, None, None] * np.ones((5, 25, 2))
    conf = np.ones((5, 25))
    grid = np.arange(12) / 60.0
    px, cf = resample(pixels, conf, times, grid, 30.0, 0.0)
    got = [None if np.isnan(v) else int(v) for v in px[:, 0, 0]]
    unambiguous = {0: 0, 2: 1, 4: 2, 5: 2, 6: None, 7: 3, 8: 3, 10: 4, 11: 4}  # (odd times are midway: either)
    assert {k: got[k] for k in unambiguous} == unambiguous
    assert cf[np.isnan(px[:, 0, 0])].max(initial=0.0) == 0.0
    shifted, _ = resample(pixels, conf, times, grid, 30.0, 1 / 30.0)  # offset: one of its frames
    assert int(shifted[0, 0, 0]) == 1
