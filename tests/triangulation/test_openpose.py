"""The OpenPose per-frame JSON reader: BODY_25 / BODY_25B, frame numbering, several people, malformed folders."""

import json

import numpy as np
import pytest
from egosim.errors import InputError
from egosim.io.openpose import is_openpose_folder, read_openpose
from egosim.io.skeletons import BODY_25B
from egosim.keypoints import BODY_25, INDEX

# A standing figure in BODY_25 order (pixels), plus BODY_25B's two extra points.
FIGURE = {
    "Nose": (500, 200), "Neck": (500, 260), "RShoulder": (450, 260), "RElbow": (430, 340), "RWrist": (420, 410),
    "LShoulder": (550, 260), "LElbow": (570, 340), "LWrist": (580, 410), "MidHip": (500, 450), "RHip": (470, 450),
    "RKnee": (465, 560), "RAnkle": (460, 670), "LHip": (530, 450), "LKnee": (535, 560), "LAnkle": (540, 670),
    "REye": (490, 190), "LEye": (510, 190), "REar": (480, 195), "LEar": (520, 195), "LBigToe": (555, 690),
    "LSmallToe": (560, 685), "LHeel": (535, 680), "RBigToe": (445, 690), "RSmallToe": (440, 685), "RHeel": (465, 680),
    "UpperNeck": (500, 240), "HeadTop": (500, 150),
}  # fmt: skip


def person(order, offset=(0.0, 0.0), scale=1.0, conf=0.8, drop=()):
    values = []
    for name in order:
        x, y = FIGURE[name]
        values += [0.0, 0.0, 0.0] if name in drop else [x * scale + offset[0], y * scale + offset[1], conf]
    return {"person_id": [-1], "pose_keypoints_2d": values}


def write_frames(folder, frames, stem="video"):
    folder.mkdir(parents=True, exist_ok=True)
    for number, people in frames.items():
        (folder / f"{stem}_{number:012d}_keypoints.json").write_text(json.dumps({"version": 1.3, "people": people}))
    return folder


def test_body25_folder(tmp_path):
    folder = write_frames(tmp_path / "cam1", {i: [person(BODY_25, offset=(i, 0))] for i in range(5)})
    s = read_openpose(folder, fps=25)
    assert s.pixels.shape == (1, 5, 25, 2) and s.camera_names == ("cam1",) and s.fps == 25
    np.testing.assert_allclose(s.pixels[0, 3, INDEX["RWrist"]], [423, 410])
    assert any("body25 " in n for n in s.notes)
    assert s.confidence.max() == pytest.approx(0.8)


def test_body25b_is_recognised_and_mapped(tmp_path):
    folder = write_frames(tmp_path / "cam1", {i: [person(BODY_25B.names, drop=("LElbow",))] for i in range(4)})
    s = read_openpose(folder)
    assert any("body25b" in n and "from the nose" in n for n in s.notes)
    np.testing.assert_allclose(s.pixels[0, 0, INDEX["LEye"]], FIGURE["LEye"])
    np.testing.assert_allclose(s.pixels[0, 0, INDEX["Neck"]], [500, 260])  # shoulder midpoint, not UpperNeck
    np.testing.assert_allclose(s.pixels[0, 0, INDEX["MidHip"]], [500, 450])
    assert np.isnan(s.pixels[0, :, INDEX["LElbow"]]).all() and (s.confidence[0, :, INDEX["LElbow"]] == 0).all()
    assert any("30 fps" in n for n in s.notes)  # no frame rate anywhere: the default, said out loud


def test_frame_numbers_place_frames(tmp_path):
    folder = write_frames(tmp_path / "cam1", {10: [person(BODY_25)], 11: [], 13: [person(BODY_25)]})
    s = read_openpose(folder, fps=30)
    assert s.n_frames == 4
    assert np.isfinite(s.pixels[0, [0, 3]]).all() and np.isnan(s.pixels[0, [1, 2]]).all()


def test_several_people_track_one_subject(tmp_path):
    frames = {}
    for i in range(12):
        main = person(BODY_25, offset=(2 * i, 0))
        small = person(BODY_25, offset=(900, 100), scale=0.4, conf=0.5)
        frames[i] = [small, main] if i % 2 else [main, small]  # OpenPose's order is not identity
    folder = write_frames(tmp_path / "cam1", frames)
    s = read_openpose(folder, fps=30)
    np.testing.assert_allclose(s.pixels[0, :, INDEX["Nose"], 0], 500 + 2 * np.arange(12))
    assert any("up to 2 people" in n for n in s.notes)
    other = read_openpose(folder, fps=30, person="smallest")
    np.testing.assert_allclose(other.pixels[0, :, INDEX["Nose"], 0], 900 + 0.4 * 500)


