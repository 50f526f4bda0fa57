"""CoordARNet: shapes through every module, prediction API, determinism, checkpoints."""

import json

import numpy as np
import pytest
import torch

from coordar.errors import CheckpointError, InputError
from coordar.nn.encoders import ConvStem, ViTEncoder
from coordar.nn.fusion import Fusion
from coordar.nn.inputs import make_inputs
from coordar.nn.model import CoordARConfig, CoordARNet, RocPrediction
from coordar.train.synthetic import make_pairs

PAIRS = make_pairs(2, seed=4)
KEYS = ["ref_rgb", "ref_depth", "ref_mask", "ref_K", "qry_rgb", "qry_depth", "qry_mask", "qry_K"]
ARGS = [PAIRS[k] for k in KEYS]


class V:
    """View ``i`` of the ``side`` ("ref" or "qry") of PAIRS: anything with rgb, depth, mask, K
    (as a CroppedView) will do."""

    def __init__(self, side, i):
        self.rgb, self.depth = PAIRS[f"{side}_rgb"][i], PAIRS[f"{side}_depth"][i]
        self.mask, self.K = PAIRS[f"{side}_mask"][i], PAIRS[f"{side}_K"][i]


def _inputs():
    return make_inputs(*[torch.from_numpy(a) for a in ARGS])


@pytest.fixture(scope="module")
def net():
    torch.manual_seed(0)
    return CoordARNet(CoordARConfig.tiny()).eval()


def test_encoder_and_fusion_shapes():
    assert ConvStem(3, 32)(torch.zeros(2, 3, 128, 128)).shape == (2, 64, 32)
    enc = ViTEncoder(4, 32, depth=1, heads=2, tokens=64)
    f = enc(torch.zeros(2, 4, 128, 128))
    assert f.shape == (2, 64, 32) and f.dtype == torch.float32
    fused = Fusion(32, depth=1, heads=2, tokens=64)(f, f, f)
    assert fused.shape == (2, 64, 32)


@pytest.mark.parametrize("query_geometry", [True, False])
def test_training_forward_shapes(query_geometry):
    net = CoordARNet(CoordARConfig.tiny(query_geometry=query_geometry))
    assert hasattr(net, "geo_encoder") == query_geometry
    inp = _inputs()
    cond = net.encode(inp.ref_rgb, inp.ref_roc, inp.qry_rgb, inp.qry_geo)
    assert cond.shape == (2, 64, 32)
    ids = torch.zeros(2, 64, dtype=torch.long)
    masked = torch.ones(2, 64, dtype=torch.bool)
    logits = net.forward_inputs(inp, ids, masked)
    assert logits.shape == (2, 64, net.config.tokenizer.codebook_size)
    with pytest.raises(InputError, match="ids"):
        net.forward_inputs(inp)


def test_regression_head_shapes_and_prediction():
    net = CoordARNet(CoordARConfig.tiny(head="regression")).eval()
    out = net.forward_inputs(_inputs())
    assert out.shape == (2, 4, 128, 128)
    pred = net.predict_roc(*ARGS)
    assert pred.roc.shape == (2, 128, 128, 3) and (pred.token_ids == -1).all()


def test_with_head_keeps_encoders_and_fusion_and_renews_the_decoder(net):
    reg = net.with_head("regression")
    assert reg.config.head == "regression" and net.config.head == "tokens"
    assert net.with_head("tokens") is net
    old, new = net.state_dict(), reg.state_dict()
    shared = [k for k in new if not k.startswith("decoder.")]
    assert shared and all(torch.equal(new[k], old[k]) for k in shared)
    assert type(reg.decoder) is not type(net.decoder)
    inp = _inputs()
    torch.testing.assert_close(reg.encode(inp.ref_rgb, inp.ref_roc, inp.qry_rgb, inp.qry_geo),
                               net.encode(inp.ref_rgb, inp.ref_roc, inp.qry_rgb, inp.qry_geo))
    assert reg.eval().forward_inputs(inp).shape == (2, 4, 128, 128)


