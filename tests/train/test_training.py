"""Training runs end to end on a tiny analytic dataset: budget, checkpoints, resume, overfit."""

import json

import numpy as np
from dataclasses import replace

import pytest
import torch

from coordar_cli.main import main as cli_main
from coordar.errors import CheckpointError, InputError
from coordar.nn.model import CoordARConfig, CoordARNet
from coordar.nn.tokenizer import load_tokenizer
from coordar.train.config import (
    AugmentConfig, EstimatorTrainConfig, LoopConfig, TokenizerTrainConfig,
)
from coordar.train.estimator import train_estimator
from coordar.train.synthetic import make_pairs, save_pairs
from coordar.train.tokenizer import train_tokenizer

ARRAYS = make_pairs(12, seed=7)
FAST = LoopConfig(minutes=5.0, batch_size=4, warmup_steps=2, checkpoint_minutes=60.0,
                  log_every=2, threads=1, bf16=False)


@pytest.fixture(scope="module")
def tokenizer_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("tok")
    cfg = TokenizerTrainConfig(loop=replace(FAST, max_steps=6), model="tiny")
    metrics = train_tokenizer(ARRAYS, run, cfg, val_count=2)
    return run, metrics


def test_tokenizer_run_writes_usable_checkpoint(tokenizer_run):
    run, metrics = tokenizer_run
    for name in ("model.safetensors", "model.json", "state.safetensors", "state.json",
                 "loss.png", "log.jsonl", "config.json"):
        assert (run / name).exists(), name
    assert metrics["step"] == 6
    for key in ("loss", "perplexity", "usage", "error_mm", "error_frac_d"):
        assert key in metrics
    tok = load_tokenizer(run / "model")
    assert json.loads((run / "model.json").read_text())["dtype"] == "float16"
    assert tok.tokenize(torch.zeros(1, 4, 128, 128)).shape == (1, 64)


def test_tokenizer_resume_continues_step_count(tokenizer_run, tmp_path):
    run, _ = tokenizer_run
    import shutil
    shutil.copytree(run, tmp_path / "r", dirs_exist_ok=True)
    cfg = TokenizerTrainConfig(loop=replace(FAST, max_steps=9), model="tiny")
    metrics = train_tokenizer(ARRAYS, tmp_path / "r", cfg, resume=True, val_count=2)
    assert metrics["step"] == 9
    state = json.loads((tmp_path / "r" / "state.json").read_text())
    assert state["meta"]["step"] == 9
    with pytest.raises(CheckpointError, match="state.json.*missing"):
        train_tokenizer(ARRAYS, tmp_path / "empty", cfg, resume=True)
    # the held-out metrics of the starting point are logged once, at step 0, not on a resume
    log = [json.loads(line) for line in (tmp_path / "r" / "log.jsonl").read_text().splitlines()]
    val_steps = [h["step"] for h in log if "val_error_mm" in h]
    assert val_steps == [0, 6, 9]


@pytest.mark.slow
def test_budget_stops_cleanly_with_checkpoint(tmp_path):
    cfg = TokenizerTrainConfig(loop=replace(FAST, minutes=0.05), model="tiny")
    train_tokenizer(ARRAYS, tmp_path, cfg, val_count=0)  # 3 s budget, no step limit
    load_tokenizer(tmp_path / "model")


@pytest.mark.slow
def test_estimator_overfits_a_handful_of_pairs(tokenizer_run, tmp_path):
    run, _ = tokenizer_run
    arrays = {k: v[:4] for k, v in ARRAYS.items()}
    loop = replace(FAST, max_steps=120, lr=3e-3, warmup_steps=5, log_every=10)
    cfg = EstimatorTrainConfig(loop=loop, augment=AugmentConfig.none(), model="tiny",
                               mask_ratio_min=0.9)
    model = CoordARConfig.tiny(tokenizer=load_tokenizer(run / "model").config, width=64,
                               heads=4, fusion_depth=2, decoder_depth=2)
    train_estimator(arrays, tmp_path, str(run / "model"), cfg, val_count=0, model_config=model)
    hist = [json.loads(line) for line in (tmp_path / "log.jsonl").read_text().splitlines()]
    first, last = hist[0]["loss"], hist[-1]["loss"]
    assert last < first / 4, (first, last)
    assert hist[-1]["token_acc"] > 0.7
    net = CoordARNet.from_checkpoint(tmp_path / "model")
    assert net.config.width == 64


