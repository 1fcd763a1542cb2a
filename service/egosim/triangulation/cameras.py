"""Calibrated cameras: OpenCV-style pinhole (or fisheye) intrinsics, distortion, and world->camera extrinsics.

Conventions (the same as OpenCV, Pose2Sim and Anipose): a world point X maps to camera coordinates
`Xc = R @ X + t` (R from the Rodrigues vector `rvec`), then to normalised image coordinates `(x, y) = Xc[:2] / Xc[2]`,
then through the lens distortion, then to pixels with `K`. Pixel (0, 0) is the centre of the top-left pixel,
x to the right, y down.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from egosim.errors import InputError

#: Fixed-point iterations used to invert the distortion; 20 brings the residual of typical lenses below 1e-9 px.
UNDISTORT_ITERATIONS = 20


def rodrigues(rvec: np.ndarray) -> np.ndarray:
    """Rotation matrix of an axis-angle vector (its direction is the axis, its norm the angle in radians)."""
    rvec = np.asarray(rvec, dtype=np.float64).reshape(3)
    theta = float(np.linalg.norm(rvec))
    if theta < 1e-12:
        return np.eye(3)
    k = rvec / theta
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(theta) * kx + (1.0 - np.cos(theta)) * (kx @ kx)


def rotation_to_rvec(rotation: np.ndarray) -> np.ndarray:
    """Axis-angle vector of a rotation matrix (inverse of `rodrigues`)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(rotation).as_rotvec()


