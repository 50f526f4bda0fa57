"""The training loop shared by the tokenizer and the estimator.

One :class:`Trainer` runs ``step_fn`` under a wall-clock budget with AdamW, linear warm-up then a
cosine decay over the planned time (or steps), optional bf16 autocast, gradient clipping, a tqdm
bar with loss and throughput, and checkpoints every few minutes. A run folder holds:

- ``state.safetensors`` / ``state.json``: fp32 model, optimiser moments, step, elapsed time, RNG
  and loss history (for ``--resume``; safetensors + JSON, no pickle);
- ``model.safetensors`` / ``model.json``: the fp16 shipping checkpoint, usable at any time;
- ``log.jsonl`` (one line per logged step), ``loss.png`` and ``config.json``.

Distributed: launched by ``torchrun``, every process trains on its own random batches and DDP
averages gradients (gloo on CPU, nccl on CUDA); only rank 0 writes files and shows progress, and
the stop decision is broadcast so all processes stop at the same step.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import torch
import torch.distributed as dist
import torch.nn as nn

from coordar.checkpoint import (
    checkpoint_paths, load_checkpoint_config, load_checkpoint_tensors, load_state_into,
    save_checkpoint,
)
from coordar.errors import CheckpointError
from coordar.train.config import LoopConfig

STATE_NAME = "state"
MODEL_NAME = "model"


@dataclass
class DistInfo:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def enabled(self) -> bool:
        return self.world_size > 1


def init_distributed(device: torch.device) -> DistInfo:
    """Join the process group when launched by ``torchrun`` (``WORLD_SIZE`` > 1)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistInfo()
    if not dist.is_initialized():
        dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo")
    return DistInfo(rank=dist.get_rank(), world_size=dist.get_world_size(),
                    local_rank=int(os.environ.get("LOCAL_RANK", "0")))


def start_process(loop: LoopConfig) -> tuple[torch.device, DistInfo]:
    """Threads, device and (under ``torchrun``) the process group of one training process.

    Also seeds torch with ``loop.seed``, so every process builds the same initial weights.
    """
    torch.set_num_threads(loop.threads)
    dist_info = init_distributed(resolve_device(loop.device))
    device = resolve_device(loop.device, dist_info.local_rank)
    torch.manual_seed(loop.seed)
    return device, dist_info


def batch_generator(loop: LoopConfig, dist_info: DistInfo
                    ) -> tuple[torch.Generator, tuple[Callable[[], dict], Callable[[dict], None]]]:
    """The generator that draws a process's batches and augmentations, and the
    ``(get, set)`` hooks that keep it in the train state (``Trainer(extra_state=...)``).

    Each rank gets its own stream; on resume rank 0 continues exactly, the other ranks reseed
    from it (they must not replay rank 0's batches).
    """
    gen = torch.Generator().manual_seed(loop.seed * 1000 + dist_info.rank + 1)

    def get_state() -> dict:
        return {"gen": gen.get_state()}

    def set_state(t: dict) -> None:
        if "gen" in t and dist_info.rank == 0:
            gen.set_state(t["gen"])
        elif "gen" in t:
            gen.manual_seed(int(t["gen"].sum()) * 7919 + dist_info.rank)

    return gen, (get_state, set_state)


