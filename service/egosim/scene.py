"""An embodiment's geometry as scene entities for `McapSink.write_scene` (``/scene/body``, docs/formats.md).

`mujoco_entities` reads a compiled MuJoCo model by its attributes only (``geom_type``, ``geom_size``, …; MuJoCo's
``mjtGeom`` numbers), so this module never imports MuJoCo: a MuJoCo-based plugin hands its own ``mjModel`` in
from its `Embodiment.scene` hook. Each body with geometry becomes one entity in that body's frame (the ``/tf``
child frame of the same name), so Foxglove's 3D panel moves it with ``/tf``.
"""

from __future__ import annotations

from collections.abc import Collection
from typing import Any

import numpy as np

# mjtGeom
_PLANE, _HFIELD, _SPHERE, _CAPSULE, _ELLIPSOID, _CYLINDER, _BOX, _MESH = range(8)
#: Geom groups MuJoCo's viewer shows by default; higher groups hold collision-only or helper geoms.
VISIBLE_GROUPS = (0, 1, 2)
#: A plane of unlimited size is drawn as a square of this side (m).
PLANE_SIDE_M = 3.0
PLANE_THICKNESS_M = 0.002


def _name(model: Any, body: int) -> str:
    return str(model.body(body).name) or ("world" if body == 0 else f"body{body}")


def mujoco_entities(model: Any, frames: Collection[str] | None = None, *, prefix: str = "body:",
                    groups: Collection[int] = VISIBLE_GROUPS) -> list[dict[str, Any]]:  # fmt: skip
    """One entity per body that has visible geoms (alpha > 0, group in `groups`), in the body's own frame.

    `frames`: the ``/tf`` child frames the plugin writes; geoms of other bodies are left out, except the world
    body's (frame ``world``: the floor or mattress). Heightfields are left out."""
    types = np.asarray(model.geom_type)
    sizes = np.asarray(model.geom_size, dtype=float)
    rgba = np.asarray(model.geom_rgba, dtype=float)
    matid = np.asarray(model.geom_matid)
    mat_rgba = np.asarray(model.mat_rgba, dtype=float) if int(getattr(model, "nmat", 0)) else None
    by_body: dict[int, list[dict[str, Any]]] = {}
    for g in range(int(model.ngeom)):
        colour = mat_rgba[matid[g]] if mat_rgba is not None and matid[g] >= 0 else rgba[g]
        if colour[3] <= 0 or int(model.geom_group[g]) not in groups:
            continue
        body = int(model.geom_bodyid[g])
        kind, size = int(types[g]), sizes[g]
        primitive: dict[str, Any] = {"position": np.asarray(model.geom_pos[g], dtype=float).tolist(),
                                     "quaternion_wxyz": np.asarray(model.geom_quat[g], dtype=float).tolist(),
                                     "color": [float(c) for c in colour]}  # fmt: skip
        if kind == _SPHERE:
            primitive.update(shape="sphere", size=[2 * size[0]] * 3)
        elif kind == _ELLIPSOID:
            primitive.update(shape="ellipsoid", size=(2 * size[:3]).tolist())
        elif kind in (_CAPSULE, _CYLINDER):
            primitive.update(shape="capsule" if kind == _CAPSULE else "cylinder",
                             size=[2 * size[0], 2 * size[0], 2 * size[1]])  # fmt: skip
        elif kind == _BOX:
            primitive.update(shape="box", size=(2 * size[:3]).tolist())
        elif kind == _PLANE:
            side = [2 * s if s > 0 else PLANE_SIDE_M for s in size[:2]]
            primitive.update(shape="box", size=[side[0], side[1], PLANE_THICKNESS_M])
        elif kind == _MESH and int(model.geom_dataid[g]) >= 0:
            mesh = int(model.geom_dataid[g])
            v0, nv = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
            f0, nf = int(model.mesh_faceadr[mesh]), int(model.mesh_facenum[mesh])
            primitive.update(shape="mesh", vertices=np.asarray(model.mesh_vert[v0:v0 + nv], dtype=float),
                             faces=np.asarray(model.mesh_face[f0:f0 + nf], dtype=np.int64))  # fmt: skip
        else:
            continue  # heightfields, SDFs
        by_body.setdefault(body, []).append(primitive)
    entities = []
    for body, primitives in sorted(by_body.items()):
        name = _name(model, body)
        frame = "world" if body == 0 else name
        if body != 0 and frames is not None and name not in frames:
            continue
        entities.append({"id": f"{prefix}{name}", "frame_id": frame, "primitives": primitives})
    return entities