@dataclass
class Camera:
    """One calibrated camera. `distortion` holds OpenCV coefficients (k1, k2, p1, p2[, k3]) or, for
    `model="fisheye"`, (k1, k2, k3, k4) of the equidistant model."""

    name: str
    K: np.ndarray  # (3, 3) intrinsics in pixels
    R: np.ndarray  # (3, 3) world -> camera rotation
    t: np.ndarray  # (3,) world -> camera translation, metres
    distortion: np.ndarray = field(default_factory=lambda: np.zeros(5))
    size: tuple[float, float] | None = None  # (width, height) in pixels
    model: str = "pinhole"

    def __post_init__(self) -> None:
        self.K = _finite(self.K, (3, 3), self.name, "intrinsic matrix K")
        self.R = _finite(self.R, (3, 3), self.name, "rotation")
        self.t = _finite(self.t, (3,), self.name, "translation")
        dist = np.asarray(self.distortion, dtype=np.float64).reshape(-1)
        if self.model not in ("pinhole", "fisheye"):
            raise InputError(f"camera {self.name}: unknown lens model {self.model!r}; use 'pinhole' or 'fisheye'")
        allowed = (0, 4) if self.model == "fisheye" else (0, 4, 5)
        if dist.size not in allowed or not np.isfinite(dist).all():
            raise InputError(
                f"camera {self.name}: {dist.size} distortion coefficients; give (k1, k2, p1, p2[, k3]) "
                "for pinhole or (k1, k2, k3, k4) for fisheye"
            )
        self.distortion = np.pad(dist, (0, (4 if self.model == "fisheye" else 5) - dist.size))
        if abs(self.K[2, 2]) < 1e-12 or self.K[0, 0] <= 0 or self.K[1, 1] <= 0:
            raise InputError(f"camera {self.name}: K must have positive focal lengths and K[2,2] = 1")
        self.K = self.K / self.K[2, 2]
        if not np.allclose(self.R @ self.R.T, np.eye(3), atol=1e-5) or np.linalg.det(self.R) < 0:
            raise InputError(f"camera {self.name}: the rotation is not a proper rotation matrix; check the calibration")

    @classmethod
    def from_rvec(cls, name: str, K, rvec, tvec, distortion=(), size=None, model: str = "pinhole") -> Camera:
        rvec = _finite(rvec, (3,), name, "rotation vector")
        return cls(name=name, K=K, R=rodrigues(rvec), t=tvec, distortion=distortion, size=size, model=model)

    @classmethod
    def looking_at(
        cls,
        name: str,
        position,
        target,
        *,
        focal_px: float = 1000.0,
        size=(1280, 720),
        up=(0.0, 0.0, 1.0),
        distortion=(),
        model: str = "pinhole",
    ) -> Camera:
        """A camera at `position` aimed at `target`, image up along `up` (for synthetic rigs and tests)."""
        position, target, up = (np.asarray(v, dtype=np.float64) for v in (position, target, up))
        forward = target - position
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, up)
        if np.linalg.norm(right) < 1e-9:
            raise InputError(f"camera {name}: `up` is parallel to the viewing direction; pick another up vector")
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)
        rotation = np.stack([right, down, forward])  # rows: camera x, y, z axes in world coordinates
        w, h = size
        K = np.array([[focal_px, 0.0, (w - 1) / 2], [0.0, focal_px, (h - 1) / 2], [0.0, 0.0, 1.0]])
        return cls(name, K, rotation, -rotation @ position, distortion, (float(w), float(h)), model)

    @property
    def rvec(self) -> np.ndarray:
        return rotation_to_rvec(self.R)

    @property
    def P(self) -> np.ndarray:
        """(3, 4) pinhole projection matrix K [R | t] (distortion not included)."""
        return self.K @ np.hstack([self.R, self.t[:, None]])

    @property
    def center(self) -> np.ndarray:
        """Camera centre in world coordinates."""
        return -self.R.T @ self.t

    def transformed(self, rotation: np.ndarray, scale: float = 1.0) -> Camera:
        """The same camera for world coordinates changed by X' = scale * rotation @ X."""
        r_new = self.R @ rotation.T
        return Camera(self.name, self.K, r_new, self.t * scale, self.distortion, self.size, self.model)

    # --- projection -------------------------------------------------------------------------------------------
    def project(self, points: np.ndarray) -> np.ndarray:
        """World points (..., 3) -> distorted pixels (..., 2); points behind the camera give NaN."""
        points = np.asarray(points, dtype=np.float64)
        cam = points @ self.R.T + self.t
        z = cam[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = cam[..., :2] / np.where(z > 1e-9, z, np.nan)[..., None]
        return self.normalized_to_pixels(self.distort(xy))

    def normalized_to_pixels(self, xy: np.ndarray) -> np.ndarray:
        k = self.K
        u = k[0, 0] * xy[..., 0] + k[0, 1] * xy[..., 1] + k[0, 2]
        v = k[1, 1] * xy[..., 1] + k[1, 2]
        return np.stack([u, v], axis=-1)

    def pixels_to_normalized(self, uv: np.ndarray) -> np.ndarray:
        k = self.K
        y = (uv[..., 1] - k[1, 2]) / k[1, 1]
        x = (uv[..., 0] - k[0, 2] - k[0, 1] * y) / k[0, 0]
        return np.stack([x, y], axis=-1)

    def distort(self, xy: np.ndarray) -> np.ndarray:
        """Ideal normalised coordinates -> distorted normalised coordinates."""
        if not self.distortion.any():
            return xy
        if self.model == "fisheye":
            return _fisheye_distort(xy, self.distortion)
        k1, k2, p1, p2, k3 = self.distortion
        x, y = xy[..., 0], xy[..., 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        return np.stack([xd, yd], axis=-1)

    def undistort(self, xy_distorted: np.ndarray, iterations: int = UNDISTORT_ITERATIONS) -> np.ndarray:
        """Invert `distort` by fixed-point iteration (what OpenCV's undistortPoints does), vectorised."""
        if not self.distortion.any():
            return xy_distorted
        if self.model == "fisheye":
            return _fisheye_undistort(xy_distorted, self.distortion, iterations)
        k1, k2, p1, p2, k3 = self.distortion
        xd, yd = xy_distorted[..., 0], xy_distorted[..., 1]
        x, y = xd.copy(), yd.copy()
        for _ in range(iterations):
            r2 = x * x + y * y
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
            dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
            x = (xd - dx) / radial
            y = (yd - dy) / radial
        return np.stack([x, y], axis=-1)

    def undistort_pixels(self, uv: np.ndarray) -> np.ndarray:
        """Distorted pixels -> the pixels an ideal (distortion-free) camera with the same K would see."""
        if not self.distortion.any():
            return np.asarray(uv, dtype=np.float64)
        return self.normalized_to_pixels(self.undistort(self.pixels_to_normalized(uv)))


def _fisheye_distort(xy: np.ndarray, k: np.ndarray) -> np.ndarray:
    r = np.hypot(xy[..., 0], xy[..., 1])
    theta = np.arctan(r)
    t2 = theta * theta
    theta_d = theta * (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(r > 1e-12, theta_d / r, 1.0)
    return xy * scale[..., None]


def _fisheye_undistort(xy_d: np.ndarray, k: np.ndarray, iterations: int) -> np.ndarray:
    theta_d = np.hypot(xy_d[..., 0], xy_d[..., 1])
    theta = theta_d.copy()
    for _ in range(iterations):
        t2 = theta * theta
        theta = theta_d / (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(theta_d > 1e-12, np.tan(theta) / theta_d, 1.0)
    return xy_d * scale[..., None]


def _finite(value, shape: tuple[int, ...], camera: str, what: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"camera {camera}: {what} is not numeric ({exc}); check the calibration file") from exc
    if arr.size != int(np.prod(shape)):
        raise InputError(f"camera {camera}: {what} has shape {arr.shape}, expected {shape}; check the calibration file")
    arr = arr.reshape(shape)
    if not np.isfinite(arr).all():
        raise InputError(f"camera {camera}: {what} contains NaN or infinity; check the calibration file")
    return arr