def test_folder_of_camera_folders(tmp_path):
    for cam in ("cam2", "cam10", "cam1"):
        write_frames(tmp_path / "pose" / cam, {i: [person(BODY_25)] for i in range(3)})
    (tmp_path / "pose" / "notes.txt").write_text("not a camera")
    s = read_openpose(tmp_path / "pose", fps=30)
    assert s.camera_names == ("cam1", "cam2", "cam10") and s.pixels.shape == (3, 3, 25, 2)
    assert is_openpose_folder(tmp_path / "pose") and is_openpose_folder(tmp_path / "pose" / "cam1")
    assert not is_openpose_folder(tmp_path)  # only a folder of JSON files or of such folders


def test_pose2sim_demo_camera(demo):
    folder = demo / "S00_P00_SingleParticipant" / "S00_P00_T01_BalancingTrial" / "pose" / "cam01_json"
    s = read_openpose(folder)
    assert s.pixels.shape == (1, 100, 25, 2) and s.fps == 60.0
    assert any("up to 3 people" in n for n in s.notes) and any("body25b" in n for n in s.notes)
    # the tracked subject is the standing participant (~900 px tall), not the spurious small detections
    height = np.nanmax(s.pixels[0, :, :, 1], axis=1) - np.nanmin(s.pixels[0, :, :, 1], axis=1)
    assert np.median(height) > 600


def _write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path.parent


@pytest.mark.parametrize(
    "text",
    [
        '{"version":1.3,"people":[{"pose_keypoints_2d":[1,2,0.5,3',  # truncated
        "",  # empty file
        '{"version":1.3}',  # no people
        '{"people": [{"pose_keypoints_2d": [1, 2, 0.5, 3]}]}',  # not a multiple of 3
        '{"people": [{"pose_keypoints_2d": ["a", "b", "c"]}]}',  # not numbers
        '{"people": [{"pose_keypoints_2d": {"x": 1}}]}',
        '{"people": [17]}',
        '{"people": []}',  # nobody in any frame
        '{"people": [{"pose_keypoints_2d": [NaN, NaN, NaN]}]}',  # NaN only
        "\u0000\u0001binary",
    ],
)
def test_malformed_files_are_input_errors(tmp_path, text):
    folder = _write(tmp_path / "cam1" / "x_000000000000_keypoints.json", text)
    with pytest.raises(InputError) as info:
        read_openpose(folder, fps=30)
    assert "\n" not in str(info.value)


def test_mixed_keypoint_counts(tmp_path):
    folder = write_frames(tmp_path / "cam1", {0: [person(BODY_25)]})
    (folder / "video_000000000001_keypoints.json").write_text(
        json.dumps({"people": [{"pose_keypoints_2d": [1.0, 2, 0.5] * 18}]})
    )
    with pytest.raises(InputError, match="mixed models"):
        read_openpose(folder, fps=30)


def test_empty_and_missing_folders(tmp_path):
    (tmp_path / "empty").mkdir()
    for path in (tmp_path / "empty", tmp_path / "missing"):
        with pytest.raises(InputError):
            read_openpose(path)
    single = write_frames(tmp_path / "cam1", {0: [person(BODY_25)]})
    with pytest.raises(InputError, match="folder"):
        read_openpose(next(single.iterdir()))
    with pytest.raises(InputError):
        read_openpose(single, fps=-1)


def test_huge_frame_numbers_are_refused(tmp_path):
    folder = write_frames(tmp_path / "cam1", {0: [person(BODY_25)], 90_000_000: [person(BODY_25)]})
    with pytest.raises(InputError, match="frame numbers span"):
        read_openpose(folder, fps=30)


def test_pose2sim_nobody_marker_and_explicit_skeleton(tmp_path):
    folder = write_frames(tmp_path / "cam1", {0: [person(BODY_25)], 1: [{}], 2: [person(BODY_25)]})
    s = read_openpose(folder, fps=30, skeleton="body25")
    assert np.isnan(s.pixels[0, 1]).all() and np.isfinite(s.pixels[0, 0]).all()
    with pytest.raises(InputError):
        read_openpose(folder, fps=30, skeleton="coco17")  # 25 keypoints are not COCO-17
