import numpy as np
import pytest
from egosim import anthropometry
from egosim.calibration import BodyCalibration, calibrate
from egosim.cleaning import CleaningOptions, clean, fill_gaps, lowpass
from egosim.errors import InputError
from egosim.keypoints import INDEX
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
