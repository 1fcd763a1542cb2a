import numpy as np
import pytest
from egosim import anthropometry
from egosim.calibration import SHORT_SESSION_BONE_CV, BodyCalibration, calibrate, measure_bone
from egosim.cleaning import CleaningOptions, clean, fill_gaps, lowpass
from egosim.errors import InputError
from egosim.keypoints import INDEX
from egosim.stats import weighted_median
from egosim.testing.motions import supine_motion


def test_anthropometry_matches_the_tabulated_ages():
    assert anthropometry.measurement_cm("head_circumference", 6) == pytest.approx(43.7)
    assert anthropometry.measurement_cm("foot_length", 24) == pytest.approx(13.2)
    # monotone growth in between
    ages = np.linspace(0, 24, 49)
    values = [anthropometry.measurement_cm("elbow_hand", a) for a in ages]
    assert np.all(np.diff(values) > 0)
    with pytest.raises(ValueError):
        anthropometry.measurement_cm("hip_breadth", 30)


def test_calibration_recovers_segment_lengths_under_noise_and_outliers():
    truth = BodyCalibration.for_age(12)
    session = supine_motion(truth, n_frames=200)
    rng = np.random.default_rng(0)
    session.positions += rng.normal(scale=0.002, size=session.positions.shape)
    session.positions[::17, INDEX["RWrist"]] += 0.3  # gross glitches the median must ignore
    session.positions[5:50, INDEX["LKnee"]] = np.nan
    c = calibrate(session, 12)
    assert c.sources["forearm"] == "data" and c.sources["head_radius"] == "age-scaled"
    for name in ("upper_arm", "forearm", "thigh", "shank", "trunk_length", "hip_width"):
        assert getattr(c, name) == pytest.approx(getattr(truth, name), abs=0.004), name
    assert c.size_factor == pytest.approx(1.0, abs=0.05)


def test_weighted_median_on_hand_made_cases():
    values = np.array([3.0, 1.0, 2.0, 10.0])
    assert weighted_median(values, np.ones(4)) == 2.5  # an exact half: between the two middle values
    assert weighted_median(values, np.array([1.0, 1.0, 1.0, 0.0])) == 2.0  # a zero weight counts for nothing
    assert weighted_median(values, np.array([0.1, 0.1, 0.1, 5.0])) == 10.0  # one confident frame outweighs three


def test_bone_measurement_leaves_out_outlying_frames_and_states_its_spread():
    rng = np.random.default_rng(1)
    lengths = 0.1 + rng.normal(0, 0.002, 200)
    lengths[::10] = 0.35  # a swapped keypoint in 10% of the frames
    measured = measure_bone(lengths, np.ones(200))
    assert measured.frames == 180
    assert measured.length == pytest.approx(0.1, abs=0.001)
    assert measured.spread == pytest.approx(0.002, rel=0.2)
    one = measure_bone(np.array([0.12]), np.array([0.9]))
    assert (one.length, one.frames, one.spread) == (0.12, 1, 0.0)


@pytest.mark.parametrize("n_frames", [1, 3])
def test_a_short_session_is_calibrated_from_its_own_bones(n_frames):
    """A single frame (a photo, a one-frame 3D pose) measures the body as well as it can: from the data, not
    from the age tables; where the session cannot show its own noise, the uncertainty assumes some."""
    truth = BodyCalibration.for_age(6).scaled(1.15)
    session = supine_motion(truth, n_frames=n_frames)
    c = calibrate(session, 6)
    for name in ("upper_arm", "forearm", "thigh", "shank", "trunk_length", "hip_width", "shoulder_width"):
        assert c.sources[name] == "data", name
        assert getattr(c, name) == pytest.approx(getattr(truth, name), rel=0.02), name
        assert c.uncertainty[name] > 0 if n_frames == 1 else c.uncertainty[name] == pytest.approx(0, abs=1e-6)
    assert c.size_factor == pytest.approx(1.15, rel=0.03)
    assert c.sources["head_radius"] == "age-scaled"


def test_a_single_frame_with_an_unusual_bone_is_taken_as_measured():
    """One bone 20% longer than typical in a single frame is that long in the calibration (pulling it towards
    typical proportions helped on the synthetic sample and cost 2–8× the error on real captures), with the
    uncertainty of a frame whose noise it cannot see: SHORT_SESSION_BONE_CV of it, both sides averaged."""
    typical = BodyCalibration.for_age(6)
    body = BodyCalibration.from_dict(typical.to_dict() | {"forearm": 1.2 * typical.forearm})
    single = calibrate(supine_motion(body, n_frames=1), 6)
    assert single.forearm == pytest.approx(1.2 * typical.forearm, rel=0.005)
    expected = 1.2533 * SHORT_SESSION_BONE_CV * single.forearm / np.sqrt(2)
    assert single.uncertainty["forearm"] == pytest.approx(expected, rel=0.01)


