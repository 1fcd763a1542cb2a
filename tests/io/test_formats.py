"""Each format on hand-made files: layouts, options, detection and write -> read round trips."""

from __future__ import annotations

import json

import numpy as np
import pytest
from egosim.errors import InputError
from egosim.io import FORMATS, detect_format, read_input, write_output
from egosim.io.csv_table import write_csv
from egosim.io.skeletons import COCO_17, MEDIAPIPE_33
from egosim.io.units import from_z_up
from egosim.keypoints import BODY_25, INDEX
from egosim.session import Session, Session2D

# A standing infant (metres, z up, facing +x): canonical keypoints at rest.
REST = {
    "Nose": (0.05, 0, 0.62), "Neck": (0, 0, 0.52), "RShoulder": (0, -0.09, 0.51), "RElbow": (0, -0.11, 0.40),
    "RWrist": (0.03, -0.12, 0.30), "LShoulder": (0, 0.09, 0.51), "LElbow": (0, 0.11, 0.40), "LWrist": (0.03, 0.12, 0.30),
    "MidHip": (0, 0, 0.30), "RHip": (0, -0.05, 0.30), "RKnee": (0.01, -0.05, 0.17), "RAnkle": (0, -0.05, 0.04),
    "LHip": (0, 0.05, 0.30), "LKnee": (0.01, 0.05, 0.17), "LAnkle": (0, 0.05, 0.04), "REye": (0.05, -0.02, 0.64),
    "LEye": (0.05, 0.02, 0.64), "REar": (0.0, -0.05, 0.62), "LEar": (0.0, 0.05, 0.62), "LBigToe": (0.07, 0.06, 0.0),
    "LSmallToe": (0.06, 0.08, 0.0), "LHeel": (-0.02, 0.05, 0.0), "RBigToe": (0.07, -0.06, 0.0),
    "RSmallToe": (0.06, -0.08, 0.0), "RHeel": (-0.02, -0.05, 0.0),
}  # fmt: skip


def infant(frames: int = 30, fps: float = 30.0, gaps: bool = True) -> Session:
    rest = np.array([REST[n] for n in BODY_25])
    t = np.arange(frames) / fps
    pos = rest[None] + 0.02 * np.sin(2 * np.pi * 0.5 * t)[:, None, None] * np.array([1.0, 0.5, 0.2])
    conf = np.full((frames, 25), 0.9)
    if gaps:
        pos[3:6, INDEX["LWrist"]] = np.nan
    return Session(positions=pos, confidence=conf, fps=fps, source_format="synthetic")


def test_formats_list():
    assert {"egosim", "openpose", "coco", "csv", "npz", "npy", "trc", "mot", "c3d", "bvh", "nwb", "vasc"} <= set(
        FORMATS
    )


def test_trc_round_trip_and_variants(tmp_path):
    s = infant()
    out = tmp_path / "a.trc"
    write_output(s, out)
    assert detect_format(out) == "trc"
    back = read_input(out)
    np.testing.assert_allclose(back.positions, s.positions, atol=1e-12)
    assert back.fps == 30 and back.names == BODY_25 and np.isnan(back.positions[4, INDEX["LWrist"]]).all()
    # a comma-separated copy (spreadsheet re-save), in millimetres and Y-up, reads the same
    lines = out.read_text().splitlines()
    header = lines[:5]
    header[2] = header[2].replace("\tm\t", "\tmm\t")
    rows = []
    for line in lines[6:]:
        cells = line.split("\t")
        vals = [float(c) * 1000 if c else np.nan for c in cells[2:]]
        xyz = np.array(vals).reshape(-1, 3)[:, [1, 2, 0]]  # z-up -> y-up (Pose2Sim's zup2yup)
        rows.append(",".join(cells[:2] + ["" if np.isnan(v) else repr(float(v)) for v in xyz.ravel()]))
    variant = tmp_path / "b.trc"
    variant.write_text("\n".join(h.replace("\t", ",") for h in header) + "\n,,,\n" + "\n".join(rows) + "\n")
    again = read_input(variant)
    np.testing.assert_allclose(again.positions, s.positions, atol=1e-9)
    assert any("up axis y" in n for n in again.notes)
    forced = read_input(variant, up_axis="z")  # the option wins over detection
    assert not np.allclose(np.nan_to_num(forced.positions), np.nan_to_num(s.positions))


def test_canonical_npz_round_trip(tmp_path):
    s = infant()
    out = tmp_path / "s.npz"
    write_output(s, out)
    assert detect_format(out) == "egosim"
    back = read_input(out, age_months=7)
    np.testing.assert_array_equal(back.positions, s.positions)
    assert back.subject.age_months == 7 and back.provenance["sha256"]