@pytest.mark.slow
def test_cli_tokenizer_then_estimator_then_init_and_regression(tmp_path):
    data = tmp_path / "pairs.npz"
    save_pairs(data, ARRAYS)
    common = ["--model", "tiny", "--batch-size", "2", "--max-steps", "2", "--threads", "1",
              "--val-count", "1", "--warmup-steps", "1", "--log-every", "1"]
    assert cli_main(["train", "tokenizer", "--data", str(data), "--out", str(tmp_path / "t"),
                     *common]) == 0
    assert cli_main(["train", "estimator", "--data", str(data), "--tokenizer",
                     str(tmp_path / "t" / "model"), "--out", str(tmp_path / "e"),
                     "--no-query-geometry", *common]) == 0
    net = CoordARNet.from_checkpoint(tmp_path / "e" / "model")
    assert not net.config.query_geometry
    resumed = list(common)
    resumed[resumed.index("--max-steps") + 1] = "4"  # 4 steps in total
    assert json.loads((tmp_path / "e" / "config.json").read_text())["split_pairs"] == 12
    # resumed with a source appended: the held-out pairs stay drawn from the first 12
    assert cli_main(["train", "estimator", "--data", str(data), str(data), "--tokenizer",
                     str(tmp_path / "t" / "model"), "--out", str(tmp_path / "e"), "--resume",
                     *resumed]) == 0
    state = json.loads((tmp_path / "e" / "state.json").read_text())
    assert state["meta"]["step"] == 4
    assert json.loads((tmp_path / "e" / "config.json").read_text())["split_pairs"] == 12
    assert not CoordARNet.from_checkpoint(tmp_path / "e" / "model").config.query_geometry
    # fine-tune from the shipped-style checkpoint, no tokenizer needed
    assert cli_main(["train", "estimator", "--data", str(data), "--init",
                     str(tmp_path / "e" / "model"), "--out", str(tmp_path / "f"), *common]) == 0
    # ... with its fusion deepened, which a resume keeps
    deep = ["train", "estimator", "--data", str(data), "--init", str(tmp_path / "e" / "model"),
            "--fusion-depth", "3", "--roll-prob", "0.5",
            "--out", str(tmp_path / "d")]
    assert cli_main([*deep, *common]) == 0
    assert cli_main([*deep, *resumed, "--resume"]) == 0
    assert json.loads((tmp_path / "d" / "state.json").read_text())["meta"]["step"] == 4
    assert CoordARNet.from_checkpoint(tmp_path / "d" / "model").config.fusion_depth == 3
    saved = json.loads((tmp_path / "d" / "config.json").read_text())
    assert saved["train"]["fusion_depth"] == 3 and saved["train"]["augment"]["p_roll"] == 0.5
    assert cli_main([*deep[:-2], "--roll-prob", "1.5", "--out", str(tmp_path / "x")]) == 2
    # from scratch it sets the preset's depth
    assert cli_main(["train", "estimator", "--data", str(data), "--tokenizer",
                     str(tmp_path / "t" / "model"), "--fusion-depth", "2",
                     "--out", str(tmp_path / "d2"), *common]) == 0
    assert CoordARNet.from_checkpoint(tmp_path / "d2" / "model").config.fusion_depth == 2
    # ... and with a replacement tokenizer (fine-tuned on new data): its weights are the ones used
    assert cli_main(["train", "tokenizer", "--data", str(data), str(data), "--init",
                     str(tmp_path / "e" / "model"), "--out", str(tmp_path / "t2"), *common,
                     "--lr", "0.05"]) == 0
    assert cli_main(["train", "estimator", "--data", str(data), "--init",
                     str(tmp_path / "e" / "model"), "--tokenizer", str(tmp_path / "t2" / "model"),
                     "--out", str(tmp_path / "f2"), *common, "--lr", "0"]) == 0
    swapped = CoordARNet.from_checkpoint(tmp_path / "f2" / "model").tokenizer.state_dict()
    new_tok = load_tokenizer(tmp_path / "t2" / "model").state_dict()
    old_tok = CoordARNet.from_checkpoint(tmp_path / "e" / "model").tokenizer.state_dict()
    key = [k for k in new_tok if k.startswith("decoder") and k.endswith("weight")][0]
    assert torch.equal(swapped[key], new_tok[key].to(swapped[key].dtype))
    assert not torch.equal(new_tok[key], old_tok[key].to(new_tok[key].dtype))
    assert cli_main(["train", "estimator", "--data", str(data), "--tokenizer",
                     str(tmp_path / "t" / "model"), "--out", str(tmp_path / "g"),
                     "--head", "regression", "--no-bf16", *common]) == 0
    assert CoordARNet.from_checkpoint(tmp_path / "g" / "model").config.head == "regression"
    # --init keeps the checkpoint's head unless --head names the other one: then the encoders
    # and fusion are warm-started and only the decoder is new
    assert cli_main(["train", "estimator", "--data", str(data), "--init",
                     str(tmp_path / "g" / "model"), "--out", str(tmp_path / "g2"), "--no-bf16",
                     *common]) == 0
    assert CoordARNet.from_checkpoint(tmp_path / "g2" / "model").config.head == "regression"
    assert cli_main(["train", "estimator", "--data", str(data), "--init",
                     str(tmp_path / "e" / "model"), "--head", "regression", "--out",
                     str(tmp_path / "h"), "--no-bf16", *common, "--lr", "0"]) == 0
    warm = CoordARNet.from_checkpoint(tmp_path / "h" / "model")
    src = CoordARNet.from_checkpoint(tmp_path / "e" / "model")
    assert warm.config.head == "regression"
    key = [k for k in src.state_dict() if k.startswith("fusion") and k.endswith("weight")][0]
    assert torch.equal(warm.state_dict()[key], src.state_dict()[key])
    log = [json.loads(l) for l in (tmp_path / "e" / "log.jsonl").read_text().splitlines()]
    assert any("val_add_proxy" in h for h in log)
    # the ablation arms: from scratch around the tokenizer inside an estimator checkpoint, every
    # token masked; then the RGB-only query warm-started from a geometry model
    assert cli_main(["train", "estimator", "--data", str(data), "--tokenizer",
                     str(tmp_path / "e" / "model"), "--mask-ratio-min", "1",
                     "--out", str(tmp_path / "k"), *common]) == 0
    k = CoordARNet.from_checkpoint(tmp_path / "k" / "model")
    assert k.config.query_geometry  # on by default from scratch
    assert torch.equal(k.tokenizer.codebook, src.tokenizer.codebook)
    hist = [json.loads(l) for l in (tmp_path / "k" / "log.jsonl").read_text().splitlines()]
    assert all(h["mask_ratio"] == 1.0 for h in hist if "mask_ratio" in h)
    assert cli_main(["train", "estimator", "--data", str(data), "--init",
                     str(tmp_path / "k" / "model"), "--no-query-geometry", "--out",
                     str(tmp_path / "k2"), *common, "--lr", "0"]) == 0
    k2 = CoordARNet.from_checkpoint(tmp_path / "k2" / "model")
    assert not k2.config.query_geometry
    key = [k for k in k2.state_dict() if k.startswith("fusion") and k.endswith("weight")][0]
    assert torch.equal(k2.state_dict()[key], k.state_dict()[key])


