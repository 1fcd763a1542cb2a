"""The world the embodiments' eyes see: one declarative scene, the same for every embodiment (#15 item 2).

Standard library and numpy only (no simulator import): `place_world` turns a world's name and where the body is
(the support surface's top, the root's path over the session, how high the head gets) into a `World` — plain
primitives (boxes, cylinders, spheres, capsules) with colours or builtin textures, and lights, in world
coordinates. `mjcf_fragments` writes it as MJCF text (assets + worldbody children) that MIMo's, EMFANT's and
pyCub's MuJoCo scenes paste into their own XML; a PyBullet scene can take the same primitives.

Worlds (`WORLDS`):

* ``"nursery"`` (the default): ``"crib"`` when the body's root stays inside a crib's mattress over the session,
  else ``"floor"``.
* ``"crib"``: a crib mattress (a fitted sheet with a checked pattern) whose top is the support surface, a crib
  frame of 4 posts, top rails and square slats on every side, standing in the room below; a mobile (4 coloured
  shapes on a cross) hangs over the body's chest, above the highest the head gets; a toy on the mattress.
* ``"floor"``: the support surface is the room's floor (a patterned rug on it), toys near the body and a
  caregiver stand-in (a seated adult of capsules) at arm's length.
* ``"none"``: nothing; the embodiment's own scene as before.

Every world has the room: a floor with a checked carpet, four walls with a textured pattern, a textured
ceiling and a soft light from above (no shadows). Placement is relative to the support top (`support_top_z`)
and the body (`root_xy` per frame, `head_top_z`), so a supine, a sitting and a standing session each get the
mattress under the body, the mobile above the head and the walls around it. The crib's long side follows the
body's long axis when it lies (`yaw_rad`).

Sizes (estimates, stated so they can be replaced): a full-size crib mattress is 132 × 70 cm (16 CFR 1220), its
top ~45 cm above the room floor at the lowest setting used for a lying infant; the rails 66 cm above the
mattress top; slats at most 6 cm apart (we use 6 cm gaps of 3 cm slats); a mobile hangs 40–60 cm above the
infant; a room 3.6 × 3.6 m with a 2.5 m ceiling.

`image_structure` is the measure of #15's acceptance ("the image has any structure"): the fraction of pixels on
an edge (bench/bench_world.py, docs/formats.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

WORLDS = ("nursery", "crib", "floor", "none")
DEFAULT_WORLD = "nursery"

#: Crib and room sizes (m; module docstring).
MATTRESS_SIZE = (1.32, 0.70)
MATTRESS_THICKNESS = 0.12
MATTRESS_ABOVE_FLOOR = 0.45
RAIL_ABOVE_MATTRESS = 0.66
SLAT_RADIUS = 0.015
SLAT_PITCH = 0.09  # slat centre to centre: 6 cm gaps of 3 cm slats
ROOM_SIZE = (3.6, 3.6)
CEILING_ABOVE_FLOOR = 2.5
MOBILE_ABOVE_HEAD = 0.30  # the mobile's shapes hang this far above the highest the head gets
MOBILE_ABOVE_MATTRESS = 0.55  # … and at least this far above the mattress top
#: A root path wider than the mattress less this margin (m) does not fit a crib ("nursery" → "floor").
CRIB_MARGIN = 0.10

#: Edge measure: a pixel is on an edge where the grey level changes by more than EDGE_LEVEL (of 255) to a
#: neighbour; an image "has structure" when at least STRUCTURE_FRACTION of its pixels are on an edge.
EDGE_LEVEL = 8.0
STRUCTURE_FRACTION = 0.01


@dataclass(frozen=True)
class Texture:
    """A builtin 2D texture: ``"checker"`` (two colours in squares) or ``"gradient"``; `repeat` tiles per unit
    of the surface (MuJoCo's texrepeat with texuniform: tiles per metre)."""

    name: str
    builtin: str
    rgb1: tuple[float, float, float]
    rgb2: tuple[float, float, float]
    repeat: tuple[float, float] = (1.0, 1.0)
    emission: float = 0.0  # light the surface gives off itself (stands in for the room's indirect light)


@dataclass(frozen=True)
class Geom:
    """One primitive: `kind` box / cylinder / capsule / sphere; `size` MuJoCo's (half-extents, radius, half
    length); `pos` world (m); `euler` xyz (rad); `rgba`; `texture` a `Texture` name or None; `part` what it
    belongs to (``mattress``, ``crib``, ``room``, ``mobile``, ``toy``, ``caregiver``)."""

    name: str
    kind: str
    size: tuple[float, ...]
    pos: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    part: str
    euler: tuple[float, float, float] = (0.0, 0.0, 0.0)
    texture: str | None = None
    #: kind "mesh": (V, 3) world vertices and (F, 3) outward-wound triangles (`pos` is then the origin)
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None


@dataclass(frozen=True)
class Light:
    name: str
    pos: tuple[float, float, float]
    direction: tuple[float, float, float]
    diffuse: float


@dataclass(frozen=True)
class World:
    """A placed world: `kind` (a `WORLDS` entry after "nursery" is resolved), the geoms, textures and lights,
    and the heights it was placed at (`support_top_z`, `room_floor_z`, `ceiling_z`)."""

    kind: str
    geoms: tuple[Geom, ...] = ()
    textures: tuple[Texture, ...] = ()
    lights: tuple[Light, ...] = ()
    support_top_z: float = 0.0
    room_floor_z: float = 0.0
    ceiling_z: float = 0.0
    centre: tuple[float, float] = (0.0, 0.0)
    yaw_rad: float = 0.0
    notes: tuple[str, ...] = field(default=())

    def part(self, name: str) -> list[Geom]:
        return [g for g in self.geoms if g.part == name]

    def summary(self) -> dict:
        """What a report says about it."""
        if self.kind == "none":
            return {"world": "none"}
        return {"world": self.kind, "geoms": len(self.geoms), "support_top_m": round(self.support_top_z, 4),
                "room_floor_m": round(self.room_floor_z, 4), "ceiling_m": round(self.ceiling_z, 4)}  # fmt: skip


TEXTURES = (
    Texture("world_sheet", "checker", (0.95, 0.95, 0.98), (0.62, 0.78, 0.92), (6.0, 6.0), 0.2),
    Texture("world_carpet", "checker", (0.55, 0.42, 0.32), (0.72, 0.60, 0.45), (3.0, 3.0), 0.1),
    Texture("world_wall", "checker", (0.93, 0.88, 0.70), (0.74, 0.84, 0.66), (2.5, 2.5), 0.35),
    Texture("world_ceiling", "checker", (0.98, 0.96, 0.90), (0.96, 0.78, 0.62), (3.0, 3.0), 0.5),
    Texture("world_rug", "checker", (0.85, 0.45, 0.40), (0.95, 0.85, 0.55), (4.0, 4.0), 0.1),
)
WOOD = (0.78, 0.60, 0.40, 1.0)
MOBILE_COLOURS = ((0.90, 0.20, 0.20, 1.0), (0.20, 0.45, 0.90, 1.0), (0.95, 0.80, 0.10, 1.0), (0.20, 0.70, 0.30, 1.0))


def place_world(
    name: str,
    support_top_z: float,
    root_xy: np.ndarray | Sequence[float] = (0.0, 0.0),
    *,
    head_top_z: float | None = None,
    yaw_rad: float = 0.0,
) -> World:
    """The world `name` (`WORLDS`) placed around a body: `support_top_z` the top of the surface it lies, sits
    or stands on (the mattress's, or the floor's), `root_xy` (2,) or (N, 2) the root's horizontal position per
    frame, `head_top_z` the highest the head (or the body) gets (None: 0.3 m above the support), `yaw_rad` the
    body's long axis about +z while it lies (the crib's long side follows it)."""
    if name not in WORLDS:
        raise ValueError(f"unknown world {name!r}; choose one of {', '.join(WORLDS)}")
    xy = np.asarray(root_xy, dtype=float).reshape(-1, 2)
    xy = xy[np.isfinite(xy).all(axis=1)]
    if not len(xy):
        xy = np.zeros((1, 2))
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    centre = 0.5 * (lo + hi)
    top = float(support_top_z)
    head = top + 0.3 if head_top_z is None or not math.isfinite(head_top_z) else max(float(head_top_z), top)
    if name == "none":
        return World("none", support_top_z=top, room_floor_z=top, ceiling_z=top)
    notes: list[str] = []
    if name == "nursery":
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        local = (xy - centre) @ np.array([[c, -s], [s, c]])  # the root path in the crib's axes
        extent = local.max(axis=0) - local.min(axis=0) if len(local) else np.zeros(2)
        fits = bool(np.all(extent <= np.asarray(MATTRESS_SIZE) - 2 * CRIB_MARGIN))
        name = "crib" if fits else "floor"
        if not fits:
            notes.append(f"the root moves {extent[0]:.2f} x {extent[1]:.2f} m: more than a crib's mattress, "
                         "so the room's floor is the support")  # fmt: skip
    geoms: list[Geom] = []
    room_floor = top - (MATTRESS_ABOVE_FLOOR if name == "crib" else 0.0)
    ceiling = max(room_floor + CEILING_ABOVE_FLOOR, head + 0.8)
    geoms += _room(centre, room_floor, ceiling)
    if name == "crib":
        geoms += _crib(centre, yaw_rad, top)
        geoms += _mobile(centre, max(top + MOBILE_ABOVE_MATTRESS, head + MOBILE_ABOVE_HEAD), ceiling)
        geoms += _toys(centre, yaw_rad, top, crib=True)
    else:
        geoms += _toys(centre, yaw_rad, top, crib=False)
        geoms += _caregiver(centre, yaw_rad, top)
    lights = (Light("world_light", (centre[0], centre[1], ceiling - 0.05), (0.2, 0.1, -1.0), 0.45),)
    return World(name, tuple(geoms), TEXTURES, lights, top, room_floor, ceiling, (float(centre[0]), float(centre[1])),
                 float(yaw_rad), tuple(notes))  # fmt: skip


def body_yaw(hips: np.ndarray, heads: np.ndarray) -> float:
    """The long axis (rad about +z) of a lying body: the median horizontal direction hips → head over frames
    where it is longer than 10 cm (0 where it never is, e.g. always upright)."""
    d = np.asarray(heads, dtype=float).reshape(-1, 3)[:, :2] - np.asarray(hips, dtype=float).reshape(-1, 3)[:, :2]
    d = d[np.isfinite(d).all(axis=1)]
    d = d[np.linalg.norm(d, axis=1) > 0.10] if len(d) else d
    if not len(d):
        return 0.0
    return float(math.atan2(float(np.median(d[:, 1])), float(np.median(d[:, 0]))))


def _rot(yaw: float, x: float, y: float) -> tuple[float, float]:
    c, s = math.cos(yaw), math.sin(yaw)
    return c * x - s * y, s * x + c * y


def _room(centre: np.ndarray, floor: float, ceiling: float) -> list[Geom]:
    cx, cy = float(centre[0]), float(centre[1])
    hx, hy = ROOM_SIZE[0] / 2, ROOM_SIZE[1] / 2
    mid, half_h, t = 0.5 * (floor + ceiling), 0.5 * (ceiling - floor), 0.02
    return [
        Geom("world_floor", "box", (hx, hy, t), (cx, cy, floor - t), (1, 1, 1, 1), "room", texture="world_carpet"),
        Geom("world_ceiling", "box", (hx, hy, t), (cx, cy, ceiling + t), (1, 1, 1, 1), "room",
             texture="world_ceiling"),
        Geom("world_wall_px", "box", (t, hy, half_h), (cx + hx + t, cy, mid), (1, 1, 1, 1), "room", texture="world_wall"),
        Geom("world_wall_nx", "box", (t, hy, half_h), (cx - hx - t, cy, mid), (1, 1, 1, 1), "room", texture="world_wall"),
        Geom("world_wall_py", "box", (hx, t, half_h), (cx, cy + hy + t, mid), (1, 1, 1, 1), "room", texture="world_wall"),
        Geom("world_wall_ny", "box", (hx, t, half_h), (cx, cy - hy - t, mid), (1, 1, 1, 1), "room", texture="world_wall"),
    ]  # fmt: skip


def _crib(centre: np.ndarray, yaw: float, top: float) -> list[Geom]:
    cx, cy = float(centre[0]), float(centre[1])
    hx, hy = MATTRESS_SIZE[0] / 2, MATTRESS_SIZE[1] / 2
    geoms = [Geom("world_mattress", "box", (hx, hy, MATTRESS_THICKNESS / 2), (cx, cy, top - MATTRESS_THICKNESS / 2),
                  (1, 1, 1, 1), "mattress", (0.0, 0.0, yaw), "world_sheet")]  # fmt: skip
    bottom = top - MATTRESS_THICKNESS  # the slats stand on the crib's base, under the mattress
    rail_z = top + RAIL_ABOVE_MATTRESS
    half_bar = 0.5 * (rail_z - bottom)
    gx, gy = hx + SLAT_RADIUS + 0.005, hy + SLAT_RADIUS + 0.005  # the slats stand just outside the mattress
    boxes = []  # (centre in the crib's frame, half-extents): posts, top rails, slats
    for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        boxes.append(((sx * gx, sy * gy, bottom + half_bar + 0.05), (0.025, 0.025, half_bar + 0.05)))
    for x, y, size in ((0, gy, (gx, 0.02, 0.025)), (0, -gy, (gx, 0.02, 0.025)), (gx, 0, (0.02, gy, 0.025)),
                       (-gx, 0, (0.02, gy, 0.025))):  # fmt: skip
        boxes.append(((x, y, rail_z), size))
    for length, fixed, along_x in ((gx, gy, True), (gy, gx, False)):
        n = int(2 * length / SLAT_PITCH)
        for o in (np.arange(n) - (n - 1) / 2) * SLAT_PITCH:
            for side in (1, -1):
                x, y = (float(o), side * fixed) if along_x else (side * fixed, float(o))
                boxes.append(((x, y, bottom + half_bar), (SLAT_RADIUS, SLAT_RADIUS, half_bar)))
    # one mesh for all the wood: software GL pays per drawn geom (54 boxes cost ~5x one mesh of them)
    vertices, faces = _boxes_mesh(boxes, yaw, (cx, cy))
    geoms.append(Geom("world_crib_frame", "mesh", (), (0.0, 0.0, 0.0), WOOD, "crib", vertices=vertices, faces=faces))
    return geoms


_BOX_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
#: the 12 triangles of a box over `_BOX_CORNERS`, wound counter-clockwise seen from outside
_BOX_FACES = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                       [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])  # fmt: skip