def test_session2d_round_trip(tmp_path):
    pix = np.random.default_rng(0).uniform(0, 640, (2, 10, 25, 2))
    s2 = Session2D(pixels=pix, confidence=np.ones((2, 10, 25)), fps=25, camera_names=("a", "b"))
    out = tmp_path / "v.npz"
    write_output(s2, out)
    back = read_input(out)
    assert isinstance(back, Session2D) and back.camera_names == ("a", "b")
    np.testing.assert_array_equal(back.pixels, s2.pixels)
    with pytest.raises(InputError, match="triangulate"):
        write_output(s2, tmp_path / "v.trc")


def test_csv_layout_3d_and_2d(tmp_path):
    s = infant()
    out = tmp_path / "s.csv"
    write_csv(s, out)
    assert detect_format(out) == "csv"
    back = read_input(out, units="m")
    np.testing.assert_allclose(back.positions, s.positions, atol=1e-12)
    np.testing.assert_allclose(back.timestamps, s.timestamps)
    # 2D: pixels with confidence, skeleton by names, gaps as empty cells
    cols = ["frame"] + [f"{n}_{a}" for n in COCO_17.names for a in ("x", "y", "score")]
    rows = [",".join(cols)]
    for f in range(5):
        cells = [str(f)]
        for j in range(17):
            cells += ["", "", "0"] if (f == 2 and j == 0) else [str(100 + j), str(200 + f), "0.8"]
        rows.append(",".join(cells))
    p2 = tmp_path / "coco.csv"
    p2.write_text("\n".join(rows))
    s2 = read_input(p2, fps=25)
    assert isinstance(s2, Session2D) and s2.n_frames == 5 and s2.fps == 25
    assert np.isnan(s2.pixels[0, 2, INDEX["Nose"]]).all() and s2.pixels[0, 0, INDEX["LShoulder"], 0] == 105


def test_mediapipe_world_landmarks_are_y_down(tmp_path):
    s = infant(gaps=False)
    mp = np.full((s.n_frames, 33, 3), np.nan)
    for target, source in MEDIAPIPE_33.to_body25.items():
        mp[:, MEDIAPIPE_33.names.index(source)] = s.positions[:, INDEX[target]]
    # MediaPipe world landmarks: x right, y down, z away from the camera (documented rule: up = -y)
    ydown = from_z_up(mp, "-y")
    assert np.nanmedian(ydown[:, MEDIAPIPE_33.names.index("nose"), 1]) < 0  # head has the smallest y
    path = tmp_path / "mp.npy"
    np.save(path, np.concatenate([ydown, np.ones(ydown.shape[:2] + (1,))], axis=-1))
    back = read_input(path, format="mediapipe", fps=30, units="m")
    ok = np.isfinite(back.positions).all(-1)
    assert ok[:, INDEX["LWrist"]].all() and not ok[:, INDEX["LSmallToe"]].any()
    np.testing.assert_allclose(back.positions[:, INDEX["LWrist"]], s.positions[:, INDEX["LWrist"]], atol=1e-9)


def test_npy_shapes(tmp_path):
    rng = np.random.default_rng(3)
    cases = {
        "xyz.npy": (rng.normal(size=(8, 25, 3)), Session),
        "coco2d.npy": (rng.uniform(0, 500, (8, 17, 2)), Session2D),
        "flat.npy": (rng.uniform(0, 500, (8, 17 * 3)), Session2D),  # x, y, score per COCO keypoint
        "people.npy": (rng.uniform(0, 500, (8, 3, 17, 3)), Session2D),
    }
    for name, (arr, kind) in cases.items():
        path = tmp_path / name
        np.save(path, arr)
        s = read_input(path, fps=20, dims=2 if kind is Session2D else None)
        assert isinstance(s, kind) and s.n_frames == 8, name
    with pytest.raises(InputError, match="no known skeleton"):
        np.save(tmp_path / "odd.npy", np.zeros((4, 19, 3)) + 1)
        read_input(tmp_path / "odd.npy", fps=10)


def test_generic_npz_with_names_and_fps(tmp_path):
    s = infant(gaps=False)
    names = ["right_knee", "left_knee", "right_hip", "left_hip", "right_shoulder", "left_shoulder"]
    canon = ["RKnee", "LKnee", "RHip", "LHip", "RShoulder", "LShoulder"]
    arr = s.positions[:, [INDEX[n] for n in canon]] * 1000
    path = tmp_path / "g.npz"
    np.savez(path, keypoints=arr, names=np.array(names), fps=np.array(50.0))
    assert detect_format(path) == "npz"
    back = read_input(path, units="mm")
    assert back.fps == 50
    np.testing.assert_allclose(back.positions[:, INDEX["RKnee"]], s.positions[:, INDEX["RKnee"]], atol=1e-9)
    assert np.isfinite(back.positions[:, INDEX["MidHip"]]).all() and np.isfinite(back.positions[:, INDEX["Neck"]]).all()


