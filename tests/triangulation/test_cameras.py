import numpy as np
import pytest
from egosim.errors import InputError
from egosim.triangulation import Camera, rodrigues
from egosim.triangulation.cameras import rotation_to_rvec
from scipy.spatial.transform import Rotation


def test_rodrigues_matches_scipy():
    rng = np.random.default_rng(3)
    for rvec in rng.normal(size=(20, 3)):
        np.testing.assert_allclose(rodrigues(rvec), Rotation.from_rotvec(rvec).as_matrix(), atol=1e-12)
        np.testing.assert_allclose(rotation_to_rvec(rodrigues(rvec)), Rotation.from_rotvec(rvec).as_rotvec(), atol=1e-9)
    np.testing.assert_allclose(rodrigues([0, 0, 0]), np.eye(3))


def test_projection_of_known_point():
    cam = Camera("c", [[1000, 0, 640], [0, 1000, 360], [0, 0, 1]], np.eye(3), [0, 0, 0])
    np.testing.assert_allclose(cam.project(np.array([0.1, -0.2, 2.0])), [690.0, 260.0])
    assert np.isnan(cam.project(np.array([0.0, 0.0, -1.0]))).all()  # behind the camera


def test_opencv_distortion_formula_by_hand():
    k1, k2, p1, p2, k3 = 0.1, -0.05, 0.002, -0.001, 0.01
    cam = Camera("c", np.eye(3), np.eye(3), [0, 0, 0], distortion=[k1, k2, p1, p2, k3])
    x, y = 0.3, -0.2
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    expected = [
        x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
        y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y,
    ]
    np.testing.assert_allclose(cam.distort(np.array([x, y])), expected, rtol=1e-12)


@pytest.mark.parametrize(
    ("model", "dist"),
    [
        ("pinhole", [-0.25, 0.08, 0.001, -0.002, -0.01]),
        ("pinhole", [0.05, -0.01, 0, 0]),
        ("fisheye", [0.02, -0.01, 0.003, -0.001]),
    ],
)
def test_undistort_inverts_distort(model, dist):
    cam = Camera("c", [[900, 0, 640], [0, 905, 360], [0, 0, 1]], np.eye(3), [0, 0, 0], distortion=dist, model=model)
    grid = np.stack(np.meshgrid(np.linspace(-0.6, 0.6, 9), np.linspace(-0.4, 0.4, 7)), axis=-1)
    np.testing.assert_allclose(cam.undistort(cam.distort(grid)), grid, atol=1e-9)
    pixels = cam.normalized_to_pixels(cam.distort(grid))
    np.testing.assert_allclose(cam.undistort_pixels(pixels), cam.normalized_to_pixels(grid), atol=1e-6)


def test_looking_at_centres_the_target():
    cam = Camera.looking_at("c", [3, 0, 1.5], [0, 0, 1], size=(1281, 721))
    np.testing.assert_allclose(cam.project(np.array([0.0, 0.0, 1.0])), [640, 360], atol=1e-9)
    above = cam.project(np.array([0.0, 0.0, 1.5]))
    assert above[1] < 360  # up in the world is up in the image
    np.testing.assert_allclose(cam.center, [3, 0, 1.5], atol=1e-12)


def test_world_change_keeps_the_image():
    cam = Camera.looking_at("c", [2, 1, 1], [0, 0, 0.5], distortion=[0.1, 0, 0, 0, 0])
    q = Rotation.from_rotvec([0.3, -0.2, 1.0]).as_matrix()
    moved = cam.transformed(q, scale=2.0)
    pts = np.array([[0.1, 0.2, 0.6], [-0.3, 0.1, 0.9]])
    np.testing.assert_allclose(moved.project(2.0 * pts @ q.T), cam.project(pts), atol=1e-9)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"K": np.full((3, 3), np.nan)},
        {"K": np.eye(2)},
        {"R": np.diag([1.0, 1.0, -1.0])},
        {"R": np.ones((3, 3))},
        {"t": [0, 0]},
        {"distortion": [0.1, 0.2, 0.3]},
        {"model": "omnidirectional"},
    ],
)
def test_bad_cameras_are_input_errors(kwargs):
    args = {"name": "c", "K": np.eye(3), "R": np.eye(3), "t": np.zeros(3)} | kwargs
    with pytest.raises(InputError):
        Camera(**args)