def test_several_data_sources_are_concatenated_in_order(tmp_path):
    from coordar.errors import InputError
    from coordar.train.data import load_pair_arrays

    other = make_pairs(5, seed=8)
    save_pairs(tmp_path / "a.npz", ARRAYS)
    save_pairs(tmp_path / "b.npz", other)
    both = load_pair_arrays([tmp_path / "a.npz", tmp_path / "b.npz"])
    assert len(both["ref_rgb"]) == 17
    assert (both["qry_rgb"][12:] == other["qry_rgb"]).all()
    assert (both["ref_T_cam_obj"][:12] == ARRAYS["ref_T_cam_obj"]).all()
    # the images stay in their sources; a batch gathers across them
    from coordar.train.data import PairTensors

    pick = torch.tensor([13, 2, 16, 2])
    batch = PairTensors(both).batch(pick)
    for k in ("ref_rgb", "qry_depth", "qry_mask"):
        whole = np.concatenate([ARRAYS[k], other[k]])
        assert np.array_equal(np.asarray(both[k]), whole)
        assert np.array_equal(batch[k].numpy(), whole[pick.numpy()].astype(batch[k].numpy().dtype))
    with pytest.raises(InputError, match="no sources"):
        load_pair_arrays([])


def test_tokenizer_fine_tunes_from_a_tokenizer_or_an_estimator_checkpoint(tokenizer_run, tmp_path):
    from coordar.train.tokenizer import initial_tokenizer

    run, _ = tokenizer_run
    start = load_tokenizer(run / "model")
    cfg = TokenizerTrainConfig(loop=replace(FAST, max_steps=1, lr=0.0, warmup_steps=1),
                               model="small")  # the preset must not override the init's config
    train_tokenizer(ARRAYS, tmp_path / "ft", cfg, val_count=0, init=run / "model")
    tuned = load_tokenizer(tmp_path / "ft" / "model")
    assert tuned.config == start.config
    # lr 0: weights unchanged (up to the fp16 export), EMA codebook aside
    w0, w1 = start.state_dict(), tuned.state_dict()
    conv = [k for k in w0 if k.startswith("encoder") and k.endswith("weight")][0]
    assert torch.allclose(w0[conv].float(), w1[conv].float(), atol=1e-3)

    net = CoordARNet(CoordARConfig.tiny(tokenizer=start.config, width=32, heads=2))
    net.set_tokenizer(start)
    net.save(tmp_path / "est")
    inner = initial_tokenizer(tmp_path / "est")
    assert inner.config == start.config
    assert torch.allclose(inner.state_dict()[conv].float(), w0[conv].float(), atol=1e-3)


