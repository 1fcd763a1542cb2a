"""Simplified visual meshes for the eye cameras: vertex clustering of pyCub's 400k-triangle OBJ meshes.

The eye cameras render a few thousand pixels, but the renderer's cost grows with the scene's triangle count
(pyCub's visual meshes hold ~400,000 triangles, many under a millimetre). Vertex clustering snaps every vertex to
a grid cell of `cell` metres, merges the vertices that share a cell (at their mean) and drops the triangles that
collapse. At a 3 mm cell the silhouettes an eye sees at 64 × 64 px are unchanged, at a fraction of the triangles.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def read_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and triangles (F, 3, 0-based) of a Wavefront OBJ (polygons are fanned into triangles)."""
    lines = path.read_text().splitlines()
    v_lines = [line[2:] for line in lines if line.startswith("v ")]
    f_lines = [line[2:] for line in lines if line.startswith("f ")]
    v = np.array(" ".join(v_lines).split(), dtype=float).reshape(-1, 3) if v_lines else np.zeros((0, 3))
    tokens = " ".join(f_lines).split()
    if "/" not in " ".join(f_lines) and len(tokens) == 3 * len(f_lines):  # plain triangles (pyCub's meshes)
        f = np.array(tokens, dtype=np.int64).reshape(-1, 3)
    else:
        faces = []
        for line in f_lines:
            idx = [int(tok.split("/")[0]) for tok in line.split()]
            faces.extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
        f = np.array(faces, dtype=np.int64).reshape(-1, 3)
    f = np.where(f < 0, f + len(v), f - 1)  # OBJ indices are 1-based, negative ones count from the end
    return v, f


def cluster(vertices: np.ndarray, faces: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering on a grid of `cell` (in the mesh's own units); keeps triangle orientation."""
    if cell <= 0 or len(faces) == 0:
        return vertices, faces
    keys = np.floor(vertices / cell).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    merged = np.zeros((len(counts), 3))
    np.add.at(merged, inverse, vertices)
    merged /= counts[:, None]
    tri = inverse[faces]
    keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
    tri = tri[keep]
    _, first = np.unique(np.sort(tri, axis=1), axis=0, return_index=True)  # two-sided duplicates collapse too
    tri = tri[np.sort(first)]
    used, tri = np.unique(tri, return_inverse=True)
    return merged[used], tri.reshape(-1, 3)


def write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    text = ("v %.6g %.6g %.6g\n" * len(vertices)) % tuple(vertices.ravel())
    text += ("f %d %d %d\n" * len(faces)) % tuple((faces + 1).ravel().tolist())
    path.write_text(text)


def simplify(source: Path, target: Path, cell: float) -> tuple[int, int]:
    """Write the clustered copy of `source` to `target`; returns (triangles before, after)."""
    v, f = read_obj(source)
    v2, f2 = cluster(v, f, cell)
    write_obj(target, v2, f2)
    return len(f), len(f2)
