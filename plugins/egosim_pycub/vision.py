"""Headless binocular eye cameras from pyCub's `*_eye_pupil` links (TinyRenderer or EGL), gaze fixation, anaglyph.

pyCub's own eye view needs its Open3D window; headless we render with `getCameraImage`: the camera sits 3.5 cm
in front of the pupil link origin (the pupil mesh is 3 cm in front of it) and looks along the pupil's gaze axis,
with the head's up as the image up.

Renderers: PyBullet's CPU TinyRenderer, whose cost grows with the scene's triangle count (hence the simplified
visual meshes, see `meshes`), or PyBullet's EGL renderer plugin (OpenGL). Without a GPU, EGL runs on Mesa's
llvmpipe software rasteriser, about 3x slower than TinyRenderer on the same meshes, so TinyRenderer is the default.
"""

from __future__ import annotations

import importlib.util

import numpy as np
from egosim.annotation.view import hand_in_view

from .analytic import subproblem1, subproblem2
from .bodymap import HAND_RADIUS_M, HAND_TIPS, LIMB_LINKS

EYES = ("l_eye_pupil", "r_eye_pupil")
PUPIL_OFFSET = 0.035  # metres in front of the pupil link origin


RENDERERS = ("tiny", "egl")


def load_renderer(pb, client: int, choice: str) -> tuple[int, int | None, str | None]:
    """(getCameraImage renderer, EGL plugin id or None, warning or None) for `choice` in RENDERERS.

    "egl" loads PyBullet's eglRenderer plugin into this client; when that fails it falls back to TinyRenderer
    and says why in the warning (the replay puts it in the report)."""
    if choice != "egl":
        return pb.ER_TINY_RENDERER, None, None
    spec = importlib.util.find_spec("eglRenderer")
    if spec is None or spec.origin is None:
        return pb.ER_TINY_RENDERER, None, "EGL renderer plugin not found in this PyBullet build; used TinyRenderer"
    try:
        plugin = pb.loadPlugin(spec.origin, "_eglRendererPlugin", physicsClientId=client)
    except pb.error as exc:  # e.g. no EGL library on the machine
        return pb.ER_TINY_RENDERER, None, f"EGL renderer plugin failed to load ({exc}); used TinyRenderer"
    if plugin < 0:
        return pb.ER_TINY_RENDERER, None, "EGL renderer plugin failed to load (no EGL display); used TinyRenderer"
    return pb.ER_BULLET_HARDWARE_OPENGL, plugin, None


def _rotation(pb, quat) -> np.ndarray:
    return np.array(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)


