import json

import numpy as np
import pytest
from egosim.errors import InputError
from egosim.triangulation import load_calibration, save_calibration
from egosim.triangulation.synthetic import ring_rig

ANIPOSE_MM = """
[cam_0]
name = "A"
size = [ 1280, 720,]
matrix = [ [ 1000.0, 0.0, 640.0,], [ 0.0, 1000.0, 360.0,], [ 0.0, 0.0, 1.0,],]
distortions = [ -0.1, 0.02, 0.0, 0.0, 0.001,]
rotation = [ 0.0, 0.0, 0.0,]
translation = [ 0.0, 0.0, 3000.0,]

[cam_1]
name = "B"
size = [ 1280, 720,]
matrix = [ [ 1000.0, 0.0, 640.0,], [ 0.0, 1000.0, 360.0,], [ 0.0, 0.0, 1.0,],]
distortions = [ -0.1, 0.02, 0.0, 0.0, 0.001,]
rotation = [ 0.0, 1.5707963, 0.0,]
translation = [ 0.0, 0.0, 3000.0,]

[metadata]
adjusted = true
error = 0.4
"""


def test_pose2sim_toml(demo):
    cams = load_calibration(demo / "S00_Calibration" / "Calib_qualisys.toml")
    assert cams.names == ("cam_01", "cam_02", "cam_03", "cam_04")
    cam = cams.cameras[0]
    assert cam.size == (1088.0, 1920.0) and cam.model == "pinhole"
    np.testing.assert_allclose(cam.K[0, 0], 1681.244873046875)
    np.testing.assert_allclose(cam.distortion, [-0.000721609375, 0.002187234375, 9.5e-06, 1.078125e-05, 0.0])
    np.testing.assert_allclose(cam.rvec, [1.68827548, 1.04832205, -0.41955852], atol=1e-7)
    assert 1.0 < np.linalg.norm(cam.center) < 10.0  # metres: cameras a few metres from the origin


def test_anipose_toml_in_millimetres(tmp_path):
    path = tmp_path / "calibration.toml"
    path.write_text(ANIPOSE_MM)
    cams = load_calibration(path)
    assert cams.names == ("A", "B")
    np.testing.assert_allclose(cams.cameras[0].t, [0, 0, 3.0])  # mm guessed and converted
    assert any("millimetres" in n for n in cams.notes)
    assert cams.cameras[0].distortion[4] == pytest.approx(0.001)


def test_json_round_trip(tmp_path):
    rig = ring_rig(3)
    path = tmp_path / "cal.json"
    save_calibration(rig, path, up_axis="z")
    cams = load_calibration(path)
    assert cams.names == tuple(c.name for c in rig) and cams.up_axis == "z"
    pts = np.array([[0.1, 0.2, 0.9], [-0.2, 0.3, 1.4]])
    for a, b in zip(rig, cams.cameras, strict=True):
        np.testing.assert_allclose(a.project(pts), b.project(pts), atol=1e-9)


def test_json_forms_and_units(tmp_path):
    base = {"name": "left", "K": np.eye(3).tolist(), "R": np.eye(3).tolist(), "tvec": [0, 0, 250]}
    doc = {"units": "cm", "up_axis": "Y-up", "cameras": {"left": base, "right": dict(base, name="right")}}
    path = tmp_path / "cal.json"
    path.write_text(json.dumps(doc))
    cams = load_calibration(path)
    assert cams.names == ("left", "right") and cams.up_axis == "y"
    np.testing.assert_allclose(cams.cameras[0].t, [0, 0, 2.5])
    toml_keys = {"cameras": [{"name": "c", "matrix": np.eye(3).tolist(), "rotation": [0, 0, 0], "translation": [0, 0, 1],
                              "distortions": [0.1, 0, 0, 0], "fisheye": True}]}  # fmt: skip
    path.write_text(json.dumps(toml_keys))
    cam = load_calibration(path).cameras[0]
    assert cam.model == "fisheye" and cam.distortion.tolist() == [0.1, 0, 0, 0]


@pytest.mark.parametrize(
    ("name", "text"),
    [
        ("bad.toml", "[cam_01]\nmatrix = [[1, 0, 0], [0, 1"),  # truncated
        ("empty.toml", ""),
        ("nocams.toml", "[metadata]\nerror = 0.1\n"),
        ("partial.toml", "[cam_01]\nmatrix = [[1,0,0],[0,1,0],[0,0,1]]\nrotation = [0,0,0]\n"),  # no translation
        ("nan.toml", "[c]\nmatrix = [[nan,0,0],[0,1,0],[0,0,1]]\nrotation = [0,0,0]\ntranslation = [0,0,1]\n"),
        ("shape.toml", "[c]\nmatrix = [[1,0],[0,1]]\nrotation = [0,0,0]\ntranslation = [0,0,1]\n"),
        ("text.toml", "[c]\nmatrix = 'abc'\nrotation = [0,0,0]\ntranslation = [0,0,1]\n"),
        ("bad.json", '{"cameras": [{"name": "a", "K": [[1,0,0],[0,1,0],[0,0,1]]'),
        ("list.json", "[1, 2, 3]"),
        ("nocams.json", '{"cameras": []}'),
        ("missing.json", '{"cameras": [{"name": "a", "K": [[1,0,0],[0,1,0],[0,0,1]], "rvec": [0,0,0]}]}'),
        ("units.json", '{"units": "inch", "cameras": [{"K": [[1,0,0],[0,1,0],[0,0,1]], "rvec": [0,0,0], "tvec": [0,0,1]}]}'),
        ("up.json", '{"up_axis": "w", "cameras": [{"K": [[1,0,0],[0,1,0],[0,0,1]], "rvec": [0,0,0], "tvec": [0,0,1]}]}'),
        ("dupe.json", '{"cameras": [{"name": "a", "K": [[1,0,0],[0,1,0],[0,0,1]], "rvec": [0,0,0], "tvec": [0,0,1]},'
                      '{"name": "a", "K": [[1,0,0],[0,1,0],[0,0,1]], "rvec": [0,0,0], "tvec": [0,0,1]}]}'),
    ],
)  # fmt: skip
def test_bad_calibrations_are_input_errors(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(InputError):
        load_calibration(path)


def test_missing_and_binary_files(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        load_calibration(tmp_path / "nope.toml")
    junk = tmp_path / "junk.toml"
    junk.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(InputError):
        load_calibration(junk)
