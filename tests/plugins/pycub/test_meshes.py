"""Simplified visual meshes: vertex clustering keeps the shape (within a cell) with far fewer triangles."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np


def test_clustering_keeps_the_shape_with_fewer_triangles(files, tmp_path):
    from egosim_pycub import meshes

    v, f = meshes.read_obj(files.meshes / "visual" / "full_l_hand.obj")  # metres, ~19k triangles
    v2, f2 = meshes.cluster(v, f, 0.005)
    assert len(f2) < 0.2 * len(f)
    assert f2.min() == 0 and f2.max() == len(v2) - 1  # compact, valid indices
    assert np.all(f2[:, 0] != f2[:, 1]) and np.all(f2[:, 1] != f2[:, 2])  # no collapsed triangles
    np.testing.assert_allclose(v2.min(axis=0), v.min(axis=0), atol=0.005)
    np.testing.assert_allclose(v2.max(axis=0), v.max(axis=0), atol=0.005)
    # every original vertex has a simplified vertex within one cell diagonal
    sample = v[:: max(1, len(v) // 300)]
    nearest = np.min(np.linalg.norm(sample[:, None] - v2[None], axis=2), axis=1)
    assert nearest.max() < 0.005 * np.sqrt(3)
    meshes.write_obj(tmp_path / "hand.obj", v2, f2)
    v3, f3 = meshes.read_obj(tmp_path / "hand.obj")
    np.testing.assert_allclose(v3, v2, atol=1e-5)
    np.testing.assert_array_equal(f3, f2)
    same_v, same_f = meshes.cluster(v, f, 0.0)
    assert same_f is f and same_v is v


def test_obj_polygons_and_negative_indices(tmp_path):
    from egosim_pycub import meshes

    (tmp_path / "quad.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1/1 2/2 3/3 4/4\nf -4 -3 -1\n")
    v, f = meshes.read_obj(tmp_path / "quad.obj")
    assert v.shape == (4, 3)
    np.testing.assert_array_equal(f, [[0, 1, 2], [0, 2, 3], [0, 1, 3]])


def test_urdf_points_visuals_at_simplified_copies(files):
    from egosim_pycub import data

    text = data.pybullet_urdf_text(files, cell=0.005)
    visuals = re.findall(r'filename="([^"]+)" scale="([^"]+)"', text)
    simplified = [path for path, _ in visuals if "egosim_pycub_visual_" in path]
    assert len(simplified) >= 80  # every visual mesh; the collision meshes stay pyCub's convex decompositions
    assert all(path.endswith("_5mm.obj") for path in simplified)
    assert any("_vhacd.obj" in path for path, _ in visuals)
    assert "package://" not in text


def test_simplified_meshes_are_made_again_when_removed(files):
    import shutil

    from egosim_pycub import data

    first = re.findall(r'filename="([^"]+_5mm\.obj)"', data.pybullet_urdf_text(files, cell=0.005))
    shutil.rmtree(data._simplified_dir())
    second = re.findall(r'filename="([^"]+_5mm\.obj)"', data.pybullet_urdf_text(files, cell=0.005))
    assert len(second) == len(first) and all(Path(p).exists() for p in second)