def test_with_head_drops_or_adds_the_query_geometry_encoder(net):
    rgb_only = net.with_head("tokens", query_geometry=False)
    assert not hasattr(rgb_only, "geo_encoder") and net.config.query_geometry
    old, new = net.state_dict(), rgb_only.state_dict()
    assert all(torch.equal(new[k], old[k]) for k in new)  # every kept module keeps its weights
    assert net.with_head("tokens", query_geometry=True) is net
    inp = _inputs()
    # without the geometry the fusion reads the query's RGB features alone
    got = rgb_only.encode(inp.ref_rgb, inp.ref_roc, inp.qry_rgb, inp.qry_geo)
    f = net.rgb_encoder(torch.cat([inp.ref_rgb, inp.qry_rgb]))
    ref_roc = net.roc_encoder(inp.ref_roc)
    torch.testing.assert_close(got, net.fusion(f[2:], f[:2], ref_roc))
    back = rgb_only.with_head("tokens", query_geometry=True)
    assert hasattr(back, "geo_encoder")
    assert all(torch.equal(back.state_dict()[k], new[k]) for k in new)


def test_with_fusion_depth_adds_identity_blocks_that_train(net):
    deep = net.with_fusion_depth(3)
    assert deep.config.fusion_depth == 3 and len(deep.fusion.blocks) == 3
    assert net.with_fusion_depth(1) is net
    with pytest.raises(InputError, match="at least"):
        deep.with_fusion_depth(2)
    old = net.state_dict()
    assert all(torch.equal(v, old[k]) for k, v in deep.state_dict().items() if k in old)
    inp = _inputs()
    ids = torch.randint(0, net.config.tokenizer.codebook_size, (2, 64))
    masked = torch.ones(2, 64, dtype=torch.bool)
    with torch.no_grad():  # the added blocks are identities: the same logits
        torch.testing.assert_close(deep.eval().forward_inputs(inp, ids, masked),
                                   net.forward_inputs(inp, ids, masked))
    deep.train()
    torch.nn.functional.cross_entropy(deep.forward_inputs(inp, ids, masked).flatten(0, 1),
                                      ids.flatten()).backward()
    for blk in deep.fusion.blocks[1:]:  # their output projections learn from the first step
        assert blk.cross_attn.proj.weight.grad.abs().sum() > 0
        assert blk.mlp.fc2.weight.grad.abs().sum() > 0


def test_tokenizer_frozen_and_stays_in_eval(net):
    assert not any(p.requires_grad for p in net.tokenizer.parameters())
    net.train()
    assert not net.tokenizer.training
    net.eval()


def test_predict_roc_numpy_shapes_dtypes(net):
    pred = net.predict_roc(*ARGS, steps=4, schedule="linear", order="raster")
    assert isinstance(pred, RocPrediction)
    assert pred.roc.shape == (2, 128, 128, 3) and pred.roc.dtype == np.float32
    assert pred.mask.shape == (2, 128, 128) and pred.mask.dtype == bool
    assert pred.mask_prob.shape == pred.pixel_confidence.shape == (2, 128, 128)
    assert pred.token_ids.shape == (2, 8, 8) and pred.token_ids.dtype == np.int64
    assert pred.token_confidence.shape == (2, 8, 8)
    assert pred.ref_center.shape == (2, 3) and pred.ref_diameter.shape == (2,)
    assert ((pred.token_confidence > 0) & (pred.token_confidence <= 1)).all()
    assert np.all(pred.roc[~pred.mask] == 0)
    assert pred.mean_token_confidence().shape == (2,)


def test_predict_roc_tensors_stay_tensors(net):
    pred = net.predict_roc(*[torch.from_numpy(a) for a in ARGS])
    assert isinstance(pred.roc, torch.Tensor) and pred.roc.shape == (2, 128, 128, 3)


def test_predict_roc_deterministic_under_seed(net):
    a = net.predict_roc(*ARGS, steps=8, order="random", temperature=1.0, seed=3)
    b = net.predict_roc(*ARGS, steps=8, order="random", temperature=1.0, seed=3)
    np.testing.assert_array_equal(a.token_ids, b.token_ids)
    np.testing.assert_array_equal(a.roc, b.roc)


def test_predict_views_and_bad_shapes(net):
    pred = net.predict_views([V("ref", 0)], [V("qry", 0)])
    assert pred.roc.shape == (1, 128, 128, 3)
    with pytest.raises(InputError, match="ref_rgb"):
        net.predict_roc(*[a[:, :64] if a.ndim >= 3 and a.shape[1] == 128 else a for a in ARGS])



