"""Headless binocular eye cameras from pyCub's `*_eye_pupil` links (MuJoCo, TinyRenderer or EGL), gaze fixation,
anaglyph.

pyCub's own eye view needs its Open3D window; headless we render offscreen: the camera sits 3.5 cm in front of the
pupil link origin (the pupil mesh is 3 cm in front of it) and looks along the pupil's gaze axis, with the head's up
as the image up.

Renderers (`vision_renderer`):

* "mujoco" (default): `MujocoEyes`, a MuJoCo scene built once from the same URDF visual meshes and colours (one
  mocap body per link, the floor as a box), posed from PyBullet's link frames before each image and drawn by
  MuJoCo's OpenGL renderer (EGL; Mesa's llvmpipe without a GPU) into a buffer of the eye's size, without shadows,
  reflections or multisampling. About 2.5x cheaper per image than TinyRenderer on the same meshes and culling.
* "tiny": PyBullet's CPU TinyRenderer (`getCameraImage`), whose cost grows with the scene's triangle count (hence
  the simplified visual meshes, see `meshes`).
* "egl": PyBullet's EGL renderer plugin; without a GPU it is ~3x slower than TinyRenderer.
"""

from __future__ import annotations

import importlib.util
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from egosim.annotation.view import hand_in_view
from egosim.world import World, mjcf_fragments

from .analytic import subproblem1, subproblem2
from .bodymap import HAND_RADIUS_M, HAND_TIPS, LIMB_LINKS

EYES = ("l_eye_pupil", "r_eye_pupil")
PUPIL_OFFSET = 0.035  # metres in front of the pupil link origin


RENDERERS = ("mujoco", "tiny", "egl")


def load_renderer(pb, client: int, choice: str) -> tuple[int, int | None, str | None]:
    """(getCameraImage renderer, EGL plugin id or None, warning or None) for `choice` in RENDERERS.

    "egl" loads PyBullet's eglRenderer plugin into this client; when that fails it falls back to TinyRenderer
    and says why in the warning (the replay puts it in the report). "mujoco" renders outside PyBullet
    (`MujocoEyes`); TinyRenderer is its fallback."""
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


NEAR, FAR = 0.01, 5.0  # the eye cameras' clipping planes (metres)

_CORNERS = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=float)


