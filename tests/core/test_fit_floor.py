"""`egosim.fit_floor`: what the data's own noise explains of a residual, on hand-made sessions."""

import numpy as np
import pytest
from egosim.calibration import BodyCalibration
from egosim.fit_floor import MODEL_MARGIN_MM, fit_floor
from egosim.keypoints import BODY_25, INDEX
from egosim.testing.motions import supine_motion


def floor_of(session, residual_mm):
    return fit_floor(session.positions, session.valid(), session.fps, session.names, residual_mm)


@pytest.fixture()
def rigid():
    return supine_motion(BodyCalibration.for_age(12), n_frames=300)


def test_a_rigid_smooth_body_has_no_floor_so_its_residual_is_the_models(rigid):
    report = floor_of(rigid, {"RWrist": 5.0, "LKnee": 1.0})
    wrist, knee = report["per_keypoint"]["RWrist"], report["per_keypoint"]["LKnee"]
    assert wrist["floor_mm"] < 0.3 and knee["floor_mm"] < 0.3
    assert wrist["limited_by"] == "model" and knee["limited_by"] == "data"
    assert report["model_limited"] == ["RWrist"]
    assert wrist["model_mm"] == pytest.approx(5.0 - wrist["floor_mm"], abs=1e-3)


def test_jitter_is_counted_as_noise(rigid):
    noisy = rigid.slice(0, None)
    noisy.positions = rigid.positions + np.random.default_rng(0).normal(0.0, 0.003, rigid.positions.shape)
    report = floor_of(noisy, dict.fromkeys(BODY_25, 4.0))
    noise = [v["noise_mm"] for v in report["per_keypoint"].values()]
    # σ = 3 mm per axis, most of it above the cutoff: a 3D error of mean 1.6 σ ≈ 4.8 mm, less what stays below
    assert 3.0 < np.median(noise) < 4.8
    assert report["above_floor_mm"] < MODEL_MARGIN_MM
    assert report["noise_cutoff_hz"] is not None


def test_a_limb_that_changes_length_raises_the_floor_of_its_ends(rigid):
    stretched = rigid.slice(0, None)
    elbow, wrist = INDEX["RElbow"], INDEX["RWrist"]
    along = rigid.positions[:, wrist] - rigid.positions[:, elbow]
    along /= np.linalg.norm(along, axis=-1, keepdims=True)
    change = 0.02 * np.sin(2 * np.pi * 0.5 * rigid.timestamps)  # the forearm ±2 cm, slowly (not jitter)
    stretched.positions = rigid.positions.copy()
    stretched.positions[:, wrist] += change[:, None] * along
    report = floor_of(stretched, {"RWrist": 8.0, "RElbow": 5.0, "LWrist": 0.5})["per_keypoint"]
    # the wrist is in one rigid pair: the mean over frames of half its change, 0.5 · 20 mm · 2/π ≈ 6.4 mm
    assert report["RWrist"]["rigid_mm"] == pytest.approx(0.5 * 20 * 2 / np.pi, rel=0.1)
    assert report["RWrist"]["limited_by"] == "data"
    assert report["RElbow"]["rigid_mm"] == pytest.approx(report["RWrist"]["rigid_mm"] / np.sqrt(2), rel=0.1)
    assert report["LWrist"]["floor_mm"] < 0.3


def test_keypoints_missing_or_without_residual_are_left_out(rigid):
    partial = rigid.slice(0, None)
    partial.positions = rigid.positions.copy()
    partial.positions[:, INDEX["Nose"]] = np.nan
    report = floor_of(partial, {"Nose": 3.0, "RKnee": 1.0})
    assert set(report["per_keypoint"]) == {"RKnee"}
    assert floor_of(partial, {})["floor_mm"] is None
