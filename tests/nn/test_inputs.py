"""The torch ROC maps match the numpy reference implementation in coordar.geometry.roc."""

import numpy as np
import torch

from coordar.geometry.camera import depth_to_xyz_map
from coordar.geometry.roc import estimate_roc_frame, query_roc_map, reference_roc_map, roc_map
from coordar.geometry.transforms import invert
from coordar.nn.inputs import (
    estimate_roc_frames, make_inputs, masked_median, normalise_rgb, roc_maps,
    target_roc, xyz_map,
)
from coordar.train.synthetic import make_pairs

PAIRS = make_pairs(3, size=64, seed=3)


def _t(key):
    return torch.from_numpy(PAIRS[key]).float() if PAIRS[key].dtype != bool else \
        torch.from_numpy(PAIRS[key])


def test_masked_median_is_numpy_median():
    g = torch.Generator().manual_seed(0)
    values = torch.randn(4, 51, 3, generator=g)
    valid = torch.rand(4, 51, generator=g) < 0.5
    valid[0, :] = False
    valid[0, :2] = True  # even count: mean of the two middle values
    med = masked_median(values, valid)
    for b in range(4):
        ref = np.median(values[b][valid[b]].numpy(), axis=0)
        np.testing.assert_allclose(med[b].numpy(), ref, rtol=0, atol=1e-6)


def test_xyz_map_matches_numpy():
    xyz = xyz_map(_t("ref_depth"), _t("ref_K"))
    for b in range(3):
        ref = depth_to_xyz_map(PAIRS["ref_depth"][b], PAIRS["ref_K"][b])
        np.testing.assert_allclose(xyz[b].numpy(), ref, atol=1e-6)


def test_convention_roc_frames_and_maps_match_geometry_roc():
    depth, mask, K = _t("ref_depth"), _t("ref_mask"), _t("ref_K")
    frames = estimate_roc_frames(depth, mask, K)
    T_ref_query = np.stack([PAIRS["ref_T_cam_obj"][b] @ invert(PAIRS["qry_T_cam_obj"][b])
                            for b in range(3)])
    target = target_roc(_t("qry_depth"), _t("qry_mask"), _t("qry_K"),
                        torch.from_numpy(T_ref_query).float(), frames)
    for b in range(3):
        roc, valid, frame = reference_roc_map(PAIRS["ref_depth"][b], PAIRS["ref_mask"][b],
                                              PAIRS["ref_K"][b])
        np.testing.assert_allclose(frames.center[b].numpy(), frame.center, atol=1e-5)
        np.testing.assert_allclose(float(frames.diameter[b]), frame.diameter, rtol=1e-5)
        q_roc, q_valid = query_roc_map(PAIRS["qry_depth"][b], PAIRS["qry_mask"][b],
                                       PAIRS["qry_K"][b], T_ref_query[b], frame)
        np.testing.assert_array_equal(target[b, 3].numpy() > 0.5, q_valid)
        np.testing.assert_allclose(target[b, :3].permute(1, 2, 0).numpy(), q_roc, atol=2e-4)


def test_make_inputs_shapes_and_query_geometry_in_own_frame():
    inputs = make_inputs(torch.from_numpy(PAIRS["ref_rgb"]), _t("ref_depth"), _t("ref_mask"),
                         _t("ref_K"), torch.from_numpy(PAIRS["qry_rgb"]), _t("qry_depth"),
                         _t("qry_mask"), _t("qry_K"))
    assert inputs.ref_rgb.shape == (3, 3, 64, 64) and inputs.ref_rgb.dtype == torch.float32
    assert inputs.ref_roc.shape == (3, 4, 64, 64) and inputs.qry_geo.shape == (3, 4, 64, 64)
    frame = estimate_roc_frame(PAIRS["qry_depth"][1], PAIRS["qry_mask"][1], PAIRS["qry_K"][1])
    own, _ = roc_map(PAIRS["qry_depth"][1], PAIRS["qry_mask"][1], PAIRS["qry_K"][1], frame)
    np.testing.assert_allclose(inputs.qry_geo[1, :3].permute(1, 2, 0).numpy(), own, atol=2e-4)


def test_normalise_rgb_layout():
    rgb = torch.zeros(1, 4, 5, 3, dtype=torch.uint8)
    rgb[..., 0] = 255
    x = normalise_rgb(rgb)
    assert x.shape == (1, 3, 4, 5)
    assert x[0, 0].min() > 2.0 and x[0, 1].max() < 0  # red channel high, green at its minimum
