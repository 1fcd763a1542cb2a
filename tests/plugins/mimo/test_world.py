"""The eyes' world (egosim.world) in MIMo's replay: placed on the mattress, seen in the eye images, gone with "none"."""

from __future__ import annotations

import io

import numpy as np
import pytest
from egosim.calibration import BodyCalibration
from egosim.motions import supine_motion
from egosim.plugin import Motion
from egosim.streams import McapSink, iter_messages
from egosim.testing.services import unavailable
from egosim.world import MOBILE_ABOVE_HEAD, MOBILE_ABOVE_MATTRESS, image_structure
from egosim_mimo.runtime import MimoEmbodiment


def _mobile_bottom(world) -> float:
    return min(g.pos[2] - g.size[2] for g in world.part("mobile") if g.kind == "box")


def test_the_world_stands_on_the_mattress_for_a_standing_and_a_lying_body(body6):
    import mujoco
    from egosim_mimo.geometry import lowest_point
    from egosim_mimo.replay import mujoco_world

    body, m = body6
    d = mujoco.MjData(m)
    standing = np.tile(m.qpos0, (20, 1))  # MIMo's rest pose is upright
    mujoco.mj_kinematics(m, d)
    top = lowest_point(m, d)
    head_top = float(d.xpos[m.body("head").id][2] + 2 * m.geom("head").size[0])
    w = mujoco_world(body, standing, top, "nursery")
    assert w.kind == "crib" and w.support_top_z == pytest.approx(top)
    mattress = w.part("mattress")[0]
    assert mattress.pos[2] + mattress.size[2] == pytest.approx(top)
    assert _mobile_bottom(w) >= head_top + MOBILE_ABOVE_HEAD - 1e-9  # above the standing infant's head
    assert w.ceiling_z > head_top + 0.5

    lying = standing.copy()
    lying[:, 3:7] = [np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0]  # the trunk's axis turned onto +x
    lying[:, 2] = 0.2
    d.qpos[:] = lying[0]
    mujoco.mj_kinematics(m, d)
    top = lowest_point(m, d)
    w = mujoco_world(body, lying, top, "nursery")
    mattress = w.part("mattress")[0]
    assert mattress.pos[2] + mattress.size[2] == pytest.approx(top)
    assert _mobile_bottom(w) >= top + MOBILE_ABOVE_MATTRESS - 1e-9
    assert abs(np.sin(w.yaw_rad)) < 1e-6  # the crib's long side along the body (+x)
    assert mujoco_world(body, lying, top, "none").geoms == ()


def _render_problem() -> str | None:
    from egosim_mimo.model import build_model
    from egosim_mimo.replay import rendering_problem

    problem = rendering_problem()
    if problem is None:
        try:
            import mujoco

            mujoco.Renderer(build_model(BodyCalibration.for_age(6)).compile(), 16, 16).close()
        except Exception as exc:  # any GL failure means "no offscreen rendering here"
            problem = str(exc)
    return problem


@pytest.fixture(scope="module")
def supine():
    problem = _render_problem()
    if problem:
        unavailable(f"offscreen OpenGL unavailable ({problem}); install libegl1 + libgl1-mesa-dri, MUJOCO_GL=egl")
    cal = BodyCalibration.for_age(6)
    s = supine_motion(cal, n_frames=30, fps=30.0, seed=2)
    return cal, Motion(s.positions, s.confidence, s.timestamps, s.fps, s.names)


def _replay(supine, tmp_path, **options):
    from PIL import Image

    cal, motion = supine
    emb = MimoEmbodiment(cal, {"vision_width": 32, "vision_height": 24, **options})
    retargeted = emb.retarget(motion)
    with McapSink(tmp_path / "streams.mcap") as sink:
        details = emb.replay(retargeted, ["vision"], sink)
    images = [np.asarray(Image.open(io.BytesIO(msg["data"])).convert("RGB"))
              for _topic, _t, msg in iter_messages(tmp_path / "streams.mcap", ["/vision/left", "/vision/right"])]
    return details, images  # fmt: skip


def test_the_supine_eyes_see_the_nursery_and_none_is_the_old_scene(supine, tmp_path):
    details, images = _replay(supine, tmp_path)
    assert details["world"]["world"] == "crib"
    assert details["world"]["support_top_m"] == pytest.approx(details["floor_height_m"], abs=1e-4)
    assert len(images) == 60
    assert np.mean([image_structure(i) for i in images]) >= 0.95

    (tmp_path / "none").mkdir()
    details, old = _replay(supine, tmp_path / "none", world="none")
    assert details["world"] == {"world": "none"}
    # looking up from the floor plane at nothing: most images are blank (the reason for the world)
    assert np.mean([image_structure(i) for i in old]) < 0.5


def test_world_none_builds_the_old_model(cal6):
    from egosim_mimo.model import build_model

    old = build_model(cal6, floor_height=0.1)
    assert build_model(cal6, floor_height=0.1, world=("", "")).xml == old.xml
    assert build_model(cal6, floor_height=0.1, world=None).xml == old.xml
