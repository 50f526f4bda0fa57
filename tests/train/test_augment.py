"""Augmentations keep the geometry exact and do what they say."""

import numpy as np
import torch

from coordar.geometry.roc import query_roc_map, reference_roc_map
from coordar.nn.inputs import normalise_rgb, xyz_map
from coordar.train.augment import corrupt_patches, crop_jitter, noisy_depth, prepare_batch
from coordar.train.config import AugmentConfig
from coordar.train.data import PairTensors
from coordar.train.synthetic import make_pairs

PAIRS = PairTensors(make_pairs(4, seed=2))


def test_convention_crop_jitter_updates_K_exactly():
    raw = PAIRS.batch(torch.arange(2))
    scale = torch.tensor([1.0, 1.1])
    shift = torch.tensor([[3.0, -2.0], [0.0, 0.0]])
    rgb, depth, mask, K = crop_jitter(raw["qry_rgb"].float(), raw["qry_depth"], raw["qry_mask"],
                                      raw["qry_K"], scale, shift)
    # integer shift, no zoom: pixels move by exactly (3, -2)
    assert torch.equal(depth[0, 10:100, 13:110], raw["qry_depth"][0, 12:102, 10:107])
    # any zoom: a valid new pixel back-projects with K' onto the surface the old view saw,
    # i.e. the same 3D point set (compare the median points of the two maps)
    for b in range(2):
        new = xyz_map(depth[b:b + 1], K[b:b + 1])[0][mask[b]]
        old = xyz_map(raw["qry_depth"][b:b + 1], raw["qry_K"][b:b + 1])[0][raw["qry_mask"][b]]
        assert torch.allclose(new.median(0).values, old.median(0).values, atol=2e-3)


def test_no_augmentation_target_equals_numpy_query_roc_map():
    raw = PAIRS.batch(torch.arange(4))
    inputs, target = prepare_batch(raw, AugmentConfig.none(), torch.Generator().manual_seed(0))
    T = raw["T_ref_query"].double().numpy()
    for b in range(4):
        a = {k: v[b].numpy() for k, v in raw.items()}
        _, _, frame = reference_roc_map(a["ref_depth"], a["ref_mask"], a["ref_K"])
        roc, valid = query_roc_map(a["qry_depth"], a["qry_mask"], a["qry_K"], T[b], frame)
        np.testing.assert_allclose(target[b, :3].permute(1, 2, 0).numpy(), roc, atol=2e-4)
        np.testing.assert_array_equal(target[b, 3].numpy() > 0.5, valid)
    # background cleaned by the mask (as zoom_in does at inference)
    black = normalise_rgb(torch.zeros(1, 1, 1, 3)).view(3)
    bg = inputs.qry_rgb.permute(0, 2, 3, 1)[~raw["qry_mask"]]  # (N, 3)
    assert torch.allclose(bg, black.expand_as(bg), atol=1e-5)


def test_full_augmentation_shapes_and_determinism():
    raw = PAIRS.batch(torch.arange(4))
    a = prepare_batch(raw, AugmentConfig(), torch.Generator().manual_seed(5))
    b = prepare_batch(raw, AugmentConfig(), torch.Generator().manual_seed(5))
    for x, y in zip((a[0].ref_rgb, a[0].ref_roc, a[0].qry_rgb, a[0].qry_geo, a[1]),
                    (b[0].ref_rgb, b[0].ref_roc, b[0].qry_rgb, b[0].qry_geo, b[1])):
        assert x.shape[0] == 4 and x.dtype == torch.float32 and torch.equal(x, y)
    assert a[1].shape == (4, 4, 128, 128)


def test_reference_corruption_masks_out_patches():
    roc4 = torch.ones(8, 4, 64, 64)
    out = corrupt_patches(roc4, AugmentConfig(p_ref_corruption=1.0),
                          torch.Generator().manual_seed(0))
    holes = (out[:, 3] == 0).flatten(1).sum(1)
    assert (holes > 0).all() and (holes < 64 * 64).all()
    assert torch.equal(out[:, :3] == 0, (out[:, 3:] == 0).expand(-1, 3, -1, -1))


def test_depth_noise_keeps_invalid_invalid():
    d = torch.zeros(1, 32, 32)
    d[0, 8:24, 8:24] = 0.5
    n = noisy_depth(d, AugmentConfig(depth_dropout=0.1), torch.Generator().manual_seed(0))
    assert (n[d == 0] == 0).all()
    inside = n[d > 0]
    assert (inside == 0).any() and (inside[inside > 0] - 0.5).abs().max() < 0.02