@pytest.mark.parametrize("query_geometry", [True, False])
def test_one_query_for_every_reference_is_encoded_once_with_the_same_features(query_geometry):
    torch.manual_seed(0)
    net = CoordARNet(CoordARConfig.tiny(query_geometry=query_geometry)).eval()
    x = _inputs()
    # two references with the first query, as one query shared or repeated per reference
    one = [x.qry_rgb[:1], x.qry_geo[:1]]
    repeated = [t.expand(2, -1, -1, -1) for t in one]
    with torch.no_grad():
        shared = net.encode(x.ref_rgb, x.ref_roc, *one)
        paired = net.encode(x.ref_rgb, x.ref_roc, *repeated)
        assert shared.shape == paired.shape == (2, 64, net.config.width)
        # the same up to float rounding (the kernels block a batch by its size)
        torch.testing.assert_close(shared, paired, rtol=1e-4, atol=3e-5)
        # the two references give different features for the same query
        assert (shared[0] - shared[1]).abs().max() > 1e-3
        with pytest.raises(InputError, match="batch of 1 or 3"):
            net.encode(torch.cat([x.ref_rgb, x.ref_rgb[:1]]), torch.cat([x.ref_roc, x.ref_roc[:1]]),
                       x.qry_rgb, x.qry_geo)


def test_predict_views_takes_one_query_for_all_references(net):
    refs = [V("ref", 0), V("ref", 1)]
    shared = net.predict_views(refs, [V("qry", 0)])
    paired = net.predict_views(refs, [V("qry", 0), V("qry", 0)])
    assert shared.roc.shape == (2, 128, 128, 3)
    np.testing.assert_array_equal(shared.token_ids, paired.token_ids)
    np.testing.assert_allclose(shared.roc, paired.roc, atol=1e-5)
    with pytest.raises(InputError, match="one query per reference"):
        net.predict_views(refs + [V("ref", 0)], [V("qry", 0), V("qry", 1)])


def test_encoded_references_serve_any_query_with_the_same_maps(net):
    refs = [V("ref", 0), V("ref", 1)]
    encoded = net.encode_references(refs)
    assert len(encoded) == 2
    assert encoded.rgb.shape == encoded.roc.shape == (2, 64, net.config.width)
    for i in (0, 1):  # two queries from one encoding: the maps of the views themselves
        a = net.predict_views(refs, [V("qry", i)], steps=2, seed=1)
        b = net.predict_views(encoded, [V("qry", i)], steps=2, seed=1)
        for k in vars(a):
            np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    # and, up to the float rounding of another batch size, the features of the paired forward
    x = _inputs()
    with torch.no_grad():
        paired = net.encode(x.ref_rgb, x.ref_roc, x.qry_rgb, x.qry_geo)
    cond, frames = net.encode_views(encoded, [V("qry", 0), V("qry", 1)])
    torch.testing.assert_close(cond, paired, rtol=1e-4, atol=3e-5)
    torch.testing.assert_close(frames.center, x.ref_frames.center)

    class Small(V):  # a crop of the wrong size
        def __init__(self):
            super().__init__("ref", 0)
            self.rgb, self.depth, self.mask = self.rgb[:64], self.depth[:64], self.mask[:64]
    with pytest.raises(InputError, match="references: expected"):
        net.encode_references([Small()])


def test_checkpoint_round_trip(tmp_path, net):
    net.save(tmp_path / "m", half=False)
    back = CoordARNet.from_checkpoint(tmp_path / "m")
    for (k, v), (k2, v2) in zip(net.state_dict().items(), back.state_dict().items()):
        assert k == k2 and torch.equal(v, v2)
    net.save(tmp_path / "h")  # fp16 shipping weights
    header = json.loads((tmp_path / "h.json").read_text())
    assert header["dtype"] == "float16" and header["kind"] == "coordar"
    half = CoordARNet.from_checkpoint(tmp_path / "h")
    a, b = net.predict_roc(*ARGS), half.predict_roc(*ARGS)
    assert np.abs(a.roc - b.roc).mean() < 0.05


def test_weights_sha256_names_the_weights_file(tmp_path, net):
    import hashlib

    from coordar.checkpoint import weights_sha256

    assert weights_sha256(tmp_path / "absent") is None
    net.save(tmp_path / "m")
    digest = hashlib.sha256((tmp_path / "m.safetensors").read_bytes()).hexdigest()
    assert weights_sha256(tmp_path / "m") == digest == weights_sha256(tmp_path / "m.json")
    net.save(tmp_path / "m", half=False)  # other bytes under the same name
    assert weights_sha256(tmp_path / "m") != digest