def test_decoder_only_fine_tune_keeps_token_ids_and_writes_the_estimator(tokenizer_run, tmp_path):
    run, _ = tokenizer_run
    start = load_tokenizer(run / "model")
    net = CoordARNet(CoordARConfig.tiny(tokenizer=start.config, width=32, heads=2))
    net.set_tokenizer(start)
    net.save(tmp_path / "est")
    cfg = TokenizerTrainConfig(loop=replace(FAST, max_steps=4, lr=0.05, warmup_steps=1),
                               model="tiny", decoder_only=True)
    with pytest.raises(CheckpointError, match="needs an initial tokenizer"):
        train_tokenizer(ARRAYS, tmp_path / "none", cfg, val_count=0)
    train_tokenizer(ARRAYS, tmp_path / "dec", cfg, val_count=0, init=tmp_path / "est")
    tuned = load_tokenizer(tmp_path / "dec" / "model")
    w0, w1 = start.state_dict(), tuned.state_dict()
    for k in w0:  # encoder and codebook exactly as they were (up to the fp16 export) ...
        if k.startswith(("encoder", "quantizer")):
            assert torch.allclose(w0[k].float(), w1[k].float(), atol=2e-3, rtol=1e-3), k
    dec = [k for k in w0 if k.startswith("decoder") and k.endswith("weight")]
    assert any(not torch.allclose(w0[k].float(), w1[k].float(), atol=1e-2) for k in dec)
    yy, xx = torch.meshgrid(torch.linspace(0, 1, 128), torch.linspace(0, 1, 128), indexing="ij")
    mask = (((yy - 0.5) ** 2 + (xx - 0.5) ** 2) < 0.1).float()  # a disc of smooth coordinates
    roc4 = torch.stack([xx * mask, yy * mask, 0.5 * mask, mask])[None]
    # ... so the token ids an estimator was trained on do not change
    assert torch.equal(start.tokenize(roc4), tuned.tokenize(roc4))
    # the estimator with the new decoder inside, ready to use
    est = CoordARNet.from_checkpoint(tmp_path / "dec" / "estimator")
    key = dec[0]
    assert torch.allclose(est.tokenizer.state_dict()[key].float(), w1[key].float(), atol=1e-3)


