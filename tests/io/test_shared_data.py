"""Every file under shared/data that holds human keypoints or markers imports with sensible numbers; every
file that holds none fails with a clear InputError (CONTRACT §1, issue 2 "Done when")."""

from __future__ import annotations

import numpy as np
import pytest
from egosim.errors import InputError
from egosim.io import detect_format, read_input, write_output
from egosim.keypoints import BODY_25, INDEX
from egosim.session import Session, Session2D, load_session

P2S = "pose2sim_demo/S00_Demo_Session"
BAL = f"{P2S}/S00_P00_SingleParticipant/S00_P00_T01_BalancingTrial"
MOCAP = "mocap_formats_c3d_trc_mot"

# file -> (format, options, min frames, min keypoints present, trunk length range in metres [3D only])
IMPORTS_3D = {
    f"{BAL}/pose-3d/S00_P00_T01_BalancingTrial_0-100.trc": ("trc", {}, 100, 21, (0.4, 0.8)),
    f"{BAL}/pose-3d/S00_P00_T01_BalancingTrial_0-100_filt_butterworth.trc": ("trc", {}, 100, 21, (0.4, 0.8)),
    f"{BAL}/pose-3d/S00_P00_T01_BalancingTrial_0-100_filt_butterworth_LSTM.trc": ("trc", {}, 100, 21, (0.4, 0.8)),
    f"{P2S}/S00_P00_SingleParticipant/S00_P00_T00_StaticTrial/pose-3d/S00_P00_T00_StaticTrial_0-12.trc":
        ("trc", {}, 12, 21, (0.4, 0.8)),
    f"{P2S}/S00_P01_MultiParticipants/S00_P01_T02_Participants1-2/pose-3d/S00_P01_T02_Participants1-2_P1_0-100.trc":
        ("trc", {}, 100, 21, (0.3, 0.8)),
    f"{P2S}/S00_P01_MultiParticipants/S00_P01_T02_Participants1-2/pose-3d/S00_P01_T02_Participants1-2_P2_0-100.trc":
        ("trc", {}, 100, 21, (0.3, 0.8)),
    f"{MOCAP}/pyomeca/markers.trc": ("trc", {}, 93, 3, None),
    f"{MOCAP}/pyomeca/markers.csv": ("csv", {}, 580, 3, None),
    f"{MOCAP}/pyomeca/markers_analogs.c3d": ("c3d", {}, 580, 3, None),
    f"{MOCAP}/ezc3d/Qualisys.c3d": ("c3d", {}, 340, 20, (0.35, 0.8)),
    "bvh_samples/AV_8Walk_Meredith_HVHA_Rep1.bvh": ("bvh", {"units": "in"}, 1064, 16, (0.35, 0.8)),
    "bvh_samples/test_freebvh.bvh": ("bvh", {}, 69, 18, (0.35, 0.8)),
    "bvh_samples/test_mocapbank.bvh": ("bvh", {}, 455, 14, (0.3, 0.8)),
}  # fmt: skip

IMPORTS_2D = {
    f"{BAL}/pose": ("openpose", {}, 100, 4),
    f"{BAL}/pose/cam01_json": ("openpose", {}, 100, 1),
    "vasc_lookit_openpose/allframedata.npz": ("vasc", {}, 100, 1),
    "vasc_lookit_openpose/allframedata.npz#video9": ("vasc", {"video": 9, "subject": "largest"}, 100, 1),
}

REFUSED = {
    f"{MOCAP}/scikit_kinematics/LeftFoot-marche01.c3d": "no 3D markers",
    f"{MOCAP}/ezc3d/Optotrak.c3d": "--marker-map",
    f"{MOCAP}/pyomeca/inverse_kin.mot": "joint angles",
    f"{MOCAP}/pyomeca/inverse_dyn.sto": "forces",
    f"{MOCAP}/myosuite/sample_gait_cycle.csv": "--marker-map",
    f"{P2S}/S00_P00_SingleParticipant/S00_P00_OpenSim/S00_P00_T01_BalancingTrial_filt_butterworth_0-100_body25b.mot":
        "joint angles",
    f"{P2S}/S00_P00_SingleParticipant/S00_P00_OpenSim/S00_P00_T01_BalancingTrial_filt_butterworth_0-100_LSTM.csv":
        "--marker-map",
    "nwb_ndx_pose/ndx_pose_backcompat/0.1.1_poseestimation_no_cameras.nwb": "zero PoseEstimationSeries",
    "nwb_ndx_pose/ndx_pose_backcompat/0.3.0_poseestimation_two_cameras.nwb": "--marker-map",
    "nwb_ndx_pose/dlc2nwb/m3v1mp4DLC_resnet50_openfieldAug20shuffle1_30000.nwb": "is this a human",
    "nwb_ndx_pose/dlc2nwb/m3v1mp4DLC_resnet50_openfieldAug20shuffle1_30000.h5": "no ndx-pose",
    "touchcoder_exports/tinytouch_cat3_demo/cat3_export.csv": "TinyTouch",
    "touchcoder_exports/tinytouch_test_TH_st-1_8w6d/testRH.csv": "no keypoint columns",
}  # fmt: skip


