"""MJCF text of the infant: bodies and hinges, couplings, spatial tendons with wrapping, muscles, eyes, sensors.

`build_mjcf` is pure string building from the layout and the anatomical tables; `model.py` compiles it (twice:
once to sample tendon length ranges over the ROM, once with the muscles' `lengthrange` filled in).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass, field

from egosim_emfant.anatomy import all_joints, armature_for, couplings, mirror_axis
from egosim_emfant.geometry import Layout, Segment
from egosim_emfant.muscles import AXIAL_BODIES, all_muscles

#: Body pairs that overlap in ordinary postures with these primitives (not parent–child, which MuJoCo skips).
EXCLUDED_PAIRS = [("pelvis", "thorax"), ("head", "thorax"), ("thigh", "abdomen"), ("upper_arm", "abdomen"),
                  ("upper_arm", "pelvis"), ("upper_arm", "neck")]  # fmt: skip

#: Body geoms: soft contacts, since tracked poses from keypoint data can interpenetrate a little.
COLLIDE = {"contype": "1", "conaffinity": "1", "condim": "3", "solref": "0.02 1", "solimp": "0.8 0.95 0.01"}
FLOOR = {"contype": "1", "conaffinity": "1", "condim": "3", "solref": "0.01 1", "solimp": "0.9 0.95 0.001"}
NOCOLLIDE = {"contype": "0", "conaffinity": "0"}
#: Geom groups of the eyes' world (drawn, left out of /scene/body) and of the support the world replaces in the
#: eyes (not drawn by default, kept in /scene/body).
WORLD_GROUP, HIDDEN_GROUP = 2, 4


@dataclass(frozen=True)
class MattressGeom:
    """A static mattress: its undeformed top at `top_z`, centred at `centre_xy`, and its contact attributes
    (solref, solimp, friction) for the geom (`mattress.contact_parameters`)."""

    top_z: float
    thickness: float
    centre_xy: tuple[float, float]
    half_size: tuple[float, float]
    contact: Mapping[str, str] = field(default_factory=dict)


def _f(*values: float) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def muscle_site_name(side: str, muscle: str, index: int) -> str:
    return f"{side}_{muscle}_p{index}"


def build_mjcf(
    layout: Layout,
    age_months: float,
    *,
    muscles: bool = True,
    tendons: bool = True,
    lengthranges: Mapping[str, tuple[float, float]] | None = None,
    floor_z: float = 0.0,
    pd_actuators: bool = False,
    rhythms: bool = True,
    mattress: MattressGeom | None = None,
    world: tuple[str, str] | None = None,
) -> str:
    """`world`: the (asset, worldbody) MJCF of the scene the eyes see (`egosim.world.mjcf_fragments`, geom group
    `WORLD_GROUP`); with one, the floor plane and the mattress still collide but move to `HIDDEN_GROUP`, which
    the eyes do not draw (the world draws its own mattress)."""
    scene = world
    root = ET.Element("mujoco", model="emfant_infant")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(root, "option", timestep="0.001", integrator="implicitfast", cone="pyramidal")
    ET.SubElement(root, "size", memory="64M")
    vis = ET.SubElement(root, "visual")
    ET.SubElement(vis, "global", offwidth="1000", offheight="1000")
    # the eyes render offscreen, usually on software GL: a 4096² shadow map and 4× multisampling made each 64×64
    # eye image cost ~100 ms (15× more than without them); MIMo's eyes render without them too
    ET.SubElement(vis, "quality", shadowsize="0", offsamples="0")
    ET.SubElement(vis, "headlight", ambient="0.4 0.4 0.4", diffuse="0.6 0.6 0.6")
    asset = ET.SubElement(root, "asset")
    ET.SubElement(asset, "texture", name="grid", type="2d", builtin="checker", width="256", height="256",
                  rgb1="0.85 0.85 0.8", rgb2="0.55 0.6 0.7")  # fmt: skip
    ET.SubElement(asset, "texture", name="sky", type="skybox", builtin="gradient", width="128", height="128",
                  rgb1="0.75 0.85 1.0", rgb2="0.3 0.35 0.45")  # fmt: skip
    ET.SubElement(asset, "material", name="floor", texture="grid", texrepeat="8 8")
    ET.SubElement(asset, "material", name="skin", rgba="0.95 0.78 0.68 1")
    if scene is not None and scene[0]:
        asset.extend(ET.fromstring(f"<asset>{scene[0]}</asset>"))
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "joint", type="hinge", limited="true", solreflimit="0.02 1", solimplimit="0.95 0.99 0.001")
    ET.SubElement(default, "site", group="5", size="0.002")

    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", name="sun", pos="0 0 3", dir="0 0 -1", directional="true")
    if pd_actuators:  # the root's reference pose, moved by the tracker (mocap bodies carry no mass, no contact)
        ref = ET.SubElement(world, "body", name="root_reference", mocap="true")
        ET.SubElement(ref, "site", name="root_reference", group="5")
        # a mattress under the back whose surface the tracker can move to where the data put the back
        # (root_assist "floor"); parked far below otherwise. Its top face is the body's frame origin.
        support = ET.SubElement(world, "body", name="support", mocap="true", pos=_f(0, 0, -5.0))
        ET.SubElement(support, "geom", name="support", type="box", size=_f(1.0, 1.0, 0.3), pos=_f(0, 0, -0.3), mass="0",
                      material="floor", **FLOOR)  # fmt: skip
    # 10 m × 10 m as drawn (a plane collides everywhere whatever its size): an infinite plane cost software GL
    # 4× the rest of an eye image (6.3 → 1.6 ms per 64×64 image)
    ET.SubElement(world, "geom", name="floor", type="plane", size="5 5 0.05", pos=_f(0, 0, floor_z), material="floor",
                  **FLOOR)  # fmt: skip
    if mattress is not None:  # static world geometry: the contacts with it are the body's support (#22)
        half_z = mattress.thickness / 2
        ET.SubElement(world, "geom", name="mattress", type="box", size=_f(*mattress.half_size, half_z),
                      pos=_f(*mattress.centre_xy, mattress.top_z - half_z), material="floor",
                      **{**FLOOR, **mattress.contact})  # fmt: skip
    if scene is not None and scene[1]:
        for name in ("floor", "mattress"):
            geom = world.find(f"geom[@name='{name}']")
            if geom is not None:
                geom.set("group", str(HIDDEN_GROUP))
        world.extend(ET.fromstring(f"<worldbody>{scene[1]}</worldbody>"))

    joints_by_body: dict[str, list] = {}
    for spec in all_joints(age_months):
        joints_by_body.setdefault(spec.body, []).append(spec)

    elements: dict[str, ET.Element] = {}
    for name, seg in layout.segments.items():
        parent = world if seg.parent == "world" else elements[seg.parent]
        body = ET.SubElement(parent, "body", name=name, pos=_f(*seg.pos))
        elements[name] = body
        if seg.parent == "world":
            ET.SubElement(body, "freejoint", name="root")
            if pd_actuators:
                ET.SubElement(body, "site", name="root_frame", group="5")
        for spec in joints_by_body.get(name, []):
            side = seg.side
            axis = mirror_axis(spec.axis, side)
            pos = seg.pivots.get(spec.pivot, (0.0, 0.0, 0.0)) if spec.pivot else (0.0, 0.0, 0.0)
            lo, hi = (math.radians(v) for v in spec.range_deg)
            ET.SubElement(body, "joint", name=spec.name, pos=_f(*pos), axis=_f(*axis), range=_f(lo, hi),
                          armature=_f(armature_for(spec.name)), damping="0")  # fmt: skip
        _add_geoms(body, seg)
        for site, pos in seg.sites.items():
            ET.SubElement(body, "site", name=site, pos=_f(*pos), group="4")
        if name == "head":
            ET.SubElement(body, "site", name="vestibular", pos=_f(*layout.vestibular), group="4")
            for side, pos in layout.eye_positions.items():
                ET.SubElement(body, "camera", name=f"{side}_eye", pos=_f(*pos), xyaxes="0 -1 0 0 0 1", fovy="90")
        for wrap in seg.wraps:
            attrs = {"name": wrap.name + "_wrap", "group": "3", "rgba": "0.5 0.5 0.9 0.3", "mass": "0", **NOCOLLIDE}
            if wrap.kind == "sphere":
                ET.SubElement(body, "geom", type="sphere", pos=_f(*wrap.pos), size=_f(wrap.radius), **attrs)
            else:
                ET.SubElement(body, "geom", type="cylinder", pos=_f(*wrap.pos), size=_f(wrap.radius, wrap.half_length),
                              zaxis="0 1 0", **attrs)  # fmt: skip
            ET.SubElement(body, "site", name=wrap.name + "_side", pos=_f(*wrap.sidesite))
    _add_muscle_sites(elements, layout)

    contact = ET.SubElement(root, "contact")
    for a, b in EXCLUDED_PAIRS:
        for sa in _sided(a):
            for sb in _sided(b):
                ET.SubElement(contact, "exclude", body1=sa, body2=sb)

    equality = ET.SubElement(root, "equality")
    for c in couplings(rhythms):
        ET.SubElement(equality, "joint", name=f"couple_{c.dependent}", joint1=c.dependent, joint2=c.master,
                      polycoef=_f(0, c.coef, 0, 0, 0), solref="0.005 1", solimp="0.95 0.99 0.001")  # fmt: skip

    tendon = ET.SubElement(root, "tendon")
    for side, spec in all_muscles() if tendons else []:
        ten = ET.SubElement(
            tendon, "spatial", name=f"{side}_{spec.name}", width="0.0015", rgba="0.8 0.2 0.2 1", group="3"
        )  # not drawn in the eyes
        index = 0
        for item in spec.path:
            if isinstance(item, str):
                wrap = side + "_" + item.split(":", 1)[1]
                ET.SubElement(ten, "geom", geom=wrap + "_wrap", sidesite=wrap + "_side")
            else:
                ET.SubElement(ten, "site", site=muscle_site_name(side, spec.name, index))
                index += 1

    actuator = ET.SubElement(root, "actuator")
    if muscles and tendons:
        for side, spec in all_muscles():
            name = f"{side}_{spec.name}"
            attrs = {"name": name, "tendon": name, "ctrlrange": "0 1", "force": "-1", "scale": "200"}
            if lengthranges and name in lengthranges:
                attrs["lengthrange"] = _f(*lengthranges[name])
            ET.SubElement(actuator, "muscle", **attrs)
    if pd_actuators:
        # joint-space PD evaluated inside the engine (tracking_engine.py): force = kp·ctrl − kp·q − kv·q̇, with
        # kp, kv rewritten at the control rate (inertia-scaled) and ctrl = q_ref + (kv/kp)·q̇_ref; implicitfast
        # integrates the kv term implicitly, so stiff gains stay stable at 1 kHz
        for spec in all_joints(age_months):
            ET.SubElement(actuator, "general", name=f"pd_{spec.name}", joint=spec.name, gaintype="fixed",
                          biastype="affine", gainprm="1", biasprm="0 -1 -1", ctrllimited="false",
                          group="5")  # fmt: skip
        # root PD: site transmission relative to the reference frame, 3 translations and 3 rotations
        for i, axis in enumerate(("tx", "ty", "tz", "rx", "ry", "rz")):
            gear = ["0"] * 6
            gear[i] = "1"
            ET.SubElement(actuator, "general", name=f"pd_root_{axis}", site="root_frame", refsite="root_reference",
                          gear=" ".join(gear), gaintype="fixed", biastype="affine", gainprm="1", biasprm="0 -1 -1",
                          ctrllimited="false", forcelimited="false", group="5")  # fmt: skip

    sensor = ET.SubElement(root, "sensor")
    ET.SubElement(sensor, "accelerometer", name="vestibular_acc", site="vestibular")
    ET.SubElement(sensor, "gyro", name="vestibular_gyro", site="vestibular")
    return ET.tostring(root, encoding="unicode")


def _sided(body: str) -> list[str]:
    return [body] if body in AXIAL_BODIES else [f"r_{body}", f"l_{body}"]


def _add_geoms(body: ET.Element, seg: Segment) -> None:
    for g in seg.geoms:
        attrs = {"name": g.name, "mass": _f(g.mass), "material": "skin", **COLLIDE}
        if g.kind == "capsule":
            ET.SubElement(body, "geom", type="capsule", fromto=_f(*g.fromto), size=_f(g.size[0]), **attrs)
        elif g.kind == "sphere":
            ET.SubElement(body, "geom", type="sphere", pos=_f(*g.pos), size=_f(g.size[0]), **attrs)
        else:
            ET.SubElement(body, "geom", type="box", pos=_f(*g.pos), size=_f(*g.size), **attrs)


def _add_muscle_sites(elements: Mapping[str, ET.Element], layout: Layout) -> None:
    for side, spec in all_muscles():
        index = 0
        for item in spec.path:
            if isinstance(item, str):
                continue
            body_base, fx, fy, fz = item
            body = body_base if body_base in AXIAL_BODIES else f"{side}_{body_base}"
            sx, sy, sz = layout.segments[body].scale
            y = fy * sy * (-1.0 if side == "l" else 1.0)
            ET.SubElement(elements[body], "site", name=muscle_site_name(side, spec.name, index),
                          pos=_f(fx * sx, y, fz * sz))  # fmt: skip
            index += 1
