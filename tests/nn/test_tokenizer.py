"""VQ-VAE ROC tokenizer: shapes, codebook behaviour, error units."""

import pytest
import torch

from coordar.nn.tokenizer import (
    EMAQuantizer, TokenizerConfig, VQTokenizer, load_tokenizer, reconstruction_error,
    save_tokenizer,
)
from coordar.errors import CheckpointError


def _roc4(B=2, R=128, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.zeros(B, 4, R, R)
    x[:, :3, 32:96, 32:96] = torch.rand(B, 3, 64, 64, generator=g)
    x[:, 3, 32:96, 32:96] = 1.0
    return x


def test_shapes_and_dtypes_downsample_16():
    cfg = TokenizerConfig.tiny()
    assert cfg.downsample == 16 and cfg.grid == 8 and cfg.num_tokens == 64
    tok = VQTokenizer(cfg)
    x = _roc4()
    out = tok(x)
    assert out.roc.shape == (2, 3, 128, 128) and out.roc.dtype == torch.float32
    assert out.mask_logit.shape == (2, 1, 128, 128)
    assert out.ids.shape == (2, 8, 8) and out.ids.dtype == torch.int64
    ids = tok.tokenize(x)
    assert ids.shape == (2, 64) and int(ids.max()) < cfg.codebook_size
    roc, logit = tok.decode_ids(ids)
    assert roc.shape == (2, 3, 128, 128) and logit.shape == (2, 1, 128, 128)
    loss, stats = tok.loss(x, out)
    assert loss.dim() == 0 and set(stats) == {"l1", "bce", "commit"}


def test_rejects_wrong_input_shape():
    with pytest.raises(ValueError, match="roc4"):
        VQTokenizer(TokenizerConfig.tiny()).encode(torch.zeros(1, 3, 128, 128))


def test_codebook_updates_only_in_training_mode():
    tok = VQTokenizer(TokenizerConfig.tiny())
    x = _roc4()
    tok.eval()
    before = tok.codebook.clone()
    tok(x)
    assert torch.equal(before, tok.codebook)
    tok.train()
    tok(x)
    assert not torch.equal(before, tok.codebook)


def test_dead_code_restart_keeps_codes_in_use():
    torch.manual_seed(0)
    q = EMAQuantizer(size=32, dim=4, decay=0.5, dead_fraction=0.5)
    q.train()
    # all inputs in one tiny cluster for a while: most codes die and get restarted onto data
    for _ in range(20):
        q(torch.randn(1, 4, 16, 16) * 0.01 + 5.0)
    assert (q.codebook - 5.0).abs().max() < 1.0  # every code moved onto the data
    _, ids, stats = q(torch.randn(1, 4, 16, 16) * 0.01 + 5.0)
    assert stats["perplexity"] > 4.0  # the cluster is shared among many codes, not one


def test_reconstruction_error_units():
    x = _roc4(B=1)
    pred = x[:, :3] + torch.tensor([0.01, 0.0, 0.0]).view(1, 3, 1, 1)  # 0.01 d everywhere
    logit = (x[:, 3:] * 2 - 1) * 10
    e = reconstruction_error(pred, logit, x, torch.tensor([0.2]))
    assert e["error_frac_d"] == pytest.approx(0.01, rel=1e-4)
    assert e["error_mm"] == pytest.approx(0.01 * 0.2 * 1000, rel=1e-4)  # 2 mm at d = 20 cm
    assert e["mask_iou"] == pytest.approx(1.0)


def test_checkpoint_round_trip_and_kind_check(tmp_path):
    tok = VQTokenizer(TokenizerConfig.tiny())
    tok.train()
    tok(_roc4())
    save_tokenizer(tok, tmp_path / "tok", half=False)
    back = load_tokenizer(tmp_path / "tok")
    x = _roc4(seed=1)
    tok.eval()
    assert torch.equal(tok.tokenize(x), back.tokenize(x))
    (tmp_path / "tok.json").write_text((tmp_path / "tok.json").read_text().replace(
        '"kind": "tokenizer"', '"kind": "coordar"'))
    with pytest.raises(CheckpointError, match="tok.json"):
        load_tokenizer(tmp_path / "tok")


def test_the_tokenizer_inside_an_estimator_checkpoint_loads(tmp_path):
    from coordar.nn.model import CoordARConfig, CoordARNet

    net = CoordARNet(CoordARConfig.tiny())
    net.save(tmp_path / "est", half=False)
    tok = load_tokenizer(tmp_path / "est")
    x = _roc4(seed=2)
    assert tok.config == net.config.tokenizer
    assert torch.equal(tok.tokenize(x), net.tokenizer.tokenize(x))
    (tmp_path / "est.json").write_text((tmp_path / "est.json").read_text().replace(
        '"kind": "coordar"', '"kind": "other"'))
    with pytest.raises(CheckpointError, match="'other'"):
        load_tokenizer(tmp_path / "est")