class EyeCameras:
    """Renders both eyes of a PyBullet robot; `fixate(target)` turns eyes_tilt and the two pans towards a point."""

    def __init__(self, pb, client: int, robot: int, link_index: dict[str, int], joint_index: dict[str, int],
                 width: int, height: int, fov_deg: float, limits: dict[str, tuple[float, float]],
                 renderer: int | None = None) -> None:  # fmt: skip
        self.pb, self.client, self.robot = pb, client, robot
        self.renderer = pb.ER_TINY_RENDERER if renderer is None else renderer
        self.links = [link_index[e] for e in EYES]
        self.joint_index = joint_index
        self.width, self.height, self.fov_deg = width, height, float(fov_deg)
        self.projection = pb.computeProjectionMatrixFOV(fov_deg, width / height, 0.01, 5.0, physicsClientId=client)
        self.limits = limits
        # Gaze and up axes in the pupil's own frame, read at the current (zero) pose: forward = root -x, up = root z.
        rot = _rotation(pb, pb.getLinkState(robot, self.links[0], physicsClientId=client)[5])
        base = _rotation(pb, pb.getBasePositionAndOrientation(robot, physicsClientId=client)[1])
        self.gaze_local = rot.T @ (base @ np.array([-1.0, 0.0, 0.0]))
        self.up_local = rot.T @ (base @ np.array([0.0, 0.0, 1.0]))

    def _pose(self, eye: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        state = self.pb.getLinkState(
            self.robot, self.links[eye], computeForwardKinematics=1, physicsClientId=self.client
        )
        rot = _rotation(self.pb, state[5])
        return np.array(state[4]), rot @ self.gaze_local, rot @ self.up_local

    def camera(self, eye: int) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation of one eye's camera as `render`'s view matrix places it: the columns are
        image right, image up and backwards (OpenGL's lookAt; the camera looks along its −z)."""
        origin, gaze, up = self._pose(eye)
        forward = gaze / np.linalg.norm(gaze)
        right = np.cross(forward, up)
        right /= np.linalg.norm(right)
        return origin + PUPIL_OFFSET * gaze, np.column_stack([right, np.cross(right, forward), -forward])

    def render(self, eye: int, segmentation: bool = False):
        """RGB (H, W, 3) uint8 of one eye; with `segmentation` also the (H, W) PyBullet object/link mask."""
        pb = self.pb
        cam, rot = self.camera(eye)
        view = pb.computeViewMatrix(
            cam.tolist(), (cam - rot[:, 2]).tolist(), rot[:, 1].tolist(), physicsClientId=self.client
        )
        flags = pb.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX if segmentation else pb.ER_NO_SEGMENTATION_MASK
        _, _, rgba, _, seg = pb.getCameraImage(
            self.width, self.height, view, self.projection, renderer=self.renderer, flags=flags,
            physicsClientId=self.client,
        )  # fmt: skip
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(self.height, self.width, 4)[..., :3].copy()
        if segmentation:
            return rgb, np.asarray(seg).reshape(self.height, self.width)
        return rgb

    def _set(self, joint: str, value: float) -> float:
        lo, hi = self.limits[joint]
        value = float(np.clip(value, lo, hi))
        self.pb.resetJointState(self.robot, self.joint_index[joint], value, physicsClientId=self.client)
        return value

    def _angle(self, joint: str) -> float:
        return self.pb.getJointState(self.robot, self.joint_index[joint], physicsClientId=self.client)[0]

    def _axis(self, joint: str) -> np.ndarray:
        info = self.pb.getJointInfo(self.robot, self.joint_index[joint], physicsClientId=self.client)
        state = self.pb.getLinkState(
            self.robot, self.joint_index[joint], computeForwardKinematics=1, physicsClientId=self.client
        )
        return _rotation(self.pb, state[5]) @ np.array(info[13])  # joint axis in the child link frame

    def fixate(self, target: np.ndarray, iterations: int = 2) -> dict[str, float]:
        """Turn eyes_tilt (shared) and each pan so both gazes pass through `target` (world), within limits."""
        for _ in range(iterations):
            origin, gaze, _ = self._pose(0)
            want = target - (origin + PUPIL_OFFSET * gaze)
            want /= max(np.linalg.norm(want), 1e-9)
            tilt_axis, pan_axis = self._axis("eyes_tilt"), self._axis("l_eye_pan_joint")
            d_tilt, d_pan = min(subproblem2(tilt_axis, pan_axis, gaze, want), key=lambda s: abs(s[0]) + abs(s[1]))
            self._set("eyes_tilt", self._angle("eyes_tilt") + d_tilt)
            self._set("l_eye_pan_joint", self._angle("l_eye_pan_joint") + d_pan)
            origin, gaze, _ = self._pose(1)
            want = target - (origin + PUPIL_OFFSET * gaze)
            want /= max(np.linalg.norm(want), 1e-9)
            d_pan = subproblem1(self._axis("r_eye_pan_joint"), gaze, want)
            self._set("r_eye_pan_joint", self._angle("r_eye_pan_joint") + d_pan)
        return {j: self._angle(j) for j in ("eyes_tilt", "l_eye_pan_joint", "r_eye_pan_joint")}


def anaglyph(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Red-cyan anaglyph: red from the left eye, green and blue from the right eye."""
    out = right.copy()
    out[..., 0] = left[..., 0]
    return out


class HandViews:
    """Where each eye sees each hand (``/vision/hands``, CONTRACT §8), every frame, without rendering.

    The hand is a sphere of `bodymap.HAND_RADIUS_M` halfway from the wrist (hand link origin) to the mean of the
    four fingertips, projected with the eye cameras' own pose and field of view (`EyeCameras.camera`). A hand in
    view is occluded when the first thing a ray from the eye to its centre hits is neither that hand nor its
    fingers (nothing hit: not occluded; only collision shapes block rays, as for the skin). Rays are cast only for
    hands in view (a hand out of view is not occluded, as MIMo reports it): a ray that crosses the robot's convex
    decompositions costs ~0.5 ms.
    """

    def __init__(self, pb, client: int, robot: int, link_index: dict[str, int], cams: EyeCameras) -> None:
        self.pb, self.client, self.robot, self.cams = pb, client, robot, cams
        self.hands = ("LH", "RH")
        self.query = []  # per hand: link indices [hand, tips...]
        self.own: list[set[int]] = []
        for limb, s in zip(self.hands, ("l", "r")):
            self.query.append([link_index[f"{s}_hand"]] + [link_index[f"{s}_hand_{t}"] for t in HAND_TIPS])
            self.own.append({link_index[n] for n in LIMB_LINKS[limb] if n in link_index})

    def centres(self) -> np.ndarray:
        """(2, 3) world hand centres, LH then RH."""
        links = [i for q in self.query for i in q]
        states = self.pb.getLinkStates(self.robot, links, computeForwardKinematics=1, physicsClientId=self.client)
        points = np.array([s[4] for s in states]).reshape(len(self.query), -1, 3)
        return 0.5 * (points[:, 0] + points[:, 1:].mean(axis=1))

    def compute(self) -> dict:
        cams = self.cams
        centres = self.centres()
        out: dict[str, dict] = {}
        rays = []  # (eye name, hand index, eye position) of the hands in view
        for e, name in enumerate(("left", "right")):
            pos, rot = cams.camera(e)
            out[name] = {}
            for h, hand in enumerate(self.hands):
                view = hand_in_view(pos, rot, cams.fov_deg, cams.width, cams.height, centres[h], HAND_RADIUS_M)
                view["occluded"] = False
                out[name][hand] = view
                if view["in_view"]:
                    rays.append((name, h, pos))
        if rays:
            hits = self.pb.rayTestBatch(
                [p for *_, p in rays], [centres[h] for _, h, _ in rays], physicsClientId=self.client
            )
            for (name, h, _), (body, link, *_) in zip(rays, hits):
                own = body == self.robot and link in self.own[h]
                out[name][self.hands[h]]["occluded"] = bool(body >= 0 and not own)
        return {"eyes": out}
