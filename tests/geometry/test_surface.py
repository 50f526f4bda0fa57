"""Surface sampling: points on the mesh, spread by area."""

import numpy as np
import pytest

from coordar.errors import InputError
from coordar.geometry.surface import sample_surface


def test_points_lie_on_the_mesh_and_follow_the_area():
    # a 3 x 1 rectangle (two triangles) beside a 1 x 1 square far away: area 3 : 1
    v = np.array([[0, 0, 0], [3, 0, 0], [3, 1, 0], [0, 1, 0],
                  [10, 0, 5], [11, 0, 5], [11, 1, 5], [10, 1, 5]], float)
    f = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    pts = sample_surface(v, f, 20000, np.random.default_rng(0))
    on_rect = np.abs(pts[:, 2]) < 1e-12
    assert (on_rect | (np.abs(pts[:, 2] - 5) < 1e-12)).all()
    assert on_rect.mean() == pytest.approx(0.75, abs=0.01)
    r = pts[on_rect]
    assert r[:, 0].min() >= 0 and r[:, 0].max() <= 3 and r[:, 1].min() >= 0 and r[:, 1].max() <= 1
    assert r[:, 0].mean() == pytest.approx(1.5, abs=0.03)  # uniform over the rectangle
    np.testing.assert_array_equal(pts, sample_surface(v, f, 20000, np.random.default_rng(0)))


def test_bad_meshes_are_refused():
    v = np.zeros((3, 3))
    with pytest.raises(InputError, match="no area"):
        sample_surface(v, np.array([[0, 1, 2]]), 5, np.random.default_rng(0))
    with pytest.raises(InputError, match="faces"):
        sample_surface(np.eye(3), np.array([[0, 1, 3]]), 5, np.random.default_rng(0))
