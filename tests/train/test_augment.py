"""Augmentations keep the geometry exact and do what they say."""

from dataclasses import replace

import numpy as np
import torch

from coordar.geometry.camera import ROLL_90
from coordar.geometry.roc import query_roc_map, reference_roc_map
from coordar.nn.inputs import normalise_rgb, xyz_map
from coordar.train.augment import corrupt_patches, crop_jitter, noisy_depth, prepare_batch
from coordar.train.config import AugmentConfig
from coordar.train.data import PairTensors
from coordar.train.synthetic import make_pairs

PAIRS = PairTensors(make_pairs(4, seed=2))
ROLL_90_T = torch.from_numpy(ROLL_90).float()  # the quarter turn's camera frame, as a tensor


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


def test_a_rolled_query_turns_its_target_with_its_pixels_and_four_turns_undo_it():
    from coordar.nn.inputs import make_inputs, target_roc
    from coordar.train.augment import roll_queries

    raw = PAIRS.batch(torch.arange(4))
    frames = make_inputs(raw["ref_rgb"].float(), raw["ref_depth"], raw["ref_mask"], raw["ref_K"],
                         raw["qry_rgb"].float(), raw["qry_depth"], raw["qry_mask"],
                         raw["qry_K"]).ref_frames

    def target(b):
        return target_roc(b["qry_depth"], b["qry_mask"], b["qry_K"], b["T_ref_query"], frames)

    before = target(raw)
    turns = torch.tensor([0, 1, 2, 3])
    rolled = roll_queries(raw, turns)
    after = target(rolled)
    for i, k in enumerate(turns.tolist()):
        # every query pixel moved, its point in the reference frame did not
        assert torch.allclose(after[i], torch.rot90(before[i], k, dims=(1, 2)), atol=1e-5)
        assert torch.equal(rolled["qry_rgb"][i], torch.rot90(raw["qry_rgb"][i], k, dims=(0, 1)))
    # the relative pose turned about the query's viewing axis by k quarters
    turn = raw["T_ref_query"][3, :3, :3].T @ rolled["T_ref_query"][3, :3, :3]
    assert torch.allclose(turn, ROLL_90_T.T @ ROLL_90_T.T @ ROLL_90_T.T, atol=1e-6)
    assert torch.equal(raw["qry_rgb"], PAIRS.batch(torch.arange(4))["qry_rgb"])  # not in place
    back = roll_queries(rolled, (4 - turns) % 4)
    for key in ("qry_rgb", "qry_depth", "qry_mask"):
        assert torch.equal(back[key], raw[key])
    assert torch.allclose(back["qry_K"], raw["qry_K"]) and torch.allclose(
        back["T_ref_query"], raw["T_ref_query"], atol=1e-6)


def test_roll_is_off_by_default_and_drawn_when_asked():
    raw = PAIRS.batch(torch.arange(4))
    plain = prepare_batch(raw, AugmentConfig.none(), torch.Generator().manual_seed(1))[1]
    assert AugmentConfig().p_roll == 0.0
    rolled = prepare_batch(raw, replace(AugmentConfig.none(), p_roll=1.0),
                           torch.Generator().manual_seed(1))[1]
    changed = [not torch.equal(a, b) for a, b in zip(plain, rolled)]
    assert all(changed)  # each query turned by 1-3 quarters


def test_a_quarter_turn_of_a_wide_view_moves_every_point_with_its_pixel():
    from coordar.train.augment import quarter_turn

    g = torch.Generator().manual_seed(4)
    H, W = 6, 9
    depth = 0.5 + torch.rand(1, H, W, generator=g)
    K = torch.tensor([[[7.0, 0.0, 4.3], [0.0, 6.5, 2.2], [0.0, 0.0, 1.0]]])
    rgb = torch.randint(0, 255, (1, H, W, 3), generator=g, dtype=torch.uint8)
    _, depth2, mask2, K2, _ = quarter_turn(rgb, depth, depth > 0, K,
                                           torch.eye(4, dtype=torch.float64)[None])
    assert depth2.shape == (1, W, H) and mask2.all()
    before, after = xyz_map(depth, K)[0], xyz_map(depth2, K2)[0]  # (H, W, 3), (W, H, 3)
    for v in range(H):
        for u in range(W):  # pixel (u, v) is now (v, W - 1 - u), its point turned by ROLL_90
            assert torch.allclose(after[W - 1 - u, v], ROLL_90_T @ before[v, u], atol=1e-5)
