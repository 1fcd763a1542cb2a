"""egosim.world: the eyes' scene is placed from the support and the body, for lying and standing sessions."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest
from egosim import world as W


def _lying_path(n: int = 100) -> np.ndarray:
    t = np.linspace(0, 1, n)
    return np.column_stack([0.3 + 0.05 * np.sin(6 * t), -0.2 + 0.03 * t])


def test_the_crib_stands_on_the_support_and_the_mobile_hangs_above_the_head():
    top = 0.137
    w = W.place_world("nursery", top, _lying_path(), head_top_z=top + 0.12, yaw_rad=0.3)
    assert w.kind == "crib"
    mattress = w.part("mattress")[0]
    assert mattress.pos[2] + mattress.size[2] == pytest.approx(top)  # the mattress's top is the support
    assert mattress.pos[:2] == pytest.approx((0.3 + 0.05 * np.sin(6) / 2, -0.2 + 0.015), abs=0.03)
    frame = w.part("crib")[0]
    z = frame.vertices[:, 2]
    assert z.max() == pytest.approx(top + W.RAIL_ABOVE_MATTRESS + 0.10)  # the posts, 10 cm above the rails
    assert z.min() < top - W.MATTRESS_THICKNESS + 1e-9  # the slats go down past the mattress
    # the slats surround the mattress: in the crib's own axes, vertices on both sides of both extents
    c, s = np.cos(0.3), np.sin(0.3)
    local = (frame.vertices[:, :2] - mattress.pos[:2]) @ np.array([[c, -s], [s, c]])
    assert local[:, 0].max() > W.MATTRESS_SIZE[0] / 2 and local[:, 0].min() < -W.MATTRESS_SIZE[0] / 2
    assert local[:, 1].max() > W.MATTRESS_SIZE[1] / 2 and local[:, 1].min() < -W.MATTRESS_SIZE[1] / 2
    assert len(frame.faces) == 12 * (4 + 4 + 2 * int(2 * (W.MATTRESS_SIZE[0] / 2 + 0.02) / W.SLAT_PITCH)
                                     + 2 * int(2 * (W.MATTRESS_SIZE[1] / 2 + 0.02) / W.SLAT_PITCH))  # fmt: skip
    lowest_toy = min(g.pos[2] - g.size[2] for g in w.part("mobile") if g.kind == "box")
    assert lowest_toy >= top + 0.12 + W.MOBILE_ABOVE_HEAD - 1e-9
    assert w.room_floor_z == pytest.approx(top - W.MATTRESS_ABOVE_FLOOR)
    assert w.ceiling_z == pytest.approx(w.room_floor_z + W.CEILING_ABOVE_FLOOR)
    floor = next(g for g in w.geoms if g.name == "world_floor")
    assert floor.pos[2] + floor.size[2] == pytest.approx(w.room_floor_z)


def test_a_standing_session_gets_the_room_floor_as_support_and_a_ceiling_above_the_head():
    top = -0.02
    walk = np.column_stack([np.linspace(0, 1.5, 50), np.zeros(50)])  # walks 1.5 m: no crib holds that
    w = W.place_world("nursery", top, walk, head_top_z=top + 0.78)
    assert w.kind == "floor" and w.notes
    assert not w.part("crib") and not w.part("mattress")
    floor = next(g for g in w.geoms if g.name == "world_floor")
    assert floor.pos[2] + floor.size[2] == pytest.approx(top)  # the support is the room's floor
    assert w.ceiling_z == pytest.approx(top + W.CEILING_ABOVE_FLOOR)
    for toy in w.part("toy"):  # toys lie on the floor
        assert toy.pos[2] - (toy.size[0] if toy.kind == "sphere" else toy.size[-1]) == pytest.approx(top)
    assert w.part("caregiver")
    # a standing infant in a crib ("crib" asked for): the mobile goes above its head
    w = W.place_world("crib", top, np.zeros(2), head_top_z=top + 0.78)
    assert min(g.pos[2] - g.size[2] for g in w.part("mobile") if g.kind == "box") >= top + 0.78 + 0.3 - 1e-9
    assert w.ceiling_z > max(g.pos[2] for g in w.part("mobile"))


def test_none_is_empty_and_unknown_names_are_refused():
    w = W.place_world("none", 0.1)
    assert w.kind == "none" and not w.geoms and W.mjcf_fragments(w) == ("", "")
    with pytest.raises(ValueError, match="unknown world 'attic'"):
        W.place_world("attic", 0.0)


def test_body_yaw_follows_the_lying_body_and_is_zero_upright():
    hips = np.zeros((5, 3))
    heads = np.tile([0.0, 0.3, 0.05], (5, 1))
    assert W.body_yaw(hips, heads) == pytest.approx(np.pi / 2)
    assert W.body_yaw(hips, np.tile([0.02, 0.0, 0.4], (5, 1))) == 0.0


def test_image_structure_tells_blank_and_smooth_images_from_textured_ones():
    blank = np.zeros((64, 64, 3), np.uint8)
    sky = np.repeat(np.linspace(150, 200, 64)[:, None], 64, axis=1)[..., None].repeat(3, axis=2).astype(np.uint8)
    checker = ((np.indices((64, 64)).sum(axis=0) // 8) % 2 * 100 + 80).astype(np.uint8)[..., None].repeat(3, axis=2)
    assert not W.image_structure(blank) and not W.image_structure(sky)
    assert W.image_structure(checker)
    assert W.edge_fraction(checker) > 0.1


def test_the_service_module_imports_no_simulator():
    tree = ast.parse(Path(W.__file__).read_text())
    names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert names <= {"__future__", "math", "collections", "dataclasses", "numpy"}, names


def test_the_mjcf_compiles_in_mujoco_and_never_collides():
    try:
        import mujoco
    except ImportError:
        from egosim.testing.services import unavailable

        unavailable("mujoco is not installed")
    for name in ("crib", "floor"):
        w = W.place_world(name, 0.1, _lying_path())
        assets, bodies = W.mjcf_fragments(w, group=2)
        m = mujoco.MjModel.from_xml_string(f"<mujoco><asset>{assets}</asset><worldbody>{bodies}</worldbody></mujoco>")
        assert m.ngeom == len(w.geoms) and m.nlight == len(w.lights)
        assert (m.geom_contype == 0).all() and (m.geom_conaffinity == 0).all() and (m.geom_group == 2).all()
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        top_of = {g.name: g.pos[2] + g.size[2] for g in w.geoms if g.kind == "box"}
        for g in range(m.ngeom):
            name = m.geom(g).name
            if name in top_of:  # placed where the description says
                assert d.geom_xpos[g][2] + m.geom_size[g][2] == pytest.approx(top_of[name], abs=1e-6), name