def _boxes_mesh(boxes, yaw: float, centre: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) vertices and (F, 3) faces of boxes ((centre, half-extents) in a frame turned by `yaw` about +z and
    placed at `centre`), in the world."""
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    verts = [(np.asarray(p) + _BOX_CORNERS * np.asarray(h)) @ rot.T + (*centre, 0.0) for p, h in boxes]
    faces = [_BOX_FACES + 8 * i for i in range(len(boxes))]
    return np.vstack(verts), np.vstack(faces)


def _mobile(centre: np.ndarray, z: float, ceiling: float) -> list[Geom]:
    """A mobile over the body: a string from the ceiling, a cross of two sticks and four shapes hanging from it."""
    cx, cy = float(centre[0]), float(centre[1])
    arm, hang = 0.15, 0.10
    stick_z = min(z + hang + 0.1, ceiling - 0.05)  # the shapes (at most 10 cm tall) hang from the threads, above z
    string = 0.5 * (ceiling - stick_z)
    # boxes, not spheres: a tessellated sphere or capsule costs software GL ~10x a box; the string, the sticks
    # and the threads are one mesh (one draw call)
    frame = [((0.0, 0.0, stick_z + string), (0.003, 0.003, string)), ((0.0, 0.0, stick_z), (arm, 0.006, 0.006)),
             ((0.0, 0.0, stick_z), (0.006, arm, 0.006))]  # fmt: skip
    ends = ((arm, 0), (0, arm), (-arm, 0), (0, -arm))
    frame += [((dx, dy, stick_z - hang / 2), (0.002, 0.002, hang / 2)) for dx, dy in ends]
    vertices, faces = _boxes_mesh(frame, 0.0, (cx, cy))
    geoms = [Geom("world_mobile_frame", "mesh", (), (0.0, 0.0, 0.0), (0.92, 0.88, 0.80, 1.0), "mobile",
                  vertices=vertices, faces=faces)]  # fmt: skip
    shapes = ((0.045, 0.045, 0.045), (0.04, 0.015, 0.05), (0.05, 0.05, 0.03), (0.05, 0.02, 0.045))
    for i, (size, (dx, dy)) in enumerate(zip(shapes, ends)):
        geoms.append(Geom(f"world_mobile_toy{i}", "box", size, (cx + dx, cy + dy, stick_z - hang - size[2]),
                          MOBILE_COLOURS[i], "mobile", (0.3 * i, 0.2, 0.4 * i)))  # fmt: skip
    return geoms


def _toys(centre: np.ndarray, yaw: float, top: float, crib: bool) -> list[Geom]:
    cx, cy = float(centre[0]), float(centre[1])
    if crib:  # a soft ball and a block by the feet, at the mattress's side
        spots = ((-0.45, 0.22, "sphere", (0.05,), MOBILE_COLOURS[2]), (-0.50, -0.22, "box", (0.04, 0.04, 0.04),
                 MOBILE_COLOURS[1]))  # fmt: skip
    else:  # a ball, a block and a ring on the floor around the body
        spots = ((0.45, 0.30, "sphere", (0.07,), MOBILE_COLOURS[0]), (0.40, -0.35, "box", (0.06, 0.06, 0.06),
                 MOBILE_COLOURS[1]), (-0.35, 0.40, "cylinder", (0.06, 0.03), MOBILE_COLOURS[3]))  # fmt: skip
    out = []
    for i, (x, y, kind, size, rgba) in enumerate(spots):
        px, py = _rot(yaw, x, y)
        lift = size[0] if kind == "sphere" else size[-1]
        out.append(Geom(f"world_toy{i}", kind, size, (cx + px, cy + py, top + lift), rgba, "toy", (0.0, 0.0, yaw)))
    return out


def _caregiver(centre: np.ndarray, yaw: float, top: float) -> list[Geom]:
    """A seated adult stand-in 0.9 m in front of the body, facing it: torso (a capsule), head, lap (a box)."""
    cx, cy = float(centre[0]), float(centre[1])
    px, py = _rot(yaw, 0.9, 0.0)
    x, y = cx + px, cy + py
    face = yaw + math.pi
    skin, shirt, trousers = (0.85, 0.68, 0.56, 1.0), (0.30, 0.50, 0.65, 1.0), (0.25, 0.25, 0.35, 1.0)
    tx, ty = _rot(face, 0.25, 0.0)
    return [
        Geom("world_caregiver_torso", "capsule", (0.16, 0.22), (x, y, top + 0.42), shirt, "caregiver"),
        Geom("world_caregiver_head", "sphere", (0.11,), (x, y, top + 0.92), skin, "caregiver"),
        Geom("world_caregiver_lap", "box", (0.22, 0.17, 0.08), (x + tx, y + ty, top + 0.08), trousers, "caregiver",
             (0.0, 0.0, face)),
    ]  # fmt: skip


# -- MJCF ------------------------------------------------------------------------------------------------------


def _f(values: Sequence[float]) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


def mjcf_fragments(world: World, *, group: int = 0) -> tuple[str, str]:
    """(asset XML, worldbody XML) of `world` for a MuJoCo model: textures and materials, then static geoms that
    never collide (contype/conaffinity 0: the embodiment's own support carries the body) and the lights, all in
    geom group `group`. Empty strings for ``"none"``. Names start with ``world_``."""
    if world.kind == "none":
        return "", ""
    assets = []
    for t in world.textures:
        assets.append(f'<texture name="{t.name}" type="2d" builtin="{t.builtin}" rgb1="{_f(t.rgb1)}" '
                      f'rgb2="{_f(t.rgb2)}" width="64" height="64"/>')  # fmt: skip
        assets.append(f'<material name="{t.name}" texture="{t.name}" texrepeat="{_f(t.repeat)}" texuniform="true" '
                      f'emission="{t.emission:.3g}" specular="0" shininess="0"/>')  # fmt: skip
    body = []
    for g in world.geoms:
        mat = f' material="{g.texture}"' if g.texture else ""
        if g.kind == "mesh":
            assets.append(f'<mesh name="{g.name}" vertex="{_f(np.ravel(g.vertices))}" '
                          f'face="{" ".join(str(int(i)) for i in np.ravel(g.faces))}"/>')  # fmt: skip
            body.append(f'<geom name="{g.name}" type="mesh" mesh="{g.name}" rgba="{_f(g.rgba)}"{mat} contype="0" '
                        f'conaffinity="0" group="{group}" mass="0"/>')  # fmt: skip
            continue
        euler = f' euler="{_f(g.euler)}"' if any(g.euler) else ""
        body.append(f'<geom name="{g.name}" type="{g.kind}" size="{_f(g.size)}" pos="{_f(g.pos)}"{euler} '
                    f'rgba="{_f(g.rgba)}"{mat} contype="0" conaffinity="0" group="{group}" mass="0"/>')  # fmt: skip
    for light in world.lights:
        body.append(f'<light name="{light.name}" pos="{_f(light.pos)}" dir="{_f(light.direction)}" '
                    f'diffuse="{_f([light.diffuse] * 3)}" specular="0 0 0" castshadow="false"/>')  # fmt: skip
    return "\n".join(assets), "\n".join(body)


# -- measure ---------------------------------------------------------------------------------------------------


def edge_fraction(rgb: np.ndarray) -> float:
    """Fraction of an (H, W, 3) image's pixels on an edge: the grey level (mean of R, G, B) changes by more than
    `EDGE_LEVEL` to the right or the lower neighbour."""
    grey = np.asarray(rgb, dtype=np.float32)[..., :3].mean(axis=-1)
    if grey.shape[0] < 2 or grey.shape[1] < 2:
        return 0.0
    edge = np.zeros(grey.shape, dtype=bool)
    edge[:, :-1] |= np.abs(np.diff(grey, axis=1)) > EDGE_LEVEL
    edge[:-1, :] |= np.abs(np.diff(grey, axis=0)) > EDGE_LEVEL
    return float(edge.mean())


def image_structure(rgb: np.ndarray) -> bool:
    """Whether an eye image "has structure": at least `STRUCTURE_FRACTION` of its pixels on an edge (a blank,
    a flat sky or a smooth gradient has none)."""
    return edge_fraction(rgb) >= STRUCTURE_FRACTION
