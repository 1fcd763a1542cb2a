"""End to end: OpenPose folders + calibration file -> canonical 3D session (the Pose2Sim demo and synthetic rigs)."""

import json

import numpy as np
import pytest
from egosim.errors import InputError
from egosim.keypoints import BODY_25
from egosim.triangulation import match_cameras, save_calibration, triangulate_views
from egosim.triangulation.axes import rotation_to_z_up
from egosim.triangulation.synthetic import project_all, ring_rig

#: TRC markers that are the same point as a BODY_25 keypoint (the TRC's Neck is BODY_25B's UpperNeck, Head its HeadTop).
SAME_POINT = ("RHip", "RKnee", "RAnkle", "RBigToe", "RSmallToe", "RHeel", "LHip", "LKnee", "LAnkle", "LBigToe",
              "LSmallToe", "LHeel", "Nose", "RShoulder", "RElbow", "RWrist", "LShoulder", "LElbow", "LWrist")  # fmt: skip


def read_trc(path):
    """(names, (T, M, 3) metres) of a tab-separated OpenSim TRC file."""
    lines = path.read_text().splitlines()
    names = [n for n in lines[3].split("\t")[2:] if n.strip()]
    units = lines[2].split("\t")[4].strip()
    rows = [line.split("\t") for line in lines[5:] if line.strip()]
    data = np.array([[float(v) if v.strip() else np.nan for v in row[2 : 2 + 3 * len(names)]] for row in rows])
    return names, data.reshape(len(rows), len(names), 3) * {"m": 1.0, "mm": 0.001}[units]


@pytest.mark.parametrize("pose_folder", ["pose", "pose-associated"])
def test_reproduces_the_pose2sim_trc(demo, pose_folder):
    trial = demo / "S00_P00_SingleParticipant" / "S00_P00_T01_BalancingTrial"
    views = [str(trial / pose_folder / f"cam0{i}_json") for i in (1, 2, 3, 4)]
    session, report = triangulate_views(demo / "S00_Calibration" / "Calib_qualisys.toml", views)
    names, trc = read_trc(trial / "pose-3d" / "S00_P00_T01_BalancingTrial_0-100.trc")
    reference = trc[..., [2, 0, 1]]  # Pose2Sim's TRC is y up (x', y', z') = (y, z, x): back to the calibration's z up
    assert session.n_frames == 100 and session.fps == 60.0 and report.summary()["frames"] == 100
    per_keypoint_mm = {}
    for name in SAME_POINT:
        err = np.linalg.norm(session.positions[:, BODY_25.index(name)] - reference[:, names.index(name)], axis=-1)
        assert np.isfinite(err).mean() > 0.9, name
        per_keypoint_mm[name] = 1000 * np.nanmedian(err)
    assert max(per_keypoint_mm.values()) < 10.0, per_keypoint_mm
    summary = report.summary()
    assert {"frames", "cameras", "median_reprojection_px", "person", "people"} <= set(summary)
    assert summary["cameras"] == 4 and summary["cameras_given"] == 4 and summary["person"] == 0
    assert summary["people"][0]["cameras_used"] == [f"cam0{i}_json" for i in (1, 2, 3, 4)]
    assert 1.0 < summary["median_reprojection_px"] < 15.0
    assert report.per_frame_px.shape == (100,) and report.per_keypoint_px.shape == (100, 25)
    assert report.cameras_excluded.sum() > 0  # the demo has views that must be switched off
    assert report.up_axis == "z"
    assert json.loads(json.dumps(report.to_dict()))["frames"] == 100  # JSON-clean (no NaN)
    # metres, z up: feet on the floor, nose well above them
    z = np.nanmedian(session.positions[..., 2], axis=0)
    assert min(z[BODY_25.index("RHeel")], z[BODY_25.index("LHeel")]) < 0.15 and 1.2 < z[BODY_25.index("Nose")] < 1.8


def _write_openpose(folder, pixels, conf):
    folder.mkdir(parents=True)
    for t in range(pixels.shape[0]):
        flat = np.concatenate([np.nan_to_num(pixels[t]), conf[t][:, None]], axis=1).ravel().tolist()
        (folder / f"take_{t:012d}_keypoints.json").write_text(json.dumps({"people": [{"pose_keypoints_2d": flat}]}))


