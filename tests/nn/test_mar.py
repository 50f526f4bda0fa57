"""Masked-AR decoder: schedules, masking, ordering, generation covers every token once."""

import pytest
import torch

from coordar.nn.mar import MaskedARDecoder, generation_order, masked_fraction, reveal_counts

T, K, C = 64, 16, 32


def _decoder():
    torch.manual_seed(0)
    return MaskedARDecoder(width=C, depth=1, heads=2, num_tokens=T, codebook_size=K, code_dim=4)


@pytest.mark.parametrize("schedule", ["cosine", "linear"])
def test_schedule_commits_every_token_exactly_once_for_any_step_count(schedule):
    for steps in range(1, T + 1):
        counts = reveal_counts(T, steps, schedule)
        assert len(counts) == steps and sum(counts) == T and min(counts) >= 1


def test_schedule_shapes():
    assert masked_fraction(0, 8, "cosine") == 1.0 and masked_fraction(8, 8, "cosine") < 1e-12
    # cosine commits few tokens first, many at the end; linear is uniform
    c = reveal_counts(T, 8, "cosine")
    assert c[0] < c[-1]
    assert reveal_counts(T, 8, "linear") == [8] * 8
    with pytest.raises(ValueError, match="steps"):
        reveal_counts(T, 0)
    with pytest.raises(ValueError, match="steps"):
        reveal_counts(T, 65)
    with pytest.raises(ValueError, match="schedule"):
        reveal_counts(T, 4, "square")


class _Recorder(MaskedARDecoder):
    def forward(self, ids, masked, cond, codebook):
        self.calls.append(masked.clone())
        return super().forward(ids, masked, cond, codebook)


@pytest.mark.parametrize("order", ["random", "raster", "confidence"])
@pytest.mark.parametrize("steps", [1, 3, 16, 64])
def test_generate_reveals_each_token_once_and_never_changes_it(order, steps):
    torch.manual_seed(0)
    dec = _Recorder(width=C, depth=1, heads=2, num_tokens=T, codebook_size=K, code_dim=4)
    dec.calls = []
    cond = torch.randn(2, T, C)
    codebook = torch.randn(K, 4)
    gen = torch.Generator().manual_seed(1)
    ids, probs = dec.generate(cond, codebook, steps=steps, order=order, generator=gen)
    assert ids.shape == (2, T) and ids.dtype == torch.int64 and probs.shape == (2, T)
    assert ((probs > 0) & (probs <= 1)).all()
    counts = reveal_counts(T, steps, "cosine")
    assert len(dec.calls) == steps
    assert dec.calls[0].all()  # the first pass sees everything masked
    for i in range(1, steps):  # masked sets shrink by exactly the scheduled count, nested
        prev, cur = dec.calls[i - 1], dec.calls[i]
        assert not (cur & ~prev).any()
        assert ((prev & ~cur).sum(1) == counts[i - 1]).all()
    if order == "raster" and steps > 1:
        first = ~dec.calls[1][0]
        assert first[:counts[0]].all() and not first[counts[0]:].any()


def test_generate_deterministic_under_seed_and_temperature():
    dec = _decoder()
    cond, codebook = torch.randn(3, T, C), torch.randn(K, 4)
    run = lambda s, temp: dec.generate(cond, codebook, steps=8, order="random", temperature=temp,
                                       generator=torch.Generator().manual_seed(s))
    a, b = run(5, 1.0), run(5, 1.0)
    assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])
    c = run(6, 1.0)
    assert not torch.equal(a[0], c[0])  # sampling differs with the seed
    d1 = dec.generate(cond, codebook, steps=1)  # one argmax pass: order is irrelevant
    d2 = dec.generate(cond, codebook, steps=1, order="raster")
    assert torch.equal(d1[0], d2[0])


def test_generate_rejects_bad_knobs():
    dec = _decoder()
    cond, codebook = torch.randn(1, T, C), torch.randn(K, 4)
    with pytest.raises(ValueError, match="order"):
        dec.generate(cond, codebook, order="spiral")
    with pytest.raises(ValueError, match="temperature"):
        dec.generate(cond, codebook, temperature=-1.0)


def test_sample_mask_one_ratio_near_one_random_order_at_least_one():
    dec = _decoder()
    gen = torch.Generator().manual_seed(0)
    for _ in range(50):
        m = dec.sample_mask(4, gen, ratio_min=0.7, ratio_std=0.25)
        n = m.sum(1)
        assert m.shape == (4, T) and m.dtype == torch.bool
        assert (n == n[0]).all() and n[0] >= max(1, int(0.7 * T))  # one ratio per batch
    m = dec.sample_mask(4, gen, ratio_min=0.0, ratio_std=0.01)
    assert m.sum() >= 4  # always at least one masked
    m = dec.sample_mask(8, torch.Generator().manual_seed(1), ratio_min=0.5, ratio_std=0.5)
    assert len({tuple(r.tolist()) for r in m}) > 1  # a random order per sample
    a = dec.sample_mask(4, torch.Generator().manual_seed(2))
    b = dec.sample_mask(4, torch.Generator().manual_seed(2))
    assert torch.equal(a, b)


def test_sample_mask_all_positions_at_ratio_one():
    dec = _decoder()
    assert dec.sample_mask(3, torch.Generator().manual_seed(0), ratio_min=1.0).all()
    with pytest.raises(ValueError, match="ratio_min"):
        dec.sample_mask(3, torch.Generator().manual_seed(0), ratio_min=1.5)


def test_sample_mask_masks_a_share_of_batches_fully():
    dec = _decoder()
    gen = torch.Generator().manual_seed(0)
    full = [bool(dec.sample_mask(2, gen, ratio_min=0.0, ratio_std=0.3, full_prob=0.4).all())
            for _ in range(400)]
    assert 0.3 < sum(full) / len(full) < 0.5  # the others (ratio ~ 1 - |N(0, 0.3)|) rarely are
    assert all(dec.sample_mask(2, gen, ratio_min=0.0, full_prob=1.0).all() for _ in range(20))
    # without it the random stream is the one runs before it drew
    a = dec.sample_mask(4, torch.Generator().manual_seed(3), full_prob=0.0)
    b = dec.sample_mask(4, torch.Generator().manual_seed(3))
    assert torch.equal(a, b)
    with pytest.raises(ValueError, match="full_prob"):
        dec.sample_mask(3, gen, full_prob=1.5)


def test_loss_on_masked_positions_only():
    logits = torch.zeros(1, T, K)
    target = torch.zeros(1, T, dtype=torch.long)
    masked = torch.zeros(1, T, dtype=torch.bool)
    masked[0, :4] = True
    logits[0, 4:, 3] = 100.0  # wrong but unmasked: ignored
    loss, acc = MaskedARDecoder.loss(logits, target, masked)
    assert loss.item() == pytest.approx(torch.log(torch.tensor(float(K))).item(), rel=1e-5)


def test_generation_order():
    r = generation_order(2, T, "raster", torch.device("cpu"))
    assert torch.equal(r[1], torch.arange(T))
    p = generation_order(2, T, "random", torch.device("cpu"), torch.Generator().manual_seed(0))
    assert torch.equal(p[0].sort().values, torch.arange(T))