def _present(session) -> set[str]:
    arr = session.positions if isinstance(session, Session) else session.pixels.reshape(-1, 25, 2)
    return {n for n, ok in zip(session.names, np.isfinite(arr).all(-1).any(0), strict=True) if ok}


@pytest.mark.parametrize("rel", sorted(IMPORTS_3D))
def test_3d_files_import_in_metres_z_up(rel, tmp_path, shared):
    fmt, options, frames, keypoints, trunk = IMPORTS_3D[rel]
    path = shared(rel)
    assert detect_format(path) == fmt
    s = read_input(path, age_months=10, **options)
    assert isinstance(s, Session)
    assert s.names == BODY_25 and s.source_format == fmt
    assert s.n_frames == frames and len(_present(s)) >= keypoints
    assert s.subject.age_months == 10 and len(s.provenance["sha256"]) == 64
    assert np.all(s.confidence[~s.valid()] == 0)
    assert np.all(np.diff(s.timestamps) > 0)
    p = s.positions
    body = np.nanmedian(np.linalg.norm(np.nanmax(p, axis=1) - np.nanmin(p, axis=1), axis=-1))
    assert 0.1 < body < 3.0, f"not metres: median body size {body}"
    if trunk is not None:  # z up: neck above hips, hips above ankles; a human-sized trunk
        up = np.nanmedian(p[:, INDEX["Neck"]] - p[:, INDEX["MidHip"]], axis=0)
        assert up[2] > 0.5 * np.linalg.norm(up)
        assert trunk[0] < np.linalg.norm(up) < trunk[1]
        knee_z = np.nanmedian(p[:, [INDEX["RKnee"], INDEX["LKnee"]], 2])
        assert knee_z < np.nanmedian(p[:, INDEX["MidHip"], 2])
    else:  # hips only (pelvis markers): hip centres sit below the ASIS markers, a plausible width apart
        width = np.nanmedian(np.linalg.norm(p[:, INDEX["RHip"]] - p[:, INDEX["LHip"]], axis=-1))
        assert 0.12 < width < 0.35
    out = tmp_path / "s.npz"
    write_output(s, out)
    back = load_session(out)
    np.testing.assert_array_equal(back.positions, s.positions)


@pytest.mark.parametrize("rel", sorted(IMPORTS_2D))
def test_2d_inputs_import_as_pixels(rel, shared):
    fmt, options, frames, cameras = IMPORTS_2D[rel]
    s = read_input(shared(rel.split("#")[0]), **options)
    assert isinstance(s, Session2D) and s.source_format == fmt
    assert s.n_cameras == cameras and s.n_frames >= frames
    assert len(_present(s)) >= 10
    assert any("subject" in n for n in s.notes), "multi-person inputs must say which subject was chosen"
    assert np.nanmax(s.pixels) > 50  # pixels, not normalised


@pytest.mark.parametrize("rel", sorted(REFUSED))
def test_files_without_human_keypoints_are_refused_clearly(rel, shared):
    with pytest.raises(InputError) as err:
        read_input(shared(rel))
    message = str(err.value)
    assert REFUSED[rel] in message and "\n" not in message


def test_nwb_imports_with_a_marker_map(shared):
    path = shared("nwb_ndx_pose/dlc2nwb/m3v1mp4DLC_resnet50_openfieldAug20shuffle1_30000.nwb")
    s = read_input(path, marker_map={"Nose": "snout", "LEar": "leftear", "REar": "rightear", "MidHip": "tailbase"})
    assert isinstance(s, Session2D) and s.n_frames == 2330 and _present(s) == {"Nose", "LEar", "REar", "MidHip"}
    for rel in (
        "0.1.1_poseestimation_nodes_edges.nwb",
        "0.3.0_poseestimation_one_camera.nwb",
        "0.3.0_poseestimation_two_cameras.nwb",
    ):  # two_cameras: ndx-pose 0.4 itself refuses it
        s = read_input(
            shared(f"nwb_ndx_pose/ndx_pose_backcompat/{rel}"),
            marker_map={"LWrist": "front_left_paw", "RWrist": "front_right_paw"},
        )
        assert _present(s) == {"LWrist", "RWrist"} and s.n_frames in (10, 100)