def _toy_trainer(run_dir, loop):
    from coordar.train.loop import Trainer

    model = torch.nn.Linear(3, 1)
    x = torch.randn(16, 3)

    def step_fn(module, step):
        return module(x).pow(2).mean(), {}

    def export():
        return dict(model.state_dict()), {"toy": True}

    return Trainer(model, step_fn, loop, run_dir, kind="toy", export=export,
                   device=torch.device("cpu"))


@pytest.mark.slow
def test_plan_minutes_spans_the_cosine_over_the_planned_campaign(tmp_path):
    loop = replace(FAST, minutes=0.02, warmup_steps=1, lr=1e-3, min_lr_frac=0.1, log_every=1)
    short = _toy_trainer(tmp_path / "short", loop)
    short.prepare(resume=False)
    end_short = short.fit()["lr"]
    planned = _toy_trainer(tmp_path / "plan", replace(loop, plan_minutes=600.0))
    planned.prepare(resume=False)
    end_planned = planned.fit()["lr"]
    # a 1.2 s run of a 10 h plan ends at the peak; the same run planned alone decays to the floor
    assert end_planned == pytest.approx(1e-3, rel=1e-4)
    assert end_short < 2e-4


def test_snapshots_accumulate_over_resumed_runs(tmp_path):
    loop = replace(FAST, max_steps=3, snapshot_minutes=1e-6)
    first = _toy_trainer(tmp_path, loop)
    first.prepare(resume=False)
    first.fit()
    again = _toy_trainer(tmp_path, replace(loop, max_steps=5))
    again.prepare(resume=True)
    again.fit()
    snaps = sorted(p.name for p in (tmp_path / "snapshots").glob("*.safetensors"))
    assert snaps == ["step000003.safetensors", "step000005.safetensors"]
    none = _toy_trainer(tmp_path / "none", replace(loop, snapshot_minutes=0.0))
    none.prepare(resume=False)
    none.fit()
    assert not (tmp_path / "none" / "snapshots").exists()


def test_prefetcher_keeps_the_order_and_raises_the_producers_error():
    from coordar.train.loop import Prefetcher

    for depth in (0, 1, 3):
        gen = torch.Generator().manual_seed(5)
        fetch = Prefetcher(lambda: torch.rand(2, generator=gen), depth)
        got = torch.stack([fetch.next() for _ in range(6)])
        fetch.close()
        assert torch.equal(got, torch.rand(6, 2, generator=torch.Generator().manual_seed(5)))
    calls = []

    def failing():
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("bad batch")
        return len(calls)

    fetch = Prefetcher(failing, 2)
    assert [fetch.next(), fetch.next()] == [1, 2]
    with pytest.raises(RuntimeError, match="bad batch"):
        fetch.next()
    fetch.close()
    with pytest.raises(ValueError, match="depth"):
        Prefetcher(failing, -1)