def test_uncertainty_shrinks_with_frames_and_grows_with_noise():
    truth = BodyCalibration.for_age(12)
    rng = np.random.default_rng(2)

    def calibrated(n_frames: int, noise_m: float) -> BodyCalibration:
        session = supine_motion(truth, n_frames=n_frames)
        session.positions += rng.normal(scale=noise_m, size=session.positions.shape)
        return calibrate(session, 12)

    short, long, noisy = calibrated(20, 0.002), calibrated(320, 0.002), calibrated(320, 0.008)
    assert long.uncertainty["forearm"] < short.uncertainty["forearm"] / 2  # ≈ 1/√16
    assert noisy.uncertainty["forearm"] > 2 * long.uncertainty["forearm"]
    assert long.bone_frames["RElbow-RWrist"] == 320
    assert long.bone_spread["RElbow-RWrist"] == pytest.approx(0.002 * np.sqrt(2), rel=0.3)


def test_adult_sized_data_gets_adult_sized_widths():
    infant = BodyCalibration.for_age(6)
    adult = calibrate(supine_motion(infant.scaled(3.0), n_frames=30), 6)
    assert adult.size_factor == pytest.approx(3.0, rel=0.02)
    assert adult.head_radius == pytest.approx(3.0 * infant.head_radius, rel=0.02)


def test_age_outside_tables_is_an_input_error():
    with pytest.raises(InputError, match="age-months"):
        BodyCalibration.for_age(40)


def test_fill_gaps_restores_smooth_motion_and_marks_it():
    t = np.linspace(0, 1, 31)
    pos = np.stack([np.sin(t), np.cos(t), t], axis=-1)[:, None, :].copy()
    truth = pos.copy()
    conf = np.ones((31, 1))
    pos[10:14] = np.nan
    assert fill_gaps(pos, conf, max_gap=5) == 4
    np.testing.assert_allclose(pos, truth, atol=1e-4)
    assert (conf[10:14] < 0.1).all()
    pos[0:8] = np.nan  # a leading gap is never extrapolated
    fill_gaps(pos, conf, max_gap=10)
    assert np.isnan(pos[0:8]).all()


def test_lowpass_is_zero_phase_and_removes_high_frequencies():
    fps = 100.0
    t = np.arange(400) / fps
    slow = np.sin(2 * np.pi * 1.0 * t)
    noisy = slow + 0.2 * np.sin(2 * np.pi * 30.0 * t)
    pos = np.repeat(noisy[:, None, None], 3, axis=2)
    lowpass(pos, fps, cutoff_hz=6.0)
    np.testing.assert_allclose(pos[50:-50, 0, 0], slow[50:-50], atol=0.01)
    with pytest.raises(InputError):
        lowpass(pos, fps, cutoff_hz=80.0)


def test_clean_flags_a_tracking_jump():
    session = supine_motion(BodyCalibration.for_age(6), n_frames=60)
    session.positions[30, INDEX["LWrist"]] += 0.5
    cleaned, report = clean(session, CleaningOptions())
    assert report.outliers >= 1 and 30 in report.outlier_frames
    # the bad sample was removed and the gap filled close to the true path
    assert np.linalg.norm(cleaned.positions[30, INDEX["LWrist"]] - session.positions[29, INDEX["LWrist"]]) < 0.05


def test_foot_landmark_distances_are_measured_per_side_and_averaged():
    truth = BodyCalibration.for_age(12)
    session = supine_motion(truth, n_frames=60)
    ankle, toe = INDEX["RAnkle"], INDEX["RBigToe"]
    # this tracker's right big toe sits 1 cm nearer the ankle than the body it was made from
    session.positions[:, toe] += (
        0.01
        * (session.positions[:, ankle] - session.positions[:, toe])
        / np.linalg.norm(session.positions[:, ankle] - session.positions[:, toe], axis=-1, keepdims=True)
    )
    c = calibrate(session, 12)
    left = np.linalg.norm(session.positions[:, INDEX["LAnkle"]] - session.positions[:, INDEX["LBigToe"]], axis=-1)
    right = np.linalg.norm(session.positions[:, ankle] - session.positions[:, toe], axis=-1)
    assert c.sources["foot"] == "data"
    assert c.foot["Ankle-BigToe"] == pytest.approx((np.median(left) + np.median(right)) / 2, abs=1e-6)
    assert set(c.foot) == {"Ankle-Heel", "Ankle-BigToe", "Ankle-SmallToe", "Heel-BigToe", "Heel-SmallToe",
                           "BigToe-SmallToe"}  # fmt: skip
    assert c.foot["Ankle-Heel"] == pytest.approx(c.heel_height)
    assert BodyCalibration.for_age(12).foot == {} and "foot" not in BodyCalibration.for_age(12).sources


def test_a_pose_without_midhip_and_neck_measures_the_trunk_between_the_midpoints():
    """A 13-keypoint (COCO-style) pose has hips and shoulders but no MidHip or Neck: the trunk length and the
    neck-to-nose distance are measured between the midpoints, where every embodiment puts those keypoints."""
    truth = BodyCalibration.for_age(12)
    session = supine_motion(truth, n_frames=1)
    full = calibrate(session, 12)
    for name in ("MidHip", "Neck"):
        session.positions[:, INDEX[name]] = np.nan
        session.confidence[:, INDEX[name]] = 0.0
    c = calibrate(session, 12)
    assert c.sources["trunk_length"] == "data" and c.sources["neck_to_nose"] == "data"
    assert c.trunk_length == pytest.approx(full.trunk_length, abs=1e-9)  # the sample's keypoints are midpoints
