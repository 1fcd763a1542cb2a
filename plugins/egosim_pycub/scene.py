"""The robot's visual meshes as scene entities (``/scene/body``, `egosim.streams.McapSink.write_scene`).

Read from the URDF the replay loaded (absolute OBJ paths, `<visual><origin>`, mesh scale, material colour), one
entity per ``/tf`` link with its meshes in that link's URDF frame, vertex-clustered (`meshes.cluster`) at
`SCENE_CELL_M` so the geometry stays a few MB at most in the MCAP while the silhouette is kept.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Collection
from pathlib import Path
from typing import Any

import numpy as np

from egosim_pycub.meshes import cluster, read_obj

#: Vertex-clustering cell of the meshes drawn in Foxglove (m).
SCENE_CELL_M = 0.008
GREY = (0.75, 0.75, 0.78, 1.0)


def _floats(text: str | None, default: str) -> np.ndarray:
    return np.array([float(x) for x in (text or default).split()])


def urdf_entities(urdf: Path, frames: Collection[str], cell_m: float = SCENE_CELL_M) -> list[dict[str, Any]]:
    """One entity per link in `frames` that has mesh visuals (other visuals are left out)."""
    from scipy.spatial.transform import Rotation

    root = ET.parse(urdf).getroot()
    colours = {m.get("name"): _floats(c.get("rgba"), "0.75 0.75 0.78 1")
               for m in root.iter("material") if (c := m.find("color")) is not None}  # fmt: skip
    cache: dict[tuple[str, float], tuple[np.ndarray, np.ndarray]] = {}
    entities = []
    for link in root.iter("link"):
        name = link.get("name")
        if name not in frames:
            continue
        primitives = []
        for vis in link.findall("visual"):
            mesh = vis.find("geometry/mesh")
            if mesh is None or not mesh.get("filename", "").endswith(".obj"):
                continue
            path = Path(mesh.get("filename", ""))
            if not path.is_file():
                continue
            scale = _floats(mesh.get("scale"), "1 1 1")
            key = (str(path), float(scale.max()))
            if key not in cache:
                v, f = read_obj(path)
                cache[key] = cluster(v * scale, f, cell_m)
            v, f = cache[key]
            if not len(f):
                continue
            origin = vis.find("origin")
            xyz = _floats(origin.get("xyz") if origin is not None else None, "0 0 0")
            rpy = _floats(origin.get("rpy") if origin is not None else None, "0 0 0")
            x, y, z, w = Rotation.from_euler("xyz", rpy).as_quat()
            material = vis.find("material")
            colour = colours.get(material.get("name")) if material is not None else None
            if material is not None and (c := material.find("color")) is not None:
                colour = _floats(c.get("rgba"), "0.75 0.75 0.78 1")
            primitives.append({"shape": "mesh", "position": xyz.tolist(), "quaternion_wxyz": [w, x, y, z],
                               "color": list(colour if colour is not None else GREY), "vertices": v, "faces": f})  # fmt: skip
        if primitives:
            entities.append({"id": f"body:{name}", "frame_id": name, "primitives": primitives})
    return entities