def test_bad_checkpoints_refused(tmp_path, net):
    with pytest.raises(CheckpointError, match="missing"):
        CoordARNet.from_checkpoint(tmp_path / "nothing")
    net.save(tmp_path / "m")
    w = tmp_path / "m.safetensors"
    data = w.read_bytes()
    w.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="m.safetensors.*truncated"):
        CoordARNet.from_checkpoint(tmp_path / "m")
    w.write_bytes(data)
    cfg = json.loads((tmp_path / "m.json").read_text())
    cfg["config"]["model"]["width"] = 48
    cfg["config"]["model"]["heads"] = 3
    (tmp_path / "m.json").write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match="m.safetensors.*shape mismatch"):
        CoordARNet.from_checkpoint(tmp_path / "m")
    cfg["config"]["model"]["width"] = 32
    cfg["config"]["model"]["heads"] = 2
    cfg["config"]["model"]["query_geometry"] = False
    (tmp_path / "m.json").write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match="unexpected tensors"):
        CoordARNet.from_checkpoint(tmp_path / "m")
    (tmp_path / "m.json").write_text("{not json")
    with pytest.raises(CheckpointError, match="m.json"):
        CoordARNet.from_checkpoint(tmp_path / "m")
    (tmp_path / "m.json").unlink()
    with pytest.raises(CheckpointError, match="m.json.*missing"):
        CoordARNet.from_checkpoint(tmp_path / "m")


def test_pretrained_rgb_weights_local_only(tmp_path, net):
    from safetensors.torch import save_file

    enc = net.rgb_encoder
    with pytest.raises(CheckpointError, match="only local files"):
        enc.load_local_weights("https://example.com/vit.safetensors")
    with pytest.raises(CheckpointError, match="missing"):
        enc.load_local_weights(tmp_path / "none.safetensors")
    other = ViTEncoder(3, 32, depth=1, heads=2, tokens=64)
    save_file({f"backbone.{k}": v.contiguous() for k, v in other.state_dict().items()},
              str(tmp_path / "vit.safetensors"))
    fresh = ViTEncoder(3, 32, depth=1, heads=2, tokens=64)
    loaded, skipped = fresh.load_local_weights(tmp_path / "vit.safetensors")
    assert not skipped and len(loaded) == len(other.state_dict())
    assert torch.equal(fresh.pos, other.pos)


def test_averaged_checkpoint_is_the_mean_of_its_inputs(tmp_path, net):
    from coordar.checkpoint import (
        average_checkpoints, load_checkpoint_config, load_checkpoint_tensors, save_checkpoint,
    )

    net.save(tmp_path / "a", half=False)
    header = load_checkpoint_config(tmp_path / "a")
    a = load_checkpoint_tensors(tmp_path / "a")
    b = {k: t + 1.0 if t.is_floating_point() else t for k, t in a.items()}
    save_checkpoint(tmp_path / "b", b, header["kind"], header["config"], {"step": 7})
    average_checkpoints([tmp_path / "a", tmp_path / "b"], tmp_path / "mean", {"note": "x"})
    mean = load_checkpoint_tensors(tmp_path / "mean")
    assert set(mean) == set(a)
    for k, t in a.items():
        want = t + 0.5 if t.is_floating_point() else t
        assert mean[k].dtype == t.dtype and torch.allclose(mean[k], want, atol=1e-6), k
    meta = load_checkpoint_config(tmp_path / "mean")["meta"]
    assert meta["averaged"] == ["a", "b"] and meta["step"] == 7 and meta["note"] == "x"
    back = CoordARNet.from_checkpoint(tmp_path / "mean")  # loads as a model
    assert torch.allclose(back.state_dict()[next(iter(a))], mean[next(iter(a))].float())
    # refused: nothing to average, another config, an integer tensor that differs
    with pytest.raises(CheckpointError, match="no checkpoints"):
        average_checkpoints([], tmp_path / "none")
    other = dict(header["config"], note="another")
    save_checkpoint(tmp_path / "c", a, header["kind"], other)
    with pytest.raises(CheckpointError, match="another kind or config"):
        average_checkpoints([tmp_path / "a", tmp_path / "c"], tmp_path / "none")
    ints = {k: t for k, t in a.items()}
    ints["counter"] = torch.tensor([1])
    save_checkpoint(tmp_path / "d", ints, header["kind"], header["config"])
    ints["counter"] = torch.tensor([2])
    save_checkpoint(tmp_path / "e", ints, header["kind"], header["config"])
    with pytest.raises(CheckpointError, match="integer tensor counter"):
        average_checkpoints([tmp_path / "d", tmp_path / "e"], tmp_path / "none")