def _synthetic(tmp_path, up="z", n_cams=4, names=None):
    """A rig and BODY_25 points in z-up coordinates, written out in a world with `up` as its up axis."""
    rng = np.random.default_rng(5)
    points = rng.uniform([-0.3, -0.3, 0.1], [0.3, 0.3, 1.2], size=(8, 25, 3))
    rig = ring_rig(n_cams, seed=2)
    pixels = project_all(rig, points)
    to_file_world = rotation_to_z_up(up).T  # z-up -> the file's world
    file_rig = [cam.transformed(to_file_world) for cam in rig]
    for cam, name in zip(file_rig, names or [c.name for c in rig], strict=True):
        cam.name = name
    save_calibration(file_rig, tmp_path / "cal.json")
    views = []
    for c in range(n_cams):
        folder = tmp_path / f"view_cam{c + 1:02d}"
        _write_openpose(folder, pixels[c], np.full(pixels.shape[2:3], 0.9) * np.ones((8, 1)))
        views.append(str(folder))
    return points, views, tmp_path / "cal.json"


@pytest.mark.parametrize("up", ["z", "y", "-y", "x"])
def test_any_up_axis_comes_out_z_up(tmp_path, up):
    points, views, cal = _synthetic(tmp_path, up)
    session, report = triangulate_views(cal, views, fps=30)
    assert report.up_axis == up  # detected from the cameras' image-up directions
    np.testing.assert_allclose(session.positions, points, atol=1e-6)
    assert session.source_format == "triangulated" and session.fps == 30


def test_up_axis_override_and_declaration(tmp_path):
    points, views, cal = _synthetic(tmp_path, "y")
    session, report = triangulate_views(cal, views, fps=30, up_axis="y")
    np.testing.assert_allclose(session.positions, points, atol=1e-6)
    doc = json.loads(cal.read_text())
    doc["up_axis"] = "z"  # a (wrong) declaration in the file wins over detection
    cal.write_text(json.dumps(doc))
    _, report = triangulate_views(cal, views, fps=30)
    assert report.up_axis == "z" and any("declared" in n for n in report.notes)


def test_views_matched_by_name_in_any_order(tmp_path):
    points, views, cal = _synthetic(tmp_path, names=["cam_01", "cam_02", "cam_03", "cam_04"])
    session, report = triangulate_views(cal, list(reversed(views)), fps=30)
    assert any("by name" in n and "view_cam04->cam_04" in n for n in report.notes)
    np.testing.assert_allclose(session.positions, points, atol=1e-6)
    assert report.camera_names == ("view_cam04", "view_cam03", "view_cam02", "view_cam01")


def test_match_rules():
    assert match_cameras(("cam01_json", "cam02_json"), ("cam_02", "cam_01"))[0] == [1, 0]
    assert match_cameras(("cam1", "cam11"), ("cam11", "cam1"))[0] == [1, 0]
    assert match_cameras(("left", "right"), ("A", "B")) == (
        [0, 1],
        "view names do not match camera names: matched by order",
    )
    assert match_cameras(("cam3", "cam1"), ("c1", "c2", "c3"))[0] == [2, 0]  # by number, a subset of the cameras
    with pytest.raises(InputError, match="3 views for 4"):
        match_cameras(("a", "b", "c"), ("w", "x", "y", "z"))
    with pytest.raises(InputError, match="5 views"):
        match_cameras(tuple("abcde"), ("w", "x", "y", "z"))
    with pytest.raises(InputError, match="at least 2"):
        match_cameras(("a",), ("w", "x"))


def test_mismatched_camera_count_is_input_error(tmp_path):
    _, views, cal = _synthetic(tmp_path, names=["A", "B", "C", "D"])
    with pytest.raises(InputError, match="3 views for 4"):
        triangulate_views(cal, views[:3], fps=30)


def test_hopeless_inputs_are_input_errors(tmp_path):
    _, views, cal = _synthetic(tmp_path)
    with pytest.raises(InputError, match="no keypoint"):
        triangulate_views(cal, views, fps=30, min_confidence=0.95)
    with pytest.raises(InputError):
        triangulate_views(cal, [], fps=30)
    with pytest.raises(InputError, match="no such"):
        triangulate_views(cal, [views[0], str(tmp_path / "nope")], fps=30)
    with pytest.raises(InputError):
        triangulate_views(tmp_path / "missing.toml", views, fps=30)
    with pytest.raises(InputError):
        triangulate_views(cal, views, fps=30, max_reprojection_px=0)


def test_report_file_and_single_parent_folder(tmp_path):
    points, views, cal = _synthetic(tmp_path)
    parent = tmp_path / "all"
    parent.mkdir()
    for v in views:
        (tmp_path / v).rename(parent / (tmp_path / v).name)
    session, report = triangulate_views(cal, [str(parent)], fps=30)  # one folder holding one sub-folder per camera
    np.testing.assert_allclose(session.positions, points, atol=1e-6)
    report.write(tmp_path / "report.json")
    data = json.loads((tmp_path / "report.json").read_text())
    assert data["cameras"] == 4 and len(data["per_frame_px"]) == 8 and len(data["per_keypoint_px"][0]) == 25
    assert data["up_axis"] == "z" and data["rejected_points"] == 0
