"""Small geometric queries on a posed model."""

from __future__ import annotations

import mujoco
import numpy as np


def lowest_point(m: mujoco.MjModel, d: mujoco.MjData, bodies: list[int] | None = None) -> float:
    """Lowest world z of the geoms of `bodies` (default: all but the world), after kinematics."""
    low = np.inf
    for g in range(m.ngeom):
        if m.geom_bodyid[g] == 0 or (bodies is not None and m.geom_bodyid[g] not in bodies):
            continue
        c, rot, size = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3), m.geom_size[g]
        kind = m.geom_type[g]
        if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            z = c[2] - size[0]
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            z = c[2] - abs(rot[2, 2]) * size[1] - size[0]
        elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
            z = c[2] - abs(rot[2, 2]) * size[1] - np.hypot(rot[2, 0], rot[2, 1]) * size[0]
        else:  # box
            z = c[2] - np.abs(rot[2, :]) @ size[:3]
        low = min(low, z)
    return float(low)