def test_sigterm_stops_after_the_step_with_a_checkpoint(tmp_path):
    import os
    import signal

    loop = replace(FAST, max_steps=1000)
    trainer = _toy_trainer(tmp_path, loop)
    inner = trainer.step_fn

    def step_fn(module, step):
        if step == 4:
            os.kill(os.getpid(), signal.SIGTERM)  # as `kill PID` would
        return inner(module, step)

    trainer.step_fn = step_fn
    before = signal.getsignal(signal.SIGTERM)
    trainer.prepare(resume=False)
    metrics = trainer.fit()
    assert metrics["step"] == 5
    assert json.loads((tmp_path / "state.json").read_text())["meta"]["step"] == 5
    assert signal.getsignal(signal.SIGTERM) is before


def test_rotation_filter_keeps_the_pairs_within_the_angle():
    from coordar.geometry.transforms import axis_angle_to_matrix, make_transform
    from coordar.train.data import PairTensors, rotation_deg, within_rotation

    arrays = {k: v.copy() for k, v in make_pairs(4, seed=3).items()}
    angles = [10.0, 80.0, 100.0, 170.0]
    for i, a in enumerate(angles):  # query pose = reference pose turned by a about an axis
        R = axis_angle_to_matrix(np.array([1.0, 2.0, -0.5]), np.deg2rad(a))
        arrays["qry_T_cam_obj"][i] = make_transform(R, [0, 0, 0.5]) @ arrays["ref_T_cam_obj"][i]
    pairs = PairTensors(arrays)
    np.testing.assert_allclose(rotation_deg(pairs.tensors["T_ref_query"]).numpy(), angles,
                               atol=1e-3)
    idx = torch.arange(4)
    assert within_rotation(pairs, idx, 90.0).tolist() == [0, 1]
    assert within_rotation(pairs, idx, 180.0).tolist() == [0, 1, 2, 3]
    with pytest.raises(InputError, match="rot_max_deg"):
        within_rotation(pairs, idx, 5.0)
    with pytest.raises(InputError, match="rot_max_deg"):
        within_rotation(pairs, idx, 0.0)


def test_split_keeps_its_held_out_pairs_when_sources_are_appended():
    from coordar.train.data import split_indices

    train, val = split_indices(200, 15, seed=4)
    assert len(val) == 15 and len(train) == 185
    assert set(train.tolist()) | set(val.tolist()) == set(range(200))
    # the same run resumed with 120 pairs appended: same held-out pairs, the new ones all train
    train2, val2 = split_indices(320, 15, seed=4, pool=200)
    assert val2.tolist() == val.tolist()
    assert train2.tolist() == train.tolist() + list(range(200, 320))
    assert split_indices(320, 15, seed=4)[1].tolist() != val.tolist()  # without the pool
    with pytest.raises(InputError, match="pool"):
        split_indices(100, 15, seed=4, pool=200)


def test_bf16_is_native_only_where_the_cpu_flags_say_so():
    from coordar.train.loop import native_bf16

    cpu = torch.device("cpu")
    amx = "processor\t: 0\nflags\t\t: fpu sse avx2 avx512f amx_bf16 amx_tile\n"
    avx512_bf16 = "flags\t\t: fpu avx2 avx512f avx512_bf16\n"
    avx2 = "flags\t\t: fpu sse avx2 fma\nbugs\t\t: amx_bf16\n"  # a flag outside 'flags' counts not
    assert native_bf16(cpu, amx) and native_bf16(cpu, avx512_bf16)
    assert not native_bf16(cpu, avx2) and not native_bf16(cpu, "")
    assert LoopConfig().bf16 is None  # the default asks the hardware


