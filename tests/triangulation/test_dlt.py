"""Triangulation on synthetic rigs whose geometry is known exactly."""

import numpy as np
import pytest
from egosim.errors import InputError
from egosim.triangulation import triangulate, triangulate_detailed
from egosim.triangulation.synthetic import project_all, ring_rig


def test_exact_round_trip_with_distortion(rig, body_points):
    pixels = project_all(rig, body_points)
    conf = np.full(pixels.shape[:3], 0.9)
    points, errors = triangulate(pixels, conf, rig)
    np.testing.assert_allclose(points, body_points, atol=1e-7)
    assert np.nanmax(errors) < 1e-4


def test_distortion_matters(rig, body_points):
    """Ignoring the lens (a distortion-free copy of the rig) must do measurably worse: undistortion is real."""
    from egosim.triangulation import Camera

    pixels = project_all(rig, body_points)
    conf = np.ones(pixels.shape[:3])
    pinhole = [Camera(c.name, c.K, c.R, c.t) for c in rig]
    points, _ = triangulate(pixels, conf, pinhole, max_reprojection_px=1e9)
    assert np.nanmedian(np.linalg.norm(points - body_points, axis=-1)) > 1e-3


def test_outlier_camera_is_excluded(rig, body_points):
    pixels = project_all(rig, body_points)
    conf = np.full(pixels.shape[:3], 0.8)
    pixels[2, :, :5] += [60.0, -45.0]  # camera 3 is badly wrong for keypoints 0-4 in every frame
    result = triangulate_detailed(pixels, conf, rig, max_reprojection_px=5.0)
    assert not result.used[2, :, :5].any()
    assert result.used[:, :, 5:].all()
    np.testing.assert_allclose(result.points3d, body_points, atol=1e-6)
    assert np.nanmax(result.errors) < 1e-3
    assert (result.camera_errors[2, :, :5] > 40).all()  # the excluded camera's error is still reported


def test_two_bad_cameras_of_five_are_excluded(body_points):
    rig = ring_rig(5, seed=4)
    pixels = project_all(rig, body_points)
    conf = np.ones(pixels.shape[:3])
    pixels[1, 3] += 80.0
    pixels[4, 3] -= 70.0
    result = triangulate_detailed(pixels, conf, rig)
    assert not result.used[[1, 4], 3].any() and result.used[[0, 2, 3], 3].all()
    np.testing.assert_allclose(result.points3d, body_points, atol=1e-6)


def test_point_unfixable_with_two_cameras_is_rejected(body_points):
    rig = ring_rig(2)
    pixels = project_all(rig, body_points)
    conf = np.ones(pixels.shape[:3])
    pixels[0, 0, 0] += 200.0
    result = triangulate_detailed(pixels, conf, rig)
    assert result.rejected[0, 0] and np.isnan(result.points3d[0, 0]).all() and result.confidence[0, 0] == 0
    assert np.isfinite(result.points3d[1:]).all()


def test_low_confidence_and_missing_views_are_ignored(rig, body_points):
    pixels = project_all(rig, body_points)
    conf = np.full(pixels.shape[:3], 0.9)
    pixels[0, :, 0] = [5000.0, -3000.0]
    conf[0, :, 0] = 0.1  # below min_confidence: must not count
    pixels[1, :, 1] = np.nan  # not detected
    conf[:3, :, 2] = 0.0  # only one camera left -> cannot triangulate
    result = triangulate_detailed(pixels, conf, rig, min_confidence=0.3)
    np.testing.assert_allclose(result.points3d[:, :2], body_points[:, :2], atol=1e-7)
    assert np.isnan(result.points3d[:, 2]).all() and np.isnan(result.errors[:, 2]).all()
    assert not result.used[0, :, 0].any() and not result.observed[1, :, 1].any()


def test_confidence_weights_pull_towards_trusted_views(rig, body_points):
    pixels = project_all(rig, body_points)
    noisy = pixels.copy()
    noisy[0] += 3.0  # a small, consistent offset in camera 1
    trusting = np.ones(pixels.shape[:3])
    distrusting = trusting.copy()
    distrusting[0] = 0.31
    p_trust, _ = triangulate(noisy, trusting, rig)
    p_distrust, _ = triangulate(noisy, distrusting, rig)
    err = lambda p: np.linalg.norm(p - body_points, axis=-1).mean()  # noqa: E731
    assert err(p_distrust) < err(p_trust)


@pytest.mark.parametrize(
    ("shape2d", "shape_conf", "n_cams"),
    [((4, 5, 25, 3), (4, 5, 25), 4), ((4, 5, 25, 2), (4, 5, 24), 4), ((4, 5, 25, 2), (4, 5, 25), 3),
     ((1, 5, 25, 2), (1, 5, 25), 1), ((5, 25, 2), (5, 25), 4)],
)  # fmt: skip
def test_wrong_shapes_are_input_errors(rig, shape2d, shape_conf, n_cams):
    cams = ring_rig(n_cams) if n_cams != 4 else rig
    with pytest.raises(InputError):
        triangulate(np.zeros(shape2d), np.ones(shape_conf), cams)


def test_nan_only_gives_nan(rig):
    points, errors = triangulate(np.full((4, 3, 25, 2), np.nan), np.ones((4, 3, 25)), rig)
    assert np.isnan(points).all() and np.isnan(errors).all()
