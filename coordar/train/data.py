"""Pair data for training: stacked arrays (memory-mapped from dataset folders), random batches
as tensors.

Sources: a ``coordar.data.pairs.PairDataset`` directory, or one ``.npz`` of stacked arrays with the
same keys (what :mod:`coordar.train.synthetic` writes). Keys used: ``ref_rgb, qry_rgb`` (N,R,R,3)
uint8; ``ref_depth, qry_depth`` (N,R,R) float32 metres; ``ref_mask, qry_mask`` (N,R,R) bool;
``ref_K, qry_K`` (N,3,3); ``ref_T_cam_obj, qry_T_cam_obj`` (N,4,4).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from coordar.errors import InputError

REQUIRED_KEYS = ("ref_rgb", "qry_rgb", "ref_depth", "qry_depth", "ref_mask", "qry_mask",
                 "ref_K", "qry_K", "ref_T_cam_obj", "qry_T_cam_obj")


def load_pair_arrays(path: str | os.PathLike | list) -> dict[str, np.ndarray]:
    """All pairs of a dataset as stacked arrays (see the module docstring for keys).

    ``path`` may also be a list of sources: their pairs are concatenated in order (their depth
    units must agree), e.g. a 0-90 degree set and a 0-180 degree set trained on together.

    From a dataset folder the arrays are memory-mapped (:meth:`PairDataset.stacked`, written on
    the first use of the folder), the depths in the shards' uint16 units with their unit in
    metres under ``depth_unit_m``; :class:`PairTensors` reads each batch from them, converting
    depth to float32 metres. Several sources' images stay apart (:class:`ConcatenatedRows`), so
    nothing but the batches is copied into memory.
    """
    if isinstance(path, (list, tuple)):
        return _concat_pair_arrays([load_pair_arrays(p) for p in path], [str(p) for p in path])
    path = Path(path)
    if path.is_file() and path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    elif path.is_dir():
        from coordar.data.pairs import DEPTH_UNIT_M, PairDataset

        arrays = dict(PairDataset(path).stacked(REQUIRED_KEYS))
        arrays["depth_unit_m"] = np.array(DEPTH_UNIT_M, dtype=np.float64)
    else:
        raise InputError(f"data: {path} is neither a pair dataset folder nor an .npz file")
    missing = [k for k in REQUIRED_KEYS if k not in arrays]
    if missing:
        raise InputError(f"data: {path} lacks the arrays {missing}")
    n = len(arrays["ref_rgb"])
    if n == 0:
        raise InputError(f"data: {path} holds no pairs")
    return arrays


#: the per-pixel arrays, read a batch at a time; the rest are small and held as tensors
IMAGE_KEYS = ("ref_rgb", "qry_rgb", "ref_depth", "qry_depth", "ref_mask", "qry_mask")


class ConcatenatedRows:
    """Arrays of the same row shape read as one along their first axis, without copying them.

    ``rows[i]`` for an int64 index array ``i`` (N,) gathers those rows from the parts;
    ``np.asarray(rows)`` concatenates everything (for the small arrays, or tests).
    """

    def __init__(self, parts: list):
        self.parts = list(parts)
        self.offsets = np.cumsum([0] + [len(p) for p in self.parts])
        self.shape = (int(self.offsets[-1]),) + tuple(self.parts[0].shape[1:])
        self.dtype = self.parts[0].dtype

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, index):
        if isinstance(index, slice):
            index = np.arange(len(self))[index]
        index = np.asarray(index, dtype=np.int64)
        out = np.empty((len(index),) + self.shape[1:], self.dtype)
        part = np.searchsorted(self.offsets, index, side="right") - 1
        for k in np.unique(part):
            sel = part == k
            out[sel] = self.parts[k][index[sel] - self.offsets[k]]
        return out

    def __array__(self, dtype=None, copy=None):
        out = np.concatenate([np.asarray(p) for p in self.parts])
        return out if dtype is None else out.astype(dtype)


def _concat_pair_arrays(parts: list[dict[str, np.ndarray]], names: list[str]
                        ) -> dict[str, np.ndarray]:
    if not parts:
        raise InputError("data: no sources given")
    units = {float(p["depth_unit_m"]) if "depth_unit_m" in p else None for p in parts}
    if len(units) > 1:
        raise InputError(f"data: {names} store depth in different units ({sorted(map(str, units))})")
    shapes = {p["ref_rgb"].shape[1:] for p in parts}
    if len(shapes) > 1:
        raise InputError(f"data: {names} have different crop sizes {sorted(shapes)}")
    out = {}
    for k in REQUIRED_KEYS:
        out[k] = (ConcatenatedRows([p[k] for p in parts]) if k in IMAGE_KEYS
                  else np.concatenate([p[k] for p in parts]))
    if "depth_unit_m" in parts[0]:
        out["depth_unit_m"] = parts[0]["depth_unit_m"]
    return out


class PairTensors:
    """Stacked pair arrays; :meth:`batch` gathers a random batch as tensors.

    The per-pixel arrays stay as given (in memory, memory-mapped or
    :class:`ConcatenatedRows`) and are read a batch at a time; intrinsics and poses are held as
    tensors, with ``T_ref_query = ref_T_cam_obj @ inv(qry_T_cam_obj)`` precomputed per pair.
    """

    def __init__(self, arrays: dict[str, np.ndarray]):
        self.n = len(arrays["ref_rgb"])
        self.depth_unit_m = float(arrays["depth_unit_m"]) if "depth_unit_m" in arrays else None
        self.images = {k: arrays[k] for k in IMAGE_KEYS}
        t = {f"{side}_K": torch.from_numpy(np.asarray(arrays[f"{side}_K"], dtype=np.float32))
             for side in ("ref", "qry")}
        T_ref = torch.from_numpy(np.asarray(arrays["ref_T_cam_obj"], dtype=np.float64))
        T_qry = torch.from_numpy(np.asarray(arrays["qry_T_cam_obj"], dtype=np.float64))
        t["T_ref_query"] = (T_ref @ torch.linalg.inv(T_qry)).float()  # (N, 4, 4)
        self.tensors = t
        self.resolution = int(arrays["ref_rgb"].shape[1])

    def __len__(self) -> int:
        return self.n

    def batch(self, indices: torch.Tensor, device: torch.device | str = "cpu"
              ) -> dict[str, torch.Tensor]:
        """Gather pairs ``indices`` (B,) onto ``device``: rgb uint8, depth float32 metres,
        mask bool, K float32, ``T_ref_query`` float32."""
        idx = indices.cpu().numpy().astype(np.int64)
        out = {k: v[indices].to(device, non_blocking=True) for k, v in self.tensors.items()}
        for k, arr in self.images.items():
            rows = np.ascontiguousarray(arr[idx])
            if k.endswith("_depth") and self.depth_unit_m is not None:  # uint16 units
                t = torch.from_numpy(rows.astype(np.int32)).float() * self.depth_unit_m
            elif k.endswith("_depth"):
                t = torch.from_numpy(rows.astype(np.float32, copy=False))
            else:  # rgb uint8, mask bool
                t = torch.from_numpy(rows.astype(np.uint8 if k.endswith("_rgb") else bool,
                                                 copy=False))
            out[k] = t.to(device)
        return out


def split_indices(n: int, val_count: int, seed: int = 0, pool: int | None = None
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """A fixed ``(train, val)`` split of ``range(n)``; ``val`` has ``min(val_count, pool // 10)``
    pairs (none for tiny sets), drawn with ``seed`` from the first ``pool`` pairs (default all
    ``n``); the pairs from ``pool`` on are all for training. So a run resumed with a dataset
    appended to its sources keeps its held-out pairs, which it has never trained on.

    Raises:
        InputError: ``pool`` outside ``[1, n]``.
    """
    pool = n if pool is None else int(pool)
    if not 1 <= pool <= n:
        raise InputError(f"pool: expected 1 <= pool <= {n} (the pairs given), got {pool}: a "
                         f"resumed run needs its first sources, in order, then any new ones")
    g = torch.Generator().manual_seed(seed)
    perm = torch.randperm(pool, generator=g)
    k = min(val_count, pool // 10)
    train = torch.cat([perm[k:], torch.arange(pool, n)])
    return train.sort().values, perm[:k].sort().values


def rotation_deg(T_ref_query: torch.Tensor) -> torch.Tensor:
    """(N,) rotation angles in degrees of (N, 4, 4) relative poses."""
    R = T_ref_query[:, :3, :3].double()
    cos = ((R.diagonal(dim1=1, dim2=2).sum(-1) - 1) / 2).clamp(-1, 1)
    return torch.rad2deg(torch.arccos(cos))


def within_rotation(pairs: "PairTensors", indices: torch.Tensor, rot_max_deg: float
                    ) -> torch.Tensor:
    """The ``indices`` (sorted, int64) of pairs whose relative rotation's angle is at most
    ``rot_max_deg`` degrees."""
    if not 0 < rot_max_deg <= 180:
        raise InputError(f"rot_max_deg: must be in (0, 180], got {rot_max_deg}")
    if rot_max_deg >= 180:
        return indices
    keep = rotation_deg(pairs.tensors["T_ref_query"][indices]) <= rot_max_deg
    if not bool(keep.any()):
        raise InputError(f"rot_max_deg: no pair within {rot_max_deg} degrees")
    return indices[keep]