def _position_map(shift_px: int = 0, R: int = 128) -> torch.Tensor:
    """(1, 4, R, R) a ROC map whose coordinates are the pixel position / R, shifted right."""
    v, u = torch.meshgrid(torch.arange(R, dtype=torch.float32),
                          torch.arange(R, dtype=torch.float32), indexing="ij")
    m = torch.zeros(1, 4, R, R)
    m[0, 0], m[0, 1], m[0, 3] = (u + shift_px) / R, v / R, 1.0
    return m


def test_correspondence_targets_find_the_reference_token_showing_the_same_surface():
    from coordar.train.estimator import correspondence_targets

    ref = _position_map()
    index, used = correspondence_targets(ref, _position_map(), patch=16)
    assert torch.equal(index[0], torch.arange(64)) and bool(used.all())
    # the query shows what the reference shows one token (16 px) further right: the token to
    # the right matches; the last column shows surface the reference never saw
    index, used = correspondence_targets(ref, _position_map(16), patch=16)
    grid, seen = index.view(8, 8), used.view(8, 8)
    right = torch.arange(64).view(8, 8)[:, 1:]  # the flat index of each token's right neighbour
    assert torch.equal(grid[:, :7], right)
    assert bool(seen[:, :7].all()) and not bool(seen[:, 7].any())
    # tokens off the object, in either view, never count
    empty = ref.clone()
    empty[0, 3, :, :64] = 0.0
    _, used = correspondence_targets(empty, _position_map(), patch=16)
    assert not bool(used.view(8, 8)[:, :4].any()) and bool(used.view(8, 8)[:, 4:].all())


def test_attention_loss_is_zero_on_the_true_tokens_and_log_t_when_uniform():
    from coordar.train.estimator import attention_loss

    B, nh, T = 2, 3, 64
    index = torch.randint(0, T, (B, T), generator=torch.Generator().manual_seed(0))
    used = torch.ones(B, T, dtype=torch.bool)
    exact = torch.nn.functional.one_hot(index, T).float()[:, None].expand(B, nh, T, T)
    loss, acc = attention_loss([exact, exact], index, used)
    assert float(loss) < 1e-6 and float(acc) == 1.0
    loss, _ = attention_loss([torch.full((B, nh, T, T), 1.0 / T)], index, used)
    assert float(loss) == pytest.approx(np.log(T), rel=1e-5)


def test_attention_probabilities_are_the_weights_forward_applies():
    from coordar.nn.encoders import Attention

    torch.manual_seed(0)
    attn = Attention(12, 3)
    q, k, v = torch.randn(2, 5, 12), torch.randn(2, 7, 12), torch.randn(2, 7, 12)
    p = attn.probabilities(q, k)  # (2, 3, 5, 7)
    assert torch.allclose(p.sum(-1), torch.ones(2, 3, 5))
    heads = attn.v(v).view(2, 7, 3, 4).transpose(1, 2)  # (2, 3, 7, 4)
    y = attn.proj((p @ heads).transpose(1, 2).reshape(2, 5, 12))
    assert torch.allclose(y, attn(q, k, v), atol=1e-5)


def test_attention_loss_trains_the_fusion_to_attend_to_the_corresponding_tokens(
        tokenizer_run, tmp_path):
    run, _ = tokenizer_run
    loop = replace(FAST, max_steps=24, lr=3e-3, warmup_steps=2, log_every=1)
    cfg = EstimatorTrainConfig(loop=loop, augment=AugmentConfig.none(), model="tiny",
                               full_mask_prob=1.0, attention_loss=1.0)
    train_estimator(ARRAYS, tmp_path, str(run / "model"), cfg, val_count=0)
    hist = [json.loads(line) for line in (tmp_path / "log.jsonl").read_text().splitlines()]
    hist = [h for h in hist if "attn_loss" in h]
    assert len(hist) >= 20
    first = np.mean([h["attn_loss"] for h in hist[:4]])
    last = np.mean([h["attn_loss"] for h in hist[-4:]])
    assert last < first - 0.3, (first, last)