def _quat_matrices(quat_xyzw: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices of (N, 4) unit quaternions x y z w."""
    x, y, z, w = quat_xyzw.T
    return np.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
        2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
        2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
    ], axis=-1).reshape(-1, 3, 3)  # fmt: skip


def _obj_vertices(path: Path) -> np.ndarray:
    text = path.read_text()
    rows = [line[2:] for line in text.splitlines() if line.startswith("v ")]
    return np.array(" ".join(rows).split(), dtype=float).reshape(-1, 3) if rows else np.zeros((0, 3))


def visual_boxes(urdf: Path, link_index: dict[str, int]) -> tuple[list[int], np.ndarray]:
    """(link indices, (L, 8, 3) corners of each link's visual-mesh bounding box in its URDF link frame).

    Read from the URDF the replay loaded (absolute mesh paths): `<visual><origin>` and the mesh's vertices times
    its scale. Links without a mesh visual are left out (they are never culled)."""
    from scipy.spatial.transform import Rotation

    links, boxes = [], []
    for link in ET.parse(urdf).getroot().iter("link"):
        name = link.get("name")
        if name not in link_index:
            continue
        corners = []
        for vis in link.findall("visual"):
            mesh = vis.find("geometry/mesh")
            if mesh is None:
                corners = []
                break
            v = _obj_vertices(Path(mesh.get("filename", "")))
            if not len(v):
                continue
            v = v * np.array([float(x) for x in mesh.get("scale", "1 1 1").split()])
            origin = vis.find("origin")
            xyz = np.array([float(x) for x in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()])
            rpy = [float(x) for x in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()]
            v = v @ Rotation.from_euler("xyz", rpy).as_matrix().T + xyz
            lo, hi = v.min(axis=0), v.max(axis=0)
            corners.append(lo + _CORNERS * (hi - lo))
        if corners:
            c = np.vstack(corners)
            lo, hi = c.min(axis=0), c.max(axis=0)
            links.append(link_index[name])
            boxes.append(lo + _CORNERS * (hi - lo))
    return links, np.array(boxes).reshape(-1, 8, 3)


class FrustumCuller:
    """Hides, before each eye image, the robot links whose visual box lies wholly outside that eye's view.

    TinyRenderer transforms every triangle of every visible shape, in view or not (its cost grows with the scene's
    triangle count, not the pixels), and skips shapes whose colour has alpha 0. A link whose 8 box corners are all
    outside one plane of the view frustum (near, far or a side) cannot put a pixel into the image, so setting its
    alpha to 0 for that image leaves the image (and its segmentation) unchanged. Only links whose visibility
    changes since the last image are touched (`changeVisualShape`, ~20 µs each).
    """

    def __init__(self, pb, client: int, robot: int, links: list[int], boxes: np.ndarray) -> None:
        self.pb, self.client, self.robot = pb, client, robot
        self.links, self.boxes = list(links), np.asarray(boxes, dtype=float)
        self.base = [i for i, link in enumerate(self.links) if link < 0]
        self.others = [i for i, link in enumerate(self.links) if link >= 0]
        info = pb.getDynamicsInfo(robot, -1, physicsClientId=client)
        # base pose = its inertial frame; the URDF link frame is that frame times the inverse local inertial frame
        self._base_inertial = pb.invertTransform(info[3], info[4])
        self.rgba: dict[int, list[float]] = {}
        for shape in pb.getVisualShapeData(robot, physicsClientId=client):
            if shape[0] == robot:
                self.rgba.setdefault(shape[1], list(shape[7]))
        self.shown = np.ones(len(self.links), dtype=bool)
        self.hidden_images = 0

    def link_frames(self) -> tuple[np.ndarray, np.ndarray]:
        """(L, 3) positions and (L, 3, 3) rotations of the culled links' URDF frames, world."""
        pos, quat = self.link_poses()
        return pos, _quat_matrices(quat)

    def link_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """(L, 3) positions and (L, 4) quaternions x y z w of the culled links' URDF frames, world."""
        pb, c = self.pb, self.client
        pos = np.zeros((len(self.links), 3))
        quat = np.zeros((len(self.links), 4))
        quat[:, 3] = 1.0
        if self.others:
            states = pb.getLinkStates(self.robot, [self.links[i] for i in self.others], computeForwardKinematics=1,
                                      physicsClientId=c)  # fmt: skip
            pos[self.others] = [s[4] for s in states]
            quat[self.others] = [s[5] for s in states]
        if self.base:
            p, q = pb.getBasePositionAndOrientation(self.robot, physicsClientId=c)
            p, q = pb.multiplyTransforms(p, q, *self._base_inertial)
            pos[self.base], quat[self.base] = p, q
        return pos, quat

    def visible(self, cam: np.ndarray, rot: np.ndarray, tan_x: float, tan_y: float,
                frames: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:  # fmt: skip
        """(L,) whether each link's box may reach the view of a camera at `cam` with axes `rot` (see `camera`);
        `frames`: `link_frames()` when the caller has them already."""
        tan_x, tan_y = 1.05 * tan_x, 1.05 * tan_y  # a margin: culling must never remove a visible pixel
        pos, rots = self.link_frames() if frames is None else frames
        world = np.einsum("lij,lkj->lki", rots, self.boxes) + pos[:, None, :]  # (L, 8, 3)
        local = (world - cam) @ rot  # right, up, backwards
        x, y, d = local[..., 0], local[..., 1], -local[..., 2]
        outside = (
            (d < NEAR - 0.005).all(axis=1) | (d > FAR + 0.005).all(axis=1)
            | (x > d * tan_x).all(axis=1) | (x < -d * tan_x).all(axis=1)
            | (y > d * tan_y).all(axis=1) | (y < -d * tan_y).all(axis=1)
        )  # fmt: skip
        return ~outside

    def apply(self, show: np.ndarray) -> None:
        pb, c = self.pb, self.client
        for i in np.flatnonzero(show != self.shown):
            link = self.links[i]
            rgba = self.rgba.get(link, [1.0, 1.0, 1.0, 1.0])
            pb.changeVisualShape(self.robot, link, rgbaColor=rgba if show[i] else [*rgba[:3], 0.0],
                                 physicsClientId=c)  # fmt: skip
        self.shown = show.copy()
        self.hidden_images += int((~show).sum())

    def restore(self) -> None:
        self.apply(np.ones(len(self.links), dtype=bool))


def link_visuals(urdf: Path, links: list[int], link_index: dict[str, int]) -> list[list[dict]]:
    """Per link of `links` (link indices), its `<visual>` meshes in the URDF the replay loaded: mesh file, scale,
    origin (xyz, rpy) and colour."""
    by_index = {i: name for name, i in link_index.items()}
    nodes = {link.get("name"): link for link in ET.parse(urdf).getroot().iter("link")}
    out = []
    for index in links:
        visuals = []
        for vis in nodes[by_index[index]].findall("visual"):
            mesh = vis.find("geometry/mesh")
            if mesh is None:
                continue
            origin = vis.find("origin")
            colour = vis.find("material/color")
            visuals.append({
                "file": mesh.get("filename", ""),
                "scale": [float(x) for x in mesh.get("scale", "1 1 1").split()],
                "xyz": [float(x) for x in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()],
                "rpy": [float(x) for x in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()],
                "rgba": [float(x) for x in (colour.get("rgba") if colour is not None else "1 1 1 1").split()],
            })  # fmt: skip
        out.append(visuals)
    return out


FLOOR_RGBA = (0.55, 0.55, 0.6, 1.0)  # the replay's floor box (`Replayer._add_floor`)
FLOOR_HALF = (5.0, 5.0, 0.01)
_HIDDEN_GROUP = 5  # geom group of links culled for the current image (not drawn)


class MujocoEyes:
    """The eyes' scene as a MuJoCo model, built once from the replay's URDF; renders one eye image per call.

    Every link with visual meshes (`links`, link indices, as `FrustumCuller` lists them) becomes a mocap body
    holding its meshes at their `<visual><origin>`, with the URDF colours; the floor is a box like the replay's.
    Before each image the bodies take the link frames PyBullet computed (`render`'s `frames`), so the image is
    the simulated robot's own view of its body and the floor; with a `world` (`egosim.world`: crib, room, mobile)
    that scene is drawn around the robot instead of the floor box. Links `show` marks out of view are moved to a geom
    group that is not drawn. The scene is lit by a headlight and a light from above; no shadows, reflections,
    skybox or multisampling (software GL spends most of its time on them). The background is white, as
    TinyRenderer's. The segmentation mask uses PyBullet's encoding (body + ((link + 1) << 24), −1 for nothing).
    """

    def __init__(self, urdf: Path, links: list[int], link_index: dict[str, int], robot: int, width: int,
                 height: int, fov_deg: float, world: World | None = None) -> None:  # fmt: skip
        """`world`: the scene around the robot (`egosim.world`); with one, its mattress (or room floor) stands for
        the floor box, which is then not drawn."""
        from egosim.rendering import choose_mujoco_gl
        from scipy.spatial.transform import Rotation

        choose_mujoco_gl()  # before MuJoCo's first import (the CLI and the registry have done it already)
        import mujoco
        from mujoco.rendering.classic import gl_context

        backend = getattr(gl_context, "GLContext", None)
        if backend is None or (backend.__module__.endswith("glfw") and not os.environ.get("DISPLAY")):
            # GLFW without a display aborts the process instead of raising: refused before trying
            raise RuntimeError(f"no offscreen OpenGL backend for MuJoCo (MUJOCO_GL={os.environ.get('MUJOCO_GL')})")
        self.mujoco = mujoco
        self.renderer = None
        self.links, self.robot = list(links), robot
        self.width, self.height, self.fov_deg = int(width), int(height), float(fov_deg)
        assets, bodies, owner = [], [], []
        meshes: dict[tuple[str, tuple[float, ...]], str] = {}
        for k, visuals in enumerate(link_visuals(urdf, self.links, link_index)):
            geoms = []
            for vis in visuals:
                key = (vis["file"], tuple(vis["scale"]))
                if key not in meshes:
                    meshes[key] = f"mesh{len(meshes)}"
                    assets.append(f'<mesh name="{meshes[key]}" file="{vis["file"]}" scale="{_fmt(vis["scale"])}"/>')
                quat = Rotation.from_euler("xyz", vis["rpy"]).as_quat()[[3, 0, 1, 2]]
                geoms.append(f'<geom type="mesh" mesh="{meshes[key]}" pos="{_fmt(vis["xyz"])}" quat="{_fmt(quat)}" '
                             f'rgba="{_fmt(vis["rgba"])}"/>')  # fmt: skip
                owner.append(k)
            bodies.append(f'<body name="link{k}" mocap="true">{"".join(geoms)}</body>')
        self.world = world if world is not None and world.geoms else None
        world_assets, world_bodies = mjcf_fragments(self.world) if self.world is not None else ("", "")
        xml = f"""<mujoco model="icub_eyes">
  <compiler inertiafromgeom="false"/>
  <statistic extent="1" center="0 0 0"/>
  <visual>
    <map znear="{NEAR}" zfar="{4 * FAR}"/>
    <quality shadowsize="0" offsamples="0"/>
    <global offwidth="{self.width}" offheight="{self.height}"/>
    <headlight ambient="0.55 0.55 0.55" diffuse="0.45 0.45 0.45" specular="0 0 0"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="flat" rgb1="1 1 1" rgb2="1 1 1" width="8" height="8"/>
    {"".join(assets)}
    {world_assets}
  </asset>
  <worldbody>
    <light directional="true" dir="0.3 0.2 -1" diffuse="0.35 0.35 0.35" specular="0 0 0" castshadow="false"/>
    <body name="floor" mocap="true" pos="0 0 -100">
      <geom type="box" size="{_fmt(FLOOR_HALF)}" rgba="{_fmt(FLOOR_RGBA)}"/>
    </body>
    {"".join(bodies)}
    {world_bodies}
    <body name="eye" mocap="true"><camera name="eye" fovy="{float(fov_deg)}"/></body>
  </worldbody>
</mujoco>"""
        self.model = m = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(m)
        self.link_mocap = np.array([m.body_mocapid[m.body(f"link{k}").id] for k in range(len(self.links))])
        self.floor_mocap = int(m.body_mocapid[m.body("floor").id])
        self.eye_mocap = int(m.body_mocapid[m.body("eye").id])
        link_bodies = [m.body(f"link{k}").id for k in range(len(self.links))]
        self.link_geoms = np.flatnonzero(np.isin(m.geom_bodyid, link_bodies))  # in `owner` order
        self.geom_owner = np.array(owner, dtype=int)
        self.option = mujoco.MjvOption()
        self.option.geomgroup[_HIDDEN_GROUP] = 0
        self.renderer = mujoco.Renderer(m, self.height, self.width)
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION, mujoco.mjtRndFlag.mjRND_HAZE):
            self.renderer.scene.flags[flag] = 0
        # segmentation lookup, indexed by geom id + 1 (0: nothing): PyBullet's body + ((link + 1) << 24)
        self.seg_lut = np.full(m.ngeom + 1, -1, dtype=np.int64)
        self.seg_lut[1 + self.link_geoms] = [robot + ((self.links[k] + 1) << 24) for k in self.geom_owner]
        self.floor_geom = int(np.flatnonzero(m.geom_bodyid == m.body("floor").id)[0])
        # with a world, the floor box is not drawn: the world's mattress (or room floor) is the support seen
        self.support_geoms = [self.floor_geom]
        if self.world is not None:
            m.geom_group[self.floor_geom] = _HIDDEN_GROUP
            self.support_geoms = [m.geom(n).id for n in ("world_mattress", "world_floor")
                                  if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) >= 0][:1]  # fmt: skip
        self.images = 0
        self._eye_quat = np.zeros(4)

    def set_floor(self, body: int | None, top: float | None = None) -> None:
        """The floor box (PyBullet body id `body`, top at world z `top`), or none."""
        self.data.mocap_pos[self.floor_mocap] = [0.0, 0.0, (top - FLOOR_HALF[2]) if body is not None else -100.0]
        self.seg_lut[1 + np.array(self.support_geoms, dtype=int)] = body if body is not None else -1

    def render(self, poses: tuple[np.ndarray, np.ndarray], cam: np.ndarray, rot: np.ndarray,
               show: np.ndarray | None = None, segmentation: bool = False):  # fmt: skip
        """RGB (H, W, 3) uint8 from a camera at `cam` with axes `rot` (right, up, backwards), the links at
        `poses` ((L, 3) positions, (L, 4) quaternions x y z w of their URDF frames, `FrustumCuller.link_poses`);
        with `segmentation` also the mask."""
        mujoco, m, d = self.mujoco, self.model, self.data
        pos, quat = poses
        d.mocap_pos[self.link_mocap] = pos
        d.mocap_quat[self.link_mocap] = np.asarray(quat)[:, [3, 0, 1, 2]]
        d.mocap_pos[self.eye_mocap] = cam
        mujoco.mju_mat2Quat(self._eye_quat, np.ascontiguousarray(rot, dtype=float).reshape(9))
        d.mocap_quat[self.eye_mocap] = self._eye_quat
        shown = np.ones(len(self.links), dtype=bool) if show is None else np.asarray(show, dtype=bool)
        m.geom_group[self.link_geoms] = np.where(shown[self.geom_owner], 0, _HIDDEN_GROUP)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)
        self.renderer.update_scene(d, camera="eye", scene_option=self.option)
        rgb = self.renderer.render().copy()
        self.images += 1
        if not segmentation:
            return rgb
        self.renderer.enable_segmentation_rendering()
        try:
            self.renderer.update_scene(d, camera="eye", scene_option=self.option)
            seg = self.renderer.render()
        finally:
            self.renderer.disable_segmentation_rendering()
        ids = np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1)
        return rgb, self.seg_lut[ids + 1]

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None