def test_every_shared_data_file_is_covered(data_dir):
    """A new file in shared/data must be added to one of the tables above."""
    covered = {r.split("#")[0] for r in IMPORTS_3D | IMPORTS_2D | REFUSED} | {
        "nwb_ndx_pose/ndx_pose_backcompat/0.1.1_poseestimation_nodes_edges.nwb",
        "nwb_ndx_pose/ndx_pose_backcompat/0.3.0_poseestimation_one_camera.nwb",
    }
    skip_suffixes = (".md", ".toml", ".osim", ".yaml", ".txt", ".json", ".gitkeep")
    similar = ("pose-3d/", "touchcoder_exports/", "S00_P00_OpenSim/")  # families covered by representatives
    missing = []
    for f in sorted(data_dir.rglob("*")):
        rel = f.relative_to(data_dir).as_posix()
        if f.is_dir() or f.name.startswith("LICENSE") or rel.endswith(skip_suffixes) or rel in covered:
            continue
        if any(s in rel for s in similar):
            continue
        missing.append(rel)
    assert not missing, f"shared data files without an import test: {missing}"


@pytest.mark.parametrize("family", ["pose-3d", "S00_P00_OpenSim", "touchcoder_exports"])
def test_file_families_all_behave(family, data_dir):
    """Every TRC imports; every OpenSim result and every TinyTouch file is refused with an InputError."""
    files = [f for f in data_dir.rglob("*") if family in f.as_posix() and f.suffix in (".trc", ".mot", ".csv")]
    assert files
    for f in files:
        if f.suffix == ".trc":
            s = read_input(f)
            assert s.n_frames in (12, 100) and len(_present(s)) == 21
        else:
            with pytest.raises(InputError):
                read_input(f)


def test_pose2sim_trc_lands_in_its_calibration_frame(shared):
    """The documented Y-up -> Z-up rule puts the Pose2Sim TRC in the TOML's world: markers reproject onto the
    OpenPose keypoints of all 4 cameras (README: 7-15 px median, distortion ignored here)."""
    import json
    import tomllib

    from scipy.spatial.transform import Rotation

    s = read_input(shared(f"{BAL}/pose-3d/S00_P00_T01_BalancingTrial_0-100.trc"))
    calib = tomllib.loads(shared(f"{P2S}/S00_Calibration/Calib_qualisys.toml").read_text())
    from egosim.io.skeletons import BODY_25B

    b25b = BODY_25B.names[:17]  # the 17 COCO-like points, in BODY_25B file order
    cams = [v for k, v in calib.items() if isinstance(v, dict) and "matrix" in v]
    assert len(cams) == 4
    for i, cam in enumerate(cams, start=1):
        doc = json.loads(shared(f"{BAL}/pose/cam{i:02d}_json/cam{i:02d}.0000.json").read_text())
        kp = np.array(doc["people"][0]["pose_keypoints_2d"]).reshape(25, 3)
        k, r = np.array(cam["matrix"]), Rotation.from_rotvec(cam["rotation"]).as_matrix()
        errors = []
        for j, n in enumerate(b25b):
            x = s.positions[0, INDEX[n]]
            if not np.isfinite(x).all() or kp[j, 2] < 0.3:
                continue
            c = r @ x + np.array(cam["translation"])
            uv = (k @ c)[:2] / c[2]
            errors.append(np.linalg.norm(uv - kp[j, :2]))
        errors = np.array(errors)
        assert len(errors) >= 8
        assert np.median(errors) < 40, f"cam{i}: median reprojection {np.median(errors):.1f} px"


def test_the_same_trial_reads_the_same_from_c3d_and_vicon_csv(shared):
    """pyomeca's markers.csv is the Vicon CSV export of markers_analogs.c3d: both readers must agree."""
    a = read_input(shared("mocap_formats_c3d_trc_mot/pyomeca/markers.csv"))
    b = read_input(shared("mocap_formats_c3d_trc_mot/pyomeca/markers_analogs.c3d"))
    assert a.n_frames == b.n_frames == 580 and a.fps == b.fps == 100
    np.testing.assert_array_equal(np.isnan(a.positions), np.isnan(b.positions))
    np.testing.assert_allclose(a.positions, b.positions, atol=1e-5)  # CSV rounds to 0.1 um
