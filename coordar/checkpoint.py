"""Checkpoint files: safetensors weights next to a JSON config, never pickle.

A checkpoint named ``NAME`` is two files, ``NAME.safetensors`` (tensors) and ``NAME.json``
(``{"kind": ..., "config": {...}, "meta": {...}}``). Shipping checkpoints store floating weights
as fp16 (half the size; they are cast back to the model's dtype on load). Writes are atomic: each
file is written to a temporary name in the same folder and renamed into place, so a run killed
mid-write leaves the previous checkpoint intact.

Loading validates everything it can and raises :class:`~coordar.errors.CheckpointError` naming the
file and what is wrong: a missing file, a truncated or corrupt file, a config of another kind, or
tensors whose names or shapes differ from the model's.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import torch

from coordar.errors import CheckpointError

WEIGHTS_SUFFIX = ".safetensors"
CONFIG_SUFFIX = ".json"


def checkpoint_paths(path: str | os.PathLike) -> tuple[Path, Path]:
    """``(weights, config)`` paths of the checkpoint ``path`` (with or without a suffix)."""
    path = Path(path)
    if path.suffix in (WEIGHTS_SUFFIX, CONFIG_SUFFIX):
        path = path.with_suffix("")
    return path.with_name(path.name + WEIGHTS_SUFFIX), path.with_name(path.name + CONFIG_SUFFIX)


def weights_sha256(path: str | os.PathLike) -> str | None:
    """SHA-256 (64 hex digits) of the weights file of the checkpoint ``path``, or None when that
    file does not exist: what tells two checkpoints of one name apart (a bench run records it,
    and refuses to resume on other weights)."""
    weights, _ = checkpoint_paths(path)
    if not weights.is_file():
        return None
    digest = hashlib.sha256()
    with open(weights, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def save_checkpoint(
    path: str | os.PathLike, tensors: dict[str, torch.Tensor], kind: str, config: dict[str, Any],
    meta: dict[str, Any] | None = None, half: bool = False,
) -> tuple[Path, Path]:
    """Write ``tensors`` and ``config`` atomically.

    Args:
        path: checkpoint name (``run/model`` -> ``run/model.safetensors`` + ``run/model.json``).
        tensors: name -> tensor (any device; stored contiguous on CPU).
        kind: what the checkpoint holds (e.g. ``"tokenizer"``, ``"coordar"``); checked on load.
        config: JSON-serialisable configuration needed to rebuild the model.
        meta: optional JSON-serialisable extras (training step, metrics, ...).
        half: store floating tensors as fp16 (shipping); integers are kept as they are.

    Returns:
        The two paths written.
    """
    from safetensors.torch import save

    weights_path, config_path = checkpoint_paths(path)
    weights_path.parent.mkdir(parents=True, exist_ok=True)
    out = {}
    for name, t in tensors.items():
        t = t.detach().to("cpu")
        if half and t.is_floating_point():
            t = t.to(torch.float16)
        out[name] = t.contiguous()
    header = {"kind": kind, "config": config, "meta": meta or {},
              "dtype": "float16" if half else "native"}
    _atomic_write_bytes(weights_path, save(out, metadata={"kind": kind}))
    _atomic_write_bytes(config_path, json.dumps(header, indent=2, sort_keys=True).encode())
    return weights_path, config_path


def load_checkpoint_config(path: str | os.PathLike, kind: str | None = None) -> dict[str, Any]:
    """Read the JSON half of a checkpoint: ``{"kind", "config", "meta", "dtype"}``.

    Raises:
        CheckpointError: missing or unreadable file, or a ``kind`` other than the expected one.
    """
    _, config_path = checkpoint_paths(path)
    if not config_path.exists():
        raise CheckpointError(f"{config_path}: checkpoint config file is missing")
    try:
        header = json.loads(config_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{config_path}: not a valid checkpoint config ({exc})") from None
    if not isinstance(header, dict) or "config" not in header or "kind" not in header:
        raise CheckpointError(f"{config_path}: lacks the 'kind' and 'config' entries")
    if kind is not None and header["kind"] != kind:
        raise CheckpointError(
            f"{config_path}: holds a {header['kind']!r} checkpoint, expected {kind!r}")
    return header


def load_checkpoint_tensors(path: str | os.PathLike) -> dict[str, torch.Tensor]:
    """Read the safetensors half of a checkpoint (CPU tensors, stored dtype).

    Raises:
        CheckpointError: missing, truncated or corrupt file.
    """
    from safetensors.torch import load

    weights_path, _ = checkpoint_paths(path)
    if not weights_path.exists():
        raise CheckpointError(f"{weights_path}: checkpoint weights file is missing")
    try:
        return load(weights_path.read_bytes())
    except Exception as exc:  # safetensors raises its own error types on truncated files
        raise CheckpointError(
            f"{weights_path}: weights file is truncated or corrupt ({exc})") from None


def load_state_into(module: torch.nn.Module, tensors: dict[str, torch.Tensor],
                    source: str | os.PathLike) -> None:
    """Copy ``tensors`` into ``module`` after checking names and shapes match exactly.

    Floating tensors are cast to the module's dtype (fp16 shipping weights load into fp32).

    Raises:
        CheckpointError: naming ``source`` and the missing, unexpected or mis-shaped tensors.
    """
    expected = module.state_dict()
    missing = sorted(set(expected) - set(tensors))
    unexpected = sorted(set(tensors) - set(expected))
    bad_shape = [
        f"{k}: file {tuple(tensors[k].shape)} vs model {tuple(v.shape)}"
        for k, v in expected.items() if k in tensors and tensors[k].shape != v.shape
    ]
    problems = []
    if missing:
        problems.append(f"missing tensors {missing[:5]}{'...' if len(missing) > 5 else ''}")
    if unexpected:
        problems.append(
            f"unexpected tensors {unexpected[:5]}{'...' if len(unexpected) > 5 else ''}")
    if bad_shape:
        problems.append("shape mismatch " + "; ".join(bad_shape[:5]))
    if problems:
        raise CheckpointError(f"{source}: does not match the model config: " + ", ".join(problems))
    cast = {k: (t.to(expected[k].dtype) if t.is_floating_point() else t)
            for k, t in tensors.items()}
    module.load_state_dict(cast, strict=True)


def average_checkpoints(paths: list[str | os.PathLike], out: str | os.PathLike,
                        meta: dict[str, Any] | None = None) -> tuple[Path, Path]:
    """Write the element-wise mean of the checkpoints ``paths`` (weight averaging: the last
    snapshots of one training run lie along its low-learning-rate tail and differ by the
    development sets' noise; their mean reads as well as the best of them or better,
    docs/experiments.md).

    Floating tensors are averaged in fp32 and stored in the dtype of the inputs (fp16 for
    snapshots); integer tensors must be equal in every input and are kept. The config and kind
    are the inputs', which must all agree; the meta is the last input's, with ``averaged`` (the
    inputs' names) and the entries of ``meta``.

    Raises:
        CheckpointError: no inputs, or inputs of another kind, config or set of tensors.
    """
    if not paths:
        raise CheckpointError("average_checkpoints: no checkpoints given")
    headers = [load_checkpoint_config(p) for p in paths]
    first = headers[0]
    for p, h in zip(paths[1:], headers[1:]):
        if h["kind"] != first["kind"] or h["config"] != first["config"]:
            raise CheckpointError(f"{p}: another kind or config than {paths[0]}")
    total: dict[str, torch.Tensor] = {}
    dtypes: dict[str, torch.dtype] = {}
    for p in paths:
        tensors = load_checkpoint_tensors(p)
        if total and set(tensors) != set(total):
            raise CheckpointError(f"{p}: other tensors than {paths[0]}")
        for name, t in tensors.items():
            if not t.is_floating_point():
                if name in total and not torch.equal(total[name], t):
                    raise CheckpointError(f"{p}: integer tensor {name} differs from {paths[0]}")
                total[name] = t
            else:
                dtypes[name] = t.dtype
                total[name] = total[name] + t.float() if name in total else t.float()
    mean = {name: (t / len(paths)).to(dtypes[name]) if name in dtypes else t
            for name, t in total.items()}
    info = {**headers[-1].get("meta", {}), "averaged": [Path(p).name for p in paths],
            **(meta or {})}
    return save_checkpoint(out, mean, first["kind"], first["config"], info,
                           half=headers[-1].get("dtype") == "float16")
