"""The eyes' world (egosim.world) in EMFANT: on the mattress the dynamics rest on, seen by the eyes, gone with "none"."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from egosim.calibration import BodyCalibration, calibrate
from egosim.plugin import Motion
from egosim.world import image_structure
from egosim_emfant.demo_motion import demo_session
from egosim_emfant.embodiment import EmfantEmbodiment
from egosim_emfant.mjcf import HIDDEN_GROUP, WORLD_GROUP


class ImageSink:
    """Keeps the eye images; everything else is dropped."""

    def __init__(self) -> None:
        self.images: list[np.ndarray] = []

    def write_image(self, topic, log_time_ns, rgb, frame_id):
        self.images.append(np.array(rgb))

    def write_transforms(self, *args, **kwargs):
        pass

    def write_json(self, *args, **kwargs):
        pass

    def write_joint_states(self, *args, **kwargs):
        pass


@pytest.fixture(scope="module")
def session():
    s, _ = demo_session(BodyCalibration.for_age(6), n_frames=30, fps=30.0, seed=5)
    return s


def _render_problem() -> str | None:
    """Why MuJoCo cannot render offscreen here (None: it can), asked before any replay so that a replay's own
    RuntimeError is never taken for a missing renderer."""
    try:
        mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>"), 16, 16).close()
    except Exception as exc:  # any GL failure means "no offscreen rendering here"
        return str(exc)
    return None


def _run(session, vision: bool = True, **options):
    body = EmfantEmbodiment(calibrate(session, 6.0), {"root_assist": "contact", "muscles": False, **options})
    r = body.retarget(Motion(session.positions, session.confidence, session.timestamps, session.fps, session.names))
    sink = ImageSink()
    details = {}
    if vision:
        problem = _render_problem()
        if problem:
            from egosim.testing.services import unavailable

            unavailable(f"EMFANT's eyes cannot render here ({problem}); install libegl1 + libgl1-mesa-dri, MUJOCO_GL=egl")
        details = body.replay(r, ["vision"], sink)
    return body, r, details, sink.images


def _top(m: mujoco.MjModel, d: mujoco.MjData, name: str) -> float:
    g = m.geom(name).id
    return float(d.geom_xpos[g][2] + m.geom_size[g][2])


def test_the_crib_is_on_the_mattress_and_the_eyes_see_structure(session):
    body, r, _details, images = _run(session)
    m = r.state["sim"].model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    assert r.details["world"]["world"] == "crib"
    assert _top(m, d, "world_mattress") == pytest.approx(_top(m, d, "mattress"), abs=1e-6)
    assert m.geom("mattress").group[0] == HIDDEN_GROUP and m.geom("floor").group[0] == HIDDEN_GROUP
    world = [g for g in range(m.ngeom) if m.geom(g).name.startswith("world_")]
    assert world and all(m.geom_group[g] == WORLD_GROUP and m.geom_contype[g] == 0 for g in world)
    ceiling = _top(m, d, "world_ceiling")
    assert ceiling > _top(m, d, "mattress") + 1.5
    assert images and np.mean([image_structure(i) for i in images]) >= 0.95
    # the world is no part of the body's scene (/scene/body); the floor and the mattress still are
    world_entity = next(e for e in body.scene(r) if e["id"] == "body:world")
    assert len(world_entity["primitives"]) == 2


def test_world_none_keeps_the_old_scene(session):
    _body, r, _details, _images = _run(session, vision=False, world="none")  # the geometry alone
    m = r.state["sim"].model
    assert not any(m.geom(g).name.startswith("world_") for g in range(m.ngeom))
    assert m.geom("mattress").group[0] == 0 and m.geom("floor").group[0] == 0
    assert r.details["world"] == {"world": "none"}
