import numpy as np
import pytest

from coordar.errors import InputError
from coordar.geometry.transforms import make_transform
from coordar.types import RGBDView


def make_view(**overrides):
    H, W = 32, 40
    depth = np.full((H, W), 0.8, np.float32)
    mask = np.zeros((H, W), bool)
    mask[8:24, 10:30] = True
    kwargs = dict(rgb=np.zeros((H, W, 3), np.uint8), depth=depth, mask=mask,
                  K=np.array([[50.0, 0, 20], [0, 50.0, 16], [0, 0, 1]]))
    kwargs.update(overrides)
    return RGBDView(**kwargs)


def test_save_load_round_trip(tmp_path):
    T = make_transform(np.eye(3), [0.1, 0.2, 0.9])
    view = make_view(T_cam_obj=T)
    view.save(tmp_path / "v.npz")
    back = RGBDView.load(tmp_path / "v.npz")
    np.testing.assert_array_equal(back.depth, view.depth)
    np.testing.assert_array_equal(back.mask, view.mask)
    np.testing.assert_allclose(back.T_cam_obj, T)
    assert back.T_world_cam is None


@pytest.mark.parametrize("overrides, message", [
    (dict(depth=np.full((32, 40), 800.0, np.float32)), "millimetres"),
    (dict(depth=np.zeros((32, 40), np.float32)), "no valid"),
    (dict(mask=np.zeros((32, 40), bool)), "fewer than"),
    (dict(mask=np.ones((10, 10), bool)), "does not match"),
    (dict(rgb=np.zeros((32, 40, 3), np.float32)), "uint8"),
    (dict(K=np.array([[-1.0, 0, 1], [0, 1.0, 1], [0, 0, 1]])), "focal"),
    (dict(T_cam_obj=np.diag([2.0, 1, 1, 1])), "T_cam_obj"),
    (dict(depth=np.full((32, 40), np.inf, np.float32)), "NaN or inf"),
])
def test_bad_views_refused(overrides, message):
    with pytest.raises(InputError, match=message):
        make_view(**overrides)


def test_load_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        RGBDView.load(tmp_path / "nope.npz")