class Prefetcher:
    """Makes batches ahead of the training step, on a background thread.

    ``make()`` (augmentation, tokenising the targets, drawing the token mask: every use of the
    batch generator) runs on one producer thread, ``depth`` batches ahead, while the training
    thread runs forward and backward; PyTorch releases the GIL inside its operators, so on a CPU
    with a spare core the two overlap. The batches arrive in the order ``make`` produced them, so
    a run is as deterministic as without prefetching; the generator's state saved at a checkpoint
    is ahead of the trained batches by the ones still queued (a resumed run skips those).
    ``depth=0`` calls ``make`` on the caller's thread.

    ``lock`` is held while ``make`` runs: hold it around anything else that touches the
    generator (saving its state, :func:`locked_hooks`).
    """

    def __init__(self, make: Callable[[], object], depth: int = 2, lock=None):
        import queue
        import threading

        if depth < 0:
            raise ValueError(f"depth: must be >= 0, got {depth}")
        self.make, self.depth = make, depth
        self.lock = lock if lock is not None else threading.Lock()
        self._stop = threading.Event()
        if depth:
            self._queue: "queue.Queue" = queue.Queue(maxsize=depth)
            self._thread = threading.Thread(target=self._produce, daemon=True,
                                            name="batch-prefetch")
            self._thread.start()

    def _produce(self) -> None:
        import queue

        torch.set_grad_enabled(False)  # grad mode is per thread; batches need no graph
        failed = False
        while not (self._stop.is_set() or failed):
            try:
                with self.lock:
                    item = (True, self.make())
            except BaseException as exc:  # queued after the good batches, raised by next()
                item, failed = (False, exc), True
            while not self._stop.is_set():
                try:
                    self._queue.put(item, timeout=0.5)
                    break
                except queue.Full:
                    continue

    def next(self):
        """The next batch (raises what ``make`` raised on the producer thread, in turn)."""
        if not self.depth:
            with self.lock:
                return self.make()
        ok, item = self._queue.get()
        if not ok:
            raise item
        return item

    def close(self) -> None:
        if self.depth:
            self._stop.set()
            self._thread.join(timeout=10)


def locked_hooks(hooks: tuple[Callable[[], dict], Callable[[dict], None]],
                 lock) -> tuple[Callable[[], dict], Callable[[dict], None]]:
    """``(get, set)`` state hooks that hold ``lock`` (the one a :class:`Prefetcher` holds while
    it draws) while they run."""
    get, put = hooks

    def get_locked() -> dict:
        with lock:
            return get()

    def put_locked(state: dict) -> None:
        with lock:
            put(state)

    return get_locked, put_locked


def resolve_device(name: str, local_rank: int = 0) -> torch.device:
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    dev = torch.device(name)
    if dev.type == "cuda" and dev.index is None:
        dev = torch.device("cuda", local_rank)
    return dev


#: CPU flags of native bfloat16 arithmetic (Intel AMX, AVX-512 BF16).
NATIVE_BF16_FLAGS = ("amx_bf16", "avx512_bf16")


def native_bf16(device: torch.device, cpuinfo: str | None = None) -> bool:
    """Whether bf16 autocast is fast on ``device``: a CUDA device that supports it, or a CPU
    whose flags (``cpuinfo``, the text of ``/proc/cpuinfo``, read when None) name native bf16.
    Elsewhere bf16 is emulated and a step takes about twice as long as in fp32."""
    if device.type == "cuda":
        return bool(torch.cuda.is_bf16_supported())
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:  # not Linux: no way to tell, fp32 is the safe choice
            return False
    flags = {w for line in cpuinfo.splitlines() if line.startswith("flags")
             for w in line.split(":", 1)[-1].split()}
    return any(f in flags for f in NATIVE_BF16_FLAGS)


def _param_groups(model: nn.Module, weight_decay: float) -> list[dict]:
    decay, no_decay = [], []
    for p in model.parameters():
        if p.requires_grad:
            (decay if p.dim() >= 2 else no_decay).append(p)
    return [{"params": decay, "weight_decay": weight_decay},
            {"params": no_decay, "weight_decay": 0.0}]


def optimizer_state_tensors(opt: torch.optim.Optimizer) -> tuple[dict, dict]:
    """Flatten an optimiser state dict into ``(tensors, json_part)``."""
    sd = opt.state_dict()
    tensors, scalars = {}, {}
    for idx, st in sd["state"].items():
        for k, v in st.items():
            if isinstance(v, torch.Tensor):
                tensors[f"optim.{idx}.{k}"] = v
            else:
                scalars[f"{idx}.{k}"] = v
    return tensors, {"param_groups": sd["param_groups"], "scalars": scalars}


def load_optimizer_state(opt: torch.optim.Optimizer, tensors: dict, json_part: dict) -> None:
    state: dict[int, dict] = {}
    for name, v in tensors.items():
        if name.startswith("optim."):
            _, idx, k = name.split(".", 2)
            state.setdefault(int(idx), {})[k] = v
    for key, v in json_part.get("scalars", {}).items():
        idx, k = key.split(".", 1)
        state.setdefault(int(idx), {})[k] = v
    opt.load_state_dict({"state": state, "param_groups": json_part["param_groups"]})