def _fmt(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def pybullet_world(pb, client: int, world: World, folder: Path) -> list[int]:
    """The `world`'s geoms as visual-only PyBullet bodies (no collision shape: rays, contacts and the skin never
    meet them), for TinyRenderer and the EGL plugin; its checker textures written as PNGs into `folder`. Returns
    the body ids (remove them with `removeBody`)."""
    from PIL import Image

    textures = {}
    for t in world.textures:
        checks = (np.indices((8, 8)).sum(axis=0) % 2).astype(bool)[..., None]
        img = np.where(checks, np.array(t.rgb1) * 255, np.array(t.rgb2) * 255).astype(np.uint8)
        path = folder / f"{t.name}.png"
        Image.fromarray(img).resize((64, 64), Image.NEAREST).save(path)
        textures[t.name] = pb.loadTexture(str(path), physicsClientId=client)
    bodies = []
    for g in world.geoms:
        colour = list(g.rgba) if g.texture is None else [1.0, 1.0, 1.0, 1.0]
        if g.kind == "box":
            shape = {"shapeType": pb.GEOM_BOX, "halfExtents": list(g.size)}
        elif g.kind == "sphere":
            shape = {"shapeType": pb.GEOM_SPHERE, "radius": g.size[0]}
        elif g.kind in ("cylinder", "capsule"):
            shape = {"shapeType": pb.GEOM_CYLINDER if g.kind == "cylinder" else pb.GEOM_CAPSULE, "radius": g.size[0],
                     "length": 2 * g.size[1]}  # fmt: skip
        else:  # mesh
            shape = {"shapeType": pb.GEOM_MESH, "vertices": np.asarray(g.vertices).tolist(),
                     "indices": np.asarray(g.faces).ravel().tolist()}  # fmt: skip
        visual = pb.createVisualShape(rgbaColor=colour, physicsClientId=client, **shape)
        body = pb.createMultiBody(0, -1, visual, list(g.pos), pb.getQuaternionFromEuler(g.euler),
                                  physicsClientId=client)  # fmt: skip
        if g.texture is not None:
            pb.changeVisualShape(body, -1, textureUniqueId=textures[g.texture], physicsClientId=client)
        bodies.append(body)
    return bodies


class EyeCameras:
    """Renders both eyes of a PyBullet robot; `fixate(target)` turns eyes_tilt and the two pans towards a point."""

    def __init__(self, pb, client: int, robot: int, link_index: dict[str, int], joint_index: dict[str, int],
                 width: int, height: int, fov_deg: float, limits: dict[str, tuple[float, float]],
                 renderer: int | None = None, culler: FrustumCuller | None = None,
                 scene: MujocoEyes | None = None) -> None:  # fmt: skip
        """`scene`: render with MuJoCo (`MujocoEyes`, which needs `culler` for the link frames) instead of
        PyBullet's `renderer`."""
        self.pb, self.client, self.robot = pb, client, robot
        self.culler = culler  # hides links out of each eye's view before it renders (None: renders everything)
        self.renderer = pb.ER_TINY_RENDERER if renderer is None else renderer
        if scene is not None and (culler is None or culler.links != scene.links):
            raise ValueError("MujocoEyes needs the FrustumCuller whose links it was built with")
        self.scene = scene
        self.links = [link_index[e] for e in EYES]
        self.joint_index = joint_index
        self.width, self.height, self.fov_deg = width, height, float(fov_deg)
        self.projection = pb.computeProjectionMatrixFOV(fov_deg, width / height, NEAR, FAR, physicsClientId=client)
        # frustum half-widths at unit depth (the FOV is vertical, as computeProjectionMatrixFOV takes it)
        self.tan_y = float(np.tan(np.deg2rad(fov_deg) / 2))
        self.tan_x = self.tan_y * width / height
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
        if self.scene is not None:
            pos, quat = self.culler.link_poses()
            show = self.culler.visible(cam, rot, self.tan_x, self.tan_y, (pos, _quat_matrices(quat)))
            self.culler.hidden_images += int((~show).sum())
            return self.scene.render((pos, quat), cam, rot, show, segmentation)
        if self.culler is not None:
            self.culler.apply(self.culler.visible(cam, rot, self.tan_x, self.tan_y))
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
