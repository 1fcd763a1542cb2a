"""Property-based tests (hypothesis): random calibrated rigs and points round-trip through triangulation."""

import numpy as np
from egosim.triangulation import Camera, triangulate
from egosim.triangulation.synthetic import project_all
from hypothesis import assume, given, settings
from hypothesis import strategies as st

unit = st.floats(-1.0, 1.0, allow_nan=False)
lens = st.tuples(st.floats(-0.2, 0.2), st.floats(-0.05, 0.05), st.floats(-0.002, 0.002), st.floats(-0.002, 0.002),
                 st.floats(-0.01, 0.01))  # fmt: skip


@st.composite
def rigs(draw, min_cameras=2, max_cameras=6):
    n = draw(st.integers(min_cameras, max_cameras))
    target = np.array(draw(st.tuples(unit, unit, st.floats(0.0, 1.5))))
    cams, dirs = [], []
    for i in range(n):
        azimuth, elevation = draw(st.floats(0, 2 * np.pi)), draw(st.floats(-0.3, 1.2))  # radians
        d = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
        dist = draw(st.floats(2.0, 6.0))
        up = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.95 else np.array([1.0, 0.0, 0.0])
        cams.append(Camera.looking_at(f"c{i}", target + dist * d, target, focal_px=draw(st.floats(500, 2500)),
                                      size=(1920, 1080), up=up, distortion=draw(lens)))  # fmt: skip
        dirs.append(d)
    dirs = np.array(dirs)
    widest = np.degrees(np.arccos(np.clip((dirs @ dirs.T).min(), -1, 1)))
    assume(widest > 25.0)  # some baseline: nearly parallel rays make any triangulation ill-conditioned
    return cams, target


@settings(max_examples=60, deadline=None)
@given(rig=rigs(), seed=st.integers(0, 2**31 - 1), n_points=st.integers(1, 30))
def test_random_rig_round_trip(rig, seed, n_points):
    cams, target = rig
    rng = np.random.default_rng(seed)
    points = target + rng.uniform(-0.5, 0.5, size=(1, n_points, 3))
    scale = rng.uniform(0.5, 2.0)  # any world scale works noise-free
    cams = [c.transformed(np.eye(3), scale) for c in cams]
    points = points * scale
    pixels = project_all(cams, points)
    conf = rng.uniform(0.3, 1.0, size=pixels.shape[:3])
    out, errors = triangulate(pixels, conf, cams)
    np.testing.assert_allclose(out, points, atol=1e-6)
    assert np.nanmax(errors) < 1e-3


@settings(max_examples=40, deadline=None)
@given(rig=rigs(min_cameras=3), seed=st.integers(0, 2**31 - 1), rotvec=st.tuples(unit, unit, unit))
def test_camera_order_and_world_rotation_do_not_matter(rig, seed, rotvec):
    """Exact invariances of the weighted DLT even with noisy detections (a change of scale is not one: the
    algebraic error it minimises is not scale invariant, so scale is only checked noise-free, by the round trip)."""
    from scipy.spatial.transform import Rotation

    cams, target = rig
    rng = np.random.default_rng(seed)
    points = target + rng.uniform(-0.5, 0.5, size=(2, 6, 3))
    pixels = project_all(cams, points) + rng.normal(0.0, 1.0, size=(len(cams), 2, 6, 2))  # noisy detections
    conf = rng.uniform(0.4, 1.0, size=pixels.shape[:3])
    base, base_err = triangulate(pixels, conf, cams, max_reprojection_px=1e6)
    order = rng.permutation(len(cams))
    shuffled, _ = triangulate(pixels[order], conf[order], [cams[i] for i in order], max_reprojection_px=1e6)
    np.testing.assert_allclose(shuffled, base, atol=1e-7)
    q = Rotation.from_rotvec(rotvec).as_matrix()
    moved, moved_err = triangulate(pixels, conf, [c.transformed(q) for c in cams], max_reprojection_px=1e6)
    np.testing.assert_allclose(moved, base @ q.T, atol=1e-7)
    np.testing.assert_allclose(moved_err, base_err, atol=1e-5)


@settings(max_examples=60, deadline=None)
@given(dist=lens, xs=st.lists(st.tuples(st.floats(-0.45, 0.45), st.floats(-0.45, 0.45)), min_size=1, max_size=20))
def test_undistortion_inverts_distortion(dist, xs):
    cam = Camera("c", [[1000, 0, 960], [0, 1000, 540], [0, 0, 1]], np.eye(3), [0, 0, 0], distortion=dist)
    xy = np.array(xs)
    np.testing.assert_allclose(cam.undistort(cam.distort(xy)), xy, atol=1e-8)
