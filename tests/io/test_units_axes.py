"""Units and axis conventions: the rotations are proper, invertible, and match Pose2Sim's zup2yup."""

from __future__ import annotations

import numpy as np
import pytest
from egosim.errors import InputError
from egosim.io.units import from_z_up, guess_unit, to_z_up, unit_scale


@pytest.mark.parametrize("up", ["x", "y", "z", "-x", "-y", "-z", "+y"])
def test_up_axis_becomes_z_with_a_proper_rotation(up):
    basis = np.eye(3)
    rotated = to_z_up(basis, up)  # rows are the images of the x, y, z unit vectors
    assert np.isclose(np.linalg.det(rotated), 1.0)
    sign = -1.0 if up.startswith("-") else 1.0
    axis = "xyz".index(up.lstrip("+-"))
    np.testing.assert_allclose(rotated[axis], [0, 0, sign])
    np.testing.assert_allclose(from_z_up(rotated, up), basis, atol=1e-12)


def test_y_up_rule_is_the_inverse_of_pose2sim_zup2yup():
    zup = np.array([[1.0, 2.0, 3.0]])
    yup = zup[:, [1, 2, 0]]  # Pose2Sim: X'=Y, Y'=Z, Z'=X
    np.testing.assert_allclose(to_z_up(yup, "y"), zup)


def test_nan_survives_rotation():
    pts = np.array([[np.nan, 1.0, 2.0]])
    assert np.isnan(to_z_up(pts, "y")).any()


@pytest.mark.parametrize(("scale", "unit"), [(1.0, "m"), (100.0, "cm"), (1000.0, "mm")])
@pytest.mark.parametrize("height", [0.55, 1.8])  # an infant and an adult
def test_unit_guess_from_body_size(scale, unit, height):
    rng = np.random.default_rng(0)
    body = rng.uniform(0, 1, (20, 25, 3)) * np.array([0.3, 0.2, height])
    assert guess_unit(body * scale) == unit


def test_unit_names():
    assert unit_scale("MM") == 0.001 and unit_scale("metres") == 1.0 and unit_scale("in") == 0.0254
    with pytest.raises(InputError, match="unknown length unit"):
        unit_scale("furlong")
    with pytest.raises(InputError, match="up axis"):
        to_z_up(np.zeros((1, 3)), "w")
