"""Reference/query pair datasets on disk: a manifest and numbered ``.npz`` shards.

Layout of a dataset folder ``DIR``::

    DIR/manifest.json     format version, generation config, object table, complete shards
    DIR/shard_00000.npz   arrays over the N pairs of that shard (R = crop size, default 128)
    DIR/stacked/KEY.npy   optional: every shard's KEY stacked, for memory-mapped reading
                          (:meth:`PairDataset.stacked`; written on first use, a cache)

Shard arrays (one row per pair; ``ref_*`` is the reference view, ``qry_*`` the query view)::

    ref_rgb, qry_rgb              (N, R, R, 3) uint8   raw zoom-in crops (background kept)
    ref_depth, qry_depth          (N, R, R)    uint16  z-depth in units of DEPTH_UNIT_M, 0 invalid
    ref_mask, qry_mask            (N, R, R)    bool    visible mask of the target
    ref_K, qry_K                  (N, 3, 3)    float64 crop intrinsics (pixels)
    ref_T_cam_obj, qry_T_cam_obj  (N, 4, 4)    float64 object pose in each camera (metres)
    diameter                      (N,)         float64 mesh diameter (metres)
    rot_deg                       (N,)         float32 angle of R_ref_obj^T R_qry_obj (degrees)
    visib_fract                   (N,)         float32 visible fraction of the target in the query
    object_id                     (N,)         int32   key into the manifest's object table

Readers get depth as float32 metres (:data:`DEPTH_UNIT_M` quantisation, 0.1 mm). Writing is
atomic: each shard goes to a temporary file renamed into place, then the manifest (also written
atomically) lists it; a shard not in the manifest does not exist for readers, so a crash never
leaves a half shard that reads as valid.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass, fields

import numpy as np

from coordar.errors import InputError
from coordar.types import RGBDView

FORMAT = "coordar-pairs"
FORMAT_VERSION = 1
#: One depth unit in the shards, metres (uint16 -> at most 6.5535 m).
DEPTH_UNIT_M = 1e-4
MANIFEST = "manifest.json"

#: Every shard array and its dtype on disk.
SHARD_ARRAYS: dict[str, np.dtype] = {
    "ref_rgb": np.uint8, "qry_rgb": np.uint8,
    "ref_depth": np.uint16, "qry_depth": np.uint16,
    "ref_mask": bool, "qry_mask": bool,
    "ref_K": np.float64, "qry_K": np.float64,
    "ref_T_cam_obj": np.float64, "qry_T_cam_obj": np.float64,
    "diameter": np.float64, "rot_deg": np.float32, "visib_fract": np.float32,
    "object_id": np.int32,
}


def encode_depth(depth_m: np.ndarray) -> np.ndarray:
    """float metres -> uint16 units of :data:`DEPTH_UNIT_M` (out of range or invalid -> 0)."""
    d = np.asarray(depth_m, dtype=np.float64)
    q = np.round(d / DEPTH_UNIT_M)
    q[~np.isfinite(q) | (q <= 0) | (q > 65535)] = 0
    return q.astype(np.uint16)


def decode_depth(raw: np.ndarray) -> np.ndarray:
    """uint16 depth units -> float32 metres (0 stays 0 = invalid)."""
    return (np.asarray(raw, dtype=np.float32) * np.float32(DEPTH_UNIT_M)).astype(np.float32)


@dataclass
class PairRecord:
    """One reference/query pair (depth as float32 metres, 0 = invalid).

    ``rot_deg`` is the angle between the two views' object rotations, ``visib_fract`` the
    query's visible fraction, ``diameter`` the mesh diameter in metres.
    """

    ref_rgb: np.ndarray
    ref_depth: np.ndarray
    ref_mask: np.ndarray
    ref_K: np.ndarray
    ref_T_cam_obj: np.ndarray
    qry_rgb: np.ndarray
    qry_depth: np.ndarray
    qry_mask: np.ndarray
    qry_K: np.ndarray
    qry_T_cam_obj: np.ndarray
    diameter: float
    rot_deg: float
    visib_fract: float
    object_id: int

    @property
    def T_ref_qry(self) -> np.ndarray:
        """4x4 ground-truth ``T_ref_query = T_ref_obj @ inv(T_query_obj)``."""
        return self.ref_T_cam_obj @ np.linalg.inv(self.qry_T_cam_obj)

    def ref_view(self) -> RGBDView:
        """The reference crop as an :class:`RGBDView` with its known ``T_cam_obj``."""
        return RGBDView(self.ref_rgb, self.ref_depth, self.ref_mask, self.ref_K,
                        T_cam_obj=self.ref_T_cam_obj)

    def qry_view(self, with_pose: bool = False) -> RGBDView:
        """The query crop as an :class:`RGBDView` (ground-truth pose only if ``with_pose``)."""
        return RGBDView(self.qry_rgb, self.qry_depth, self.qry_mask, self.qry_K,
                        T_cam_obj=self.qry_T_cam_obj if with_pose else None)


def _empty_manifest(config: dict, objects: list[dict]) -> dict:
    return {"format": FORMAT, "version": FORMAT_VERSION, "depth_unit_m": DEPTH_UNIT_M,
            "config": config, "objects": objects, "shards": [], "num_pairs": 0}


def read_manifest(directory: str | os.PathLike) -> dict:
    """The manifest of a dataset folder (raises ``InputError`` if missing or foreign)."""
    path = os.path.join(os.fspath(directory), MANIFEST)
    if not os.path.isfile(path):
        raise InputError(f"data: no {MANIFEST} in {directory}")
    with open(path) as f:
        manifest = json.load(f)
    if manifest.get("format") != FORMAT:
        raise InputError(f"data: {path} is not a {FORMAT} manifest")
    if manifest.get("version", 0) > FORMAT_VERSION:
        raise InputError(f"data: {path} has format version {manifest['version']} "
                         f"(this code reads <= {FORMAT_VERSION})")
    return manifest


def _write_json_atomic(path: str, obj: dict) -> None:
    tmp = f"{path}.tmp.{os.getpid()}"
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=1)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class ShardWriter:
    """Buffers pairs and writes them in shards of ``shard_size``, atomically.

    Args:
        directory: output folder (created).
        config: the generation config, stored in the manifest; with ``resume`` it must equal
            the stored one (keys in ``ignore_on_resume`` excepted).
        objects: the object table, list of dicts each with at least 'object_id' and 'name'.
        shard_size: pairs per shard (the last one may be shorter).
        resume: continue an existing dataset after its last complete shard; otherwise the
            folder must not hold a dataset yet.

    Use :attr:`num_pairs` (pairs already on disk) to know where generation restarts.
    """

    def __init__(self, directory: str | os.PathLike, config: dict, objects: list[dict],
                 shard_size: int = 512, resume: bool = False,
                 ignore_on_resume: tuple[str, ...] = ("workers", "resume")):
        if shard_size <= 0:
            raise InputError(f"shard_size: must be positive, got {shard_size}")
        self.directory = os.fspath(directory)
        self.shard_size = int(shard_size)
        os.makedirs(self.directory, exist_ok=True)
        manifest_path = os.path.join(self.directory, MANIFEST)
        if os.path.exists(manifest_path):
            if not resume:
                raise InputError(f"out: {self.directory} already holds a dataset "
                                 "(pass --resume to continue it, or choose another folder)")
            self.manifest = read_manifest(self.directory)
            old = {k: v for k, v in self.manifest["config"].items() if k not in ignore_on_resume}
            new = {k: v for k, v in json.loads(json.dumps(config)).items()
                   if k not in ignore_on_resume}
            if old != new:
                diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
                raise InputError(f"resume: the generation config differs from the stored one "
                                 f"in {diff}")
        else:
            self.manifest = _empty_manifest(config, objects)
            _write_json_atomic(manifest_path, self.manifest)
        for name in os.listdir(self.directory):  # leftovers of a crash
            if ".tmp" in name:
                os.remove(os.path.join(self.directory, name))
        self._buffer: list[dict] = []

    @property
    def num_pairs(self) -> int:
        """Pairs in complete shards on disk plus pairs buffered."""
        return int(self.manifest["num_pairs"]) + len(self._buffer)

    def add(self, pair: dict | PairRecord) -> None:
        """Buffer one pair (a :class:`PairRecord` or a dict with its fields, depth in metres);
        writes a shard when ``shard_size`` pairs are buffered."""
        if isinstance(pair, PairRecord):
            pair = {f.name: getattr(pair, f.name) for f in fields(PairRecord)}
        missing = set(SHARD_ARRAYS) - set(pair)
        if missing:
            raise InputError(f"pair: missing fields {sorted(missing)}")
        self._buffer.append(pair)
        if len(self._buffer) >= self.shard_size:
            self.flush()

    def flush(self) -> None:
        """Write the buffered pairs as the next shard (no-op when empty)."""
        if not self._buffer:
            return
        arrays = {}
        for key, dtype in SHARD_ARRAYS.items():
            values = [p[key] for p in self._buffer]
            if key.endswith("_depth"):
                values = [encode_depth(v) for v in values]
            arrays[key] = np.stack([np.asarray(v) for v in values]).astype(dtype)
        index = len(self.manifest["shards"])
        name = f"shard_{index:05d}.npz"
        path = os.path.join(self.directory, name)
        tmp = os.path.join(self.directory, f"shard_{index:05d}.tmp.{os.getpid()}.npz")
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        self.manifest["shards"].append({"file": name, "pairs": len(self._buffer),
                                        "first_pair": int(self.manifest["num_pairs"])})
        self.manifest["num_pairs"] = int(self.manifest["num_pairs"]) + len(self._buffer)
        _write_json_atomic(os.path.join(self.directory, MANIFEST), self.manifest)
        self._buffer = []

    def close(self) -> None:
        """Write the last, possibly short, shard."""
        self.flush()

    def __enter__(self) -> "ShardWriter":
        return self

    def __exit__(self, exc_type, *exc) -> None:
        if exc_type is None:
            self.close()


def _read_json(path: str):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


class PairDataset:
    """Read a pair dataset folder (only the shards its manifest lists).

    ``len(ds)`` pairs; ``ds[i]`` a :class:`PairRecord` (one shard kept in memory);
    ``ds.arrays()`` everything stacked; ``ds.objects`` the object table by id.
    """

    def __init__(self, directory: str | os.PathLike):
        self.directory = os.fspath(directory)
        self.manifest = read_manifest(self.directory)
        self.shards = list(self.manifest["shards"])
        self._starts = np.cumsum([0] + [s["pairs"] for s in self.shards])
        self._cache: tuple[int, dict] | None = None
        self.objects = {int(o["object_id"]): o for o in self.manifest["objects"]}

    @property
    def config(self) -> dict:
        return self.manifest["config"]

    def __len__(self) -> int:
        return int(self._starts[-1])

    def _shard(self, k: int) -> dict:
        if self._cache is None or self._cache[0] != k:
            with np.load(os.path.join(self.directory, self.shards[k]["file"])) as data:
                self._cache = (k, {key: data[key] for key in data.files})
        return self._cache[1]

    def __getitem__(self, i: int) -> PairRecord:
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"pair index {i} out of range for {n} pairs")
        i %= n
        k = int(np.searchsorted(self._starts, i, side="right") - 1)
        a = self._shard(k)
        j = i - int(self._starts[k])
        return PairRecord(
            ref_rgb=a["ref_rgb"][j], ref_depth=decode_depth(a["ref_depth"][j]),
            ref_mask=a["ref_mask"][j], ref_K=a["ref_K"][j], ref_T_cam_obj=a["ref_T_cam_obj"][j],
            qry_rgb=a["qry_rgb"][j], qry_depth=decode_depth(a["qry_depth"][j]),
            qry_mask=a["qry_mask"][j], qry_K=a["qry_K"][j], qry_T_cam_obj=a["qry_T_cam_obj"][j],
            diameter=float(a["diameter"][j]), rot_deg=float(a["rot_deg"][j]),
            visib_fract=float(a["visib_fract"][j]), object_id=int(a["object_id"][j]))

    def iter_shards(self, depth_in_metres: bool = True):
        """Yield each shard as a dict of arrays (depth float32 metres unless told otherwise)."""
        for k in range(len(self.shards)):
            a = dict(self._shard(k))
            if depth_in_metres:
                for key in ("ref_depth", "qry_depth"):
                    a[key] = decode_depth(a[key])
            yield a

    def arrays(self, keys: tuple[str, ...] | None = None, depth_in_metres: bool = True,
               limit: int | None = None) -> dict[str, np.ndarray]:
        """The whole dataset (or its first ``limit`` pairs) as stacked arrays.

        Args:
            keys: which arrays (default all of :data:`SHARD_ARRAYS`).
            depth_in_metres: float32 metres (4 bytes/pixel) or the raw uint16 units of
                :data:`DEPTH_UNIT_M` (2 bytes/pixel, half the memory).
            limit: stop after this many pairs.
        """
        keys = tuple(SHARD_ARRAYS) if keys is None else tuple(keys)
        unknown = set(keys) - set(SHARD_ARRAYS)
        if unknown:
            raise InputError(f"keys: unknown arrays {sorted(unknown)}")
        parts: dict[str, list] = {k: [] for k in keys}
        total = 0
        for k in range(len(self.shards)):
            if limit is not None and total >= limit:
                break
            a = self._shard(k)
            take = a["object_id"].shape[0] if limit is None else min(
                a["object_id"].shape[0], limit - total)
            for key in keys:
                v = a[key][:take]
                parts[key].append(decode_depth(v) if depth_in_metres and key.endswith("_depth")
                                  else v)
            total += take
        self._cache = None
        return {k: (np.concatenate(v) if v else np.zeros((0,))) for k, v in parts.items()}

    def stacked(self, keys: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
        """Every pair's arrays stacked, read-only and memory-mapped from ``DIR/stacked/``
        (depth in the shards' raw uint16 units).

        The first call writes the stack from the shards (a few minutes for 12,000 pairs, as
        much disk as the arrays take in memory), into a temporary folder renamed into place,
        so a crash leaves no half stack. Later calls, in any process, map the same files:
        processes training on the same data share one copy in the page cache, and a start
        decompresses nothing. A stack written for other shards is replaced.
        """
        keys = tuple(SHARD_ARRAYS) if keys is None else tuple(keys)
        unknown = set(keys) - set(SHARD_ARRAYS)
        if unknown:
            raise InputError(f"keys: unknown arrays {sorted(unknown)}")
        folder = os.path.join(self.directory, "stacked")
        stamp = {"pairs": len(self), "shards": [s["file"] for s in self.shards]}
        index = os.path.join(folder, "stacked.json")
        if not (os.path.exists(index) and _read_json(index) == stamp):
            self._write_stack(folder, stamp)
        return {k: np.load(os.path.join(folder, f"{k}.npy"), mmap_mode="r") for k in keys}

    def _write_stack(self, folder: str, stamp: dict) -> None:
        tmp = f"{folder}.partial-{os.getpid()}"
        os.makedirs(tmp, exist_ok=True)
        out = {}
        for k, a in enumerate(self.iter_shards(depth_in_metres=False)):
            lo, hi = int(self._starts[k]), int(self._starts[k + 1])
            for key in SHARD_ARRAYS:
                if key not in out:
                    out[key] = np.lib.format.open_memmap(
                        os.path.join(tmp, f"{key}.npy"), mode="w+", dtype=a[key].dtype,
                        shape=(len(self),) + a[key].shape[1:])
                out[key][lo:hi] = a[key]
        for m in out.values():
            m.flush()
        self._cache = None
        _write_json_atomic(os.path.join(tmp, "stacked.json"), stamp)
        old = f"{folder}.old-{os.getpid()}"
        if os.path.exists(folder):
            os.replace(folder, old)  # a stale stack (other shards)
        try:
            os.replace(tmp, folder)
        except OSError:  # another process put its stack in place first: the same arrays
            shutil.rmtree(tmp, ignore_errors=True)
        if os.path.exists(old):
            shutil.rmtree(old, ignore_errors=True)