def plot_history(history: list[dict], path: Path, title: str) -> None:
    """Loss (and any ``val_*``) against step, log scale, as a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not history:
        return
    steps = [h["step"] for h in history]
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    ax.plot(steps, [h["loss"] for h in history], label="train loss")
    # a running mean over ~5% of the points reads better than the raw curve
    w = max(1, len(history) // 20)
    if w > 1:
        vals = [h["loss"] for h in history]
        smooth = [sum(vals[max(0, i - w + 1):i + 1]) / len(vals[max(0, i - w + 1):i + 1])
                  for i in range(len(vals))]
        ax.plot(steps, smooth, label=f"mean of {w}")
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel("loss")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)


StepFn = Callable[[nn.Module, int], tuple[torch.Tensor, dict]]


class Trainer:
    """Budgeted, resumable, optionally distributed training of ``model``.

    Args:
        model: the module whose parameters train (its ``forward`` is what ``step_fn`` calls,
            through DDP when distributed). Frozen sub-modules (``requires_grad=False``) are kept.
        step_fn: ``(module, step) -> (loss, metrics)``: draws its own batch (from a generator it
            owns) and returns the scalar loss and floats to log.
        loop: budget, optimiser and checkpoint settings.
        run_dir: output folder.
        kind: checkpoint kind written into the shipping checkpoint.
        export: ``() -> (tensors, config)`` of the shipping checkpoint (fp16 on disk).
        extra_state: optional ``() -> dict[str, Tensor]`` and ``(dict) -> None`` pair saving
            more state (e.g. an RNG) with the resume state.
        device: where the model lives.
    """

    def __init__(self, model: nn.Module, step_fn: StepFn, loop: LoopConfig, run_dir: Path,
                 kind: str, export: Callable[[], tuple[dict, dict]], device: torch.device,
                 dist_info: DistInfo | None = None,
                 extra_state: tuple[Callable[[], dict], Callable[[dict], None]] | None = None,
                 run_config: dict | None = None,
                 evaluate: Callable[[], dict] | None = None):
        self.model, self.step_fn, self.loop = model, step_fn, loop
        self.run_dir = Path(run_dir)
        self.kind, self.export, self.device = kind, export, device
        self.dist = dist_info or DistInfo()
        self.extra_state = extra_state
        self.run_config = run_config or {}
        self.evaluate = evaluate
        self.opt = torch.optim.AdamW(_param_groups(model, loop.weight_decay), lr=loop.lr,
                                     betas=(0.9, 0.95))
        self.step = 0
        self.elapsed_s = 0.0  # training time over all runs (for the schedule)
        self.history: list[dict] = []
        if self.dist.enabled:
            from torch.nn.parallel import DistributedDataParallel as DDP
            ids = [device.index] if device.type == "cuda" else None
            self.module = DDP(model, device_ids=ids, broadcast_buffers=False)
        else:
            self.module = model

    # --- state -------------------------------------------------------------------------
    def save_state(self) -> None:
        if not self.dist.is_main:
            return
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if self.history:
            val = self.validate()
            self.history[-1].update(val)
        tensors = {f"model.{k}": v for k, v in self.model.state_dict().items()}
        opt_t, opt_json = optimizer_state_tensors(self.opt)
        tensors.update(opt_t)
        if self.extra_state is not None:
            tensors.update({f"extra.{k}": v for k, v in self.extra_state[0]().items()})
        meta = {"step": self.step, "elapsed_s": self.elapsed_s, "history": self.history,
                "optimizer": opt_json}
        save_checkpoint(self.run_dir / STATE_NAME, tensors, kind=f"{self.kind}-train-state",
                        config=self.run_config, meta=meta)
        w, c = self.export()
        meta = {"step": self.step, "elapsed_s": self.elapsed_s,
                "last": self.history[-1] if self.history else {}}
        save_checkpoint(self.run_dir / MODEL_NAME, w, kind=self.kind, config=c, meta=meta,
                        half=True)
        if self._snapshot_due():
            save_checkpoint(self.run_dir / "snapshots" / f"step{self.step:06d}", w,
                            kind=self.kind, config=c, meta=meta, half=True)
        plot_history(self.history, self.run_dir / "loss.png", f"{self.kind} training")

    def validate(self) -> dict[str, float]:
        """The held-out metrics (``evaluate``) of the model as it is now, appended to
        ``log.jsonl`` as ``{"step", "val_<name>", ...}``; ``{}`` without ``evaluate``."""
        if self.evaluate is None or not self.dist.is_main:
            return {}
        self.model.eval()
        with torch.no_grad():
            val = {f"val_{k}": float(v) for k, v in self.evaluate().items()}
        self.model.train()
        self.run_dir.mkdir(parents=True, exist_ok=True)
        with open(self.run_dir / "log.jsonl", "a") as f:
            f.write(json.dumps({"step": self.step, **val}) + "\n")
        print(f"step {self.step}: " + ", ".join(f"{k}={v:.4g}" for k, v in val.items()),
              file=sys.stderr, flush=True)
        return val

    def _snapshot_due(self) -> bool:
        """Whether a snapshot period (``loop.snapshot_minutes`` of training time, counted over
        all runs) has ended since the last snapshot in ``run_dir/snapshots``."""
        every_s = self.loop.snapshot_minutes * 60.0
        if every_s <= 0:
            return False
        last_s = -1.0
        for js in (self.run_dir / "snapshots").glob("step*.json"):
            last_s = max(last_s, float(json.loads(js.read_text())["meta"]["elapsed_s"]))
        if last_s < 0:
            return True
        return int(self.elapsed_s // every_s) > int(last_s // every_s)

    def load_state(self) -> None:
        """Resume from ``run_dir/state.*`` (raises CheckpointError if absent or mismatched)."""
        path = self.run_dir / STATE_NAME
        header = load_checkpoint_config(path, kind=f"{self.kind}-train-state")
        tensors = load_checkpoint_tensors(path)
        model_t = {k[len("model."):]: v for k, v in tensors.items() if k.startswith("model.")}
        load_state_into(self.model, model_t, checkpoint_paths(path)[0])
        try:
            load_optimizer_state(self.opt, tensors, header["meta"]["optimizer"])
        except (KeyError, ValueError) as exc:
            raise CheckpointError(
                f"{checkpoint_paths(path)[0]}: optimiser state does not match ({exc})") from None
        if self.extra_state is not None:
            self.extra_state[1]({k[len("extra."):]: v for k, v in tensors.items()
                                 if k.startswith("extra.")})
        self.step = int(header["meta"]["step"])
        self.elapsed_s = float(header["meta"]["elapsed_s"])
        self.history = list(header["meta"]["history"])

    def prepare(self, resume: bool) -> None:
        """Before :meth:`fit`: load ``state.*`` when resuming, write ``config.json``."""
        if resume:
            self.load_state()
        if self.dist.is_main:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            (self.run_dir / "config.json").write_text(json.dumps(self.run_config, indent=2))

    # --- schedule ----------------------------------------------------------------------
    def lr_at(self, step: int, progress: float) -> float:
        loop = self.loop
        if step < loop.warmup_steps:
            return loop.lr * (step + 1) / loop.warmup_steps
        floor = loop.lr * loop.min_lr_frac
        return floor + (loop.lr - floor) * 0.5 * (1 + math.cos(math.pi * min(1.0, progress)))

    # --- loop --------------------------------------------------------------------------
    def _catch_stop_signals(self) -> tuple[list[int], Callable[[], None]]:
        """SIGTERM and SIGINT end the run cleanly: the loop stops after the current step and
        saves, as when the budget runs out. Returns the list the handler appends to and a
        function that puts the previous handlers back."""
        import signal
        import threading

        requests: list[int] = []
        if threading.current_thread() is not threading.main_thread():
            return requests, lambda: None  # handlers can only be set on the main thread

        def request_stop(signum, frame):
            requests.append(signum)
            print(f"signal {signum}: stopping after this step, with a checkpoint",
                  file=sys.stderr, flush=True)

        previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGTERM,
                                                                       signal.SIGINT)}

        def restore() -> None:
            for sig, handler in previous.items():
                signal.signal(sig, handler)

        return requests, restore

    def _agree(self, flag: bool) -> bool:
        """Rank 0's decision, on every process."""
        if not self.dist.enabled:
            return flag
        t = torch.tensor([1.0 if flag else 0.0], device=self.device)
        dist.broadcast(t, 0)
        return bool(t.item() > 0.5)

    def _log(self, running: dict, n: int, times: list[float], lr: float) -> dict:
        metrics = {k: v / n for k, v in running.items()}
        metrics.update(step=self.step, lr=lr, s_per_step=sum(times) / max(1, len(times)))
        self.history.append(metrics)
        if self.dist.is_main:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            with open(self.run_dir / "log.jsonl", "a") as f:
                f.write(json.dumps(metrics) + "\n")
        return metrics

    def fit(self) -> dict:
        """Train until the budget (``loop.minutes``), ``loop.max_steps`` or a SIGTERM/SIGINT;
        save and return the last logged metrics."""
        stop_requests, restore_signals = self._catch_stop_signals()
        try:
            return self._fit(stop_requests)
        finally:
            restore_signals()

    def _fit(self, stop_requests: list[int]) -> dict:
        loop = self.loop
        budget_s = loop.minutes * 60.0
        base_elapsed = self.elapsed_s
        # the cosine spans past and present runs, or the whole planned campaign when longer
        planned_s = max(base_elapsed + budget_s, loop.plan_minutes * 60.0)
        start = time.perf_counter()
        last_ckpt = start
        bar = None
        if self.dist.is_main:
            from tqdm import tqdm
            bar = tqdm(desc=f"train {self.kind}", unit="step", initial=self.step,
                       mininterval=1.0 if sys.stderr.isatty() else 30.0, dynamic_ncols=True)
        bf16 = native_bf16(self.device) if loop.bf16 is None else loop.bf16
        autocast_dtype = torch.bfloat16 if bf16 else None
        if self.dist.is_main:
            how = "chosen by the hardware" if loop.bf16 is None else "as asked"
            print(f"precision: {'bf16 autocast' if bf16 else 'fp32'} ({how})", file=sys.stderr,
                  flush=True)
        step_times: list[float] = []
        running: dict[str, float] = {}
        n_running = 0
        if self.step == 0:
            self.validate()  # the starting point (an --init checkpoint's), the curve's step 0
        self.model.train()
        last_metrics: dict = {}
        lr = self.loop.lr
        while True:
            now = time.perf_counter()
            run_s = now - start
            mean_step = sum(step_times[-20:]) / max(1, len(step_times[-20:]))
            stop = (run_s + mean_step > budget_s or bool(stop_requests)
                    or (loop.max_steps and self.step >= loop.max_steps))
            if self._agree(bool(stop)):
                break
            t0 = time.perf_counter()
            progress = (base_elapsed + run_s) / max(planned_s, 1e-9)
            if loop.max_steps:
                progress = max(progress, self.step / loop.max_steps)
            lr = self.lr_at(self.step, progress)
            for g in self.opt.param_groups:
                g["lr"] = lr
            with torch.autocast(self.device.type, dtype=autocast_dtype,
                                enabled=autocast_dtype is not None):
                loss, metrics = self.step_fn(self.module, self.step)
            self.opt.zero_grad(set_to_none=True)
            loss.backward()
            if loop.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(self.model.parameters(), loop.grad_clip)
            self.opt.step()
            self.step += 1
            dt = time.perf_counter() - t0
            step_times.append(dt)
            loss_value = loss.detach().item()
            for k, v in {"loss": loss_value, **metrics}.items():
                running[k] = running.get(k, 0.0) + float(v)
            n_running += 1
            if self.step % loop.log_every == 0 or self.step == 1:
                last_metrics = self._log(running, n_running, step_times[-n_running:], lr)
                running, n_running = {}, 0
            if bar is not None:
                bar.update(1)
                sps = loop.batch_size * self.dist.world_size / max(dt, 1e-9)
                bar.set_postfix(loss=f"{loss_value:.4f}", samples_s=f"{sps:.0f}", lr=f"{lr:.1e}",
                                refresh=False)
            if self._agree(time.perf_counter() - last_ckpt > loop.checkpoint_minutes * 60):
                self.elapsed_s = base_elapsed + time.perf_counter() - start
                self.save_state()
                last_ckpt = time.perf_counter()
        if n_running:  # the steps since the last log line
            last_metrics = self._log(running, n_running, step_times[-n_running:], lr)
        self.elapsed_s = base_elapsed + time.perf_counter() - start
        self.save_state()
        if bar is not None:
            bar.close()
        return last_metrics
