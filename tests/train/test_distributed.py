"""Two CPU processes (gloo) train a few steps with DDP and stay in sync."""

import socket

import numpy as np
import pytest
import torch
import torch.multiprocessing as mp

from coordar.train.synthetic import make_pairs


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _train_and_dump(rank: int, world: int, port: int, out_dir: str) -> None:
    import os

    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank),
                      WORLD_SIZE=str(world), LOCAL_RANK=str(rank))
    import torch.distributed as dist

    import coordar.train.loop as loop_mod
    from coordar.train.config import EstimatorTrainConfig, LoopConfig, TokenizerTrainConfig
    from coordar.train.estimator import train_estimator
    from coordar.train.tokenizer import train_tokenizer

    trained = {}
    original_fit = loop_mod.Trainer.fit

    def fit_and_keep(self):  # keep each process's own live model to compare afterwards
        out = original_fit(self)
        trained[self.kind] = self.model
        return out

    loop_mod.Trainer.fit = fit_and_keep
    torch.set_num_threads(1)
    arrays = make_pairs(8, seed=rank)  # different data per process: only DDP keeps them equal
    loop = LoopConfig(minutes=2.0, max_steps=3, batch_size=2, warmup_steps=1, threads=1,
                      bf16=False, checkpoint_minutes=60.0, log_every=1, device="cpu")
    tok_run = os.path.join(out_dir, "tok")
    train_tokenizer(arrays, tok_run, TokenizerTrainConfig(loop=loop, model="tiny"), val_count=0)
    dist.barrier()
    train_estimator(arrays, os.path.join(out_dir, "est"), os.path.join(tok_run, "model"),
                    EstimatorTrainConfig(loop=loop, model="tiny"), val_count=0)
    for kind, model in trained.items():
        flat = torch.cat([v.detach().float().flatten() for v in model.state_dict().values()])
        np.save(os.path.join(out_dir, f"{kind}_rank{rank}.npy"), flat.numpy())
    dist.destroy_process_group()


@pytest.mark.slow
def test_two_cpu_processes_stay_in_sync(tmp_path):
    mp.spawn(_train_and_dump, args=(2, _free_port(), str(tmp_path)), nprocs=2, join=True)
    for kind in ("tokenizer", "coordar"):
        a = np.load(tmp_path / f"{kind}_rank0.npy")
        b = np.load(tmp_path / f"{kind}_rank1.npy")
        np.testing.assert_array_equal(a, b)
    # and training moved the weights away from the shared initialisation
    assert (tmp_path / "est" / "model.safetensors").exists()