def _coco_doc(frames: int = 6):
    images = [{"id": 100 + f, "file_name": f"frame_{f:04d}.jpg"} for f in range(frames)]
    anns = []
    for f in range(frames):
        for p, (x0, size) in enumerate(((100, 300), (600, 120))):
            kp = []
            for j in range(17):
                kp += [x0 + size * (j / 17) + f, 100 + size * (j % 5) / 5, 2 if j != 3 else 0]
            anns.append({"image_id": 100 + f, "keypoints": kp, "num_keypoints": 16, "category_id": 1, "id": f * 2 + p})
    return {
        "images": images,
        "annotations": anns,
        "categories": [{"id": 1, "name": "person", "keypoints": list(COCO_17.names)}],
    }


def test_coco_dataset_and_results(tmp_path):
    path = tmp_path / "kp.json"
    path.write_text(json.dumps(_coco_doc()))
    assert detect_format(path) == "coco"
    s = read_input(path, subject="smallest")
    assert isinstance(s, Session2D) and s.n_frames == 6 and s.fps == 30
    assert np.isnan(s.pixels[0, :, INDEX["LEar"]]).all()  # visibility 0 = not labelled
    assert s.pixels[0, 0, INDEX["Nose"], 0] == pytest.approx(600)  # the smaller person
    results = [
        {"image_id": a["image_id"], "keypoints": a["keypoints"], "score": 0.9} for a in _coco_doc()["annotations"]
    ]
    path2 = tmp_path / "res.json"
    path2.write_text(json.dumps(results))
    s2 = read_input(path2, fps=10, subject="largest")
    assert s2.fps == 10 and s2.pixels[0, 0, INDEX["Nose"], 0] == pytest.approx(100)


def test_mot_with_marker_columns(tmp_path):
    s = infant(gaps=False)
    cols = ["time"] + [f"{n}_{a}" for n in ("RKnee", "LKnee", "RHip", "LHip") for a in "xyz"]
    rows = ["name\nversion=1\nUnits are S.I. units (second, meters, Newtons, ...)\nendheader", "\t".join(cols)]
    for f in range(s.n_frames):
        vals = [s.timestamps[f]] + [v for n in ("RKnee", "LKnee", "RHip", "LHip") for v in s.positions[f, INDEX[n]]]
        rows.append("\t".join(repr(float(v)) for v in vals))
    path = tmp_path / "markers.sto"
    path.write_text("\n".join(rows) + "\n")
    assert detect_format(path) == "mot"
    back = read_input(path, up_axis="z")
    np.testing.assert_allclose(back.positions[:, INDEX["RKnee"]], s.positions[:, INDEX["RKnee"]], atol=1e-12)
    assert back.fps == pytest.approx(30)


def test_options_are_checked(tmp_path):
    out = tmp_path / "s.npz"
    write_output(infant(), out)
    with pytest.raises(InputError, match="unknown import option"):
        read_input(out, colour="red")
    with pytest.raises(InputError, match="unknown format"):
        read_input(out, format="fbx")
    with pytest.raises(InputError, match="age-months"):
        read_input(out, age_months=-3)
    with pytest.raises(InputError, match="fps"):
        read_input(out, fps=0)
    with pytest.raises(InputError, match="does not exist"):
        write_output(infant(), tmp_path / "nope" / "x.npz")


def test_cli_import_writes_the_canonical_file(tmp_path, shared):
    """`egosim import` end to end through the CLI's own entry point (exit codes per CONTRACT §1)."""
    import subprocess
    import sys

    src = shared("mocap_formats_c3d_trc_mot/ezc3d/Qualisys.c3d")
    out = tmp_path / "q.npz"
    cmd = [sys.executable, "-m", "egosim.cli", "import", str(src), "--age-months", "9", "-o", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert summary == {"frames": 340, "keypoints": 20, "fps": 200.0, "format": "c3d"}
    assert read_input(out).subject.age_months == 9
    bad = shared("mocap_formats_c3d_trc_mot/scikit_kinematics/LeftFoot-marche01.c3d")
    done = subprocess.run([sys.executable, "-m", "egosim.cli", "import", str(bad), "-o", str(tmp_path / "x.npz")],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr


def test_mediapipe_csv_by_names(tmp_path):
    names = MEDIAPIPE_33.names
    cols = ["time"] + [f"{n}_{a}" for n in names for a in ("x", "y", "visibility")]
    rows = [",".join(cols)]
    for f in range(4):
        rows.append(",".join([str(f / 30)] + [f"{100 + j},{200 + f},0.9" for j in range(33)]))
    path = tmp_path / "mp.csv"
    path.write_text("\n".join(rows))
    s = read_input(path, format="mediapipe")
    assert isinstance(s, Session2D) and s.fps == pytest.approx(30)
    assert s.pixels[0, 0, INDEX["LBigToe"], 0] == 100 + names.index("left_foot_index")
    assert s.pixels[0, 0, INDEX["Nose"], 0] == 100 and np.isnan(s.pixels[0, :, INDEX["LSmallToe"]]).all()
