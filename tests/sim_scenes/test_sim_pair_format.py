"""The pair shard format (coordar.data.pairs): round trip, atomic shards, resume rules."""

import json
import os

import numpy as np
import pytest

from coordar.data.pairs import (
    DEPTH_UNIT_M, SHARD_ARRAYS, PairDataset, PairRecord, ShardWriter, decode_depth, encode_depth,
)


def _pair(i: int, r: int = 16) -> dict:
    rng = np.random.default_rng(i)
    depth = rng.uniform(0.3, 0.9, (r, r)).astype(np.float32)
    depth[0, 0] = 0.0
    mask = depth > 0.5
    K = np.array([[100.0 + i, 0, 8], [0, 100.0, 8], [0, 0, 1]])
    T = np.eye(4)
    T[:3, 3] = [0, 0, 0.5 + i]
    return {"ref_rgb": rng.integers(0, 255, (r, r, 3), dtype=np.uint8), "ref_depth": depth,
            "ref_mask": mask, "ref_K": K, "ref_T_cam_obj": T,
            "qry_rgb": rng.integers(0, 255, (r, r, 3), dtype=np.uint8), "qry_depth": depth * 1.1,
            "qry_mask": ~mask, "qry_K": K, "qry_T_cam_obj": T, "diameter": 0.07,
            "rot_deg": 10.0 * i, "visib_fract": 0.9, "object_id": i % 3}


def test_depth_encoding_round_trip_within_quantisation():
    d = np.array([0.0, 0.12345, 1.5, 6.5, 7.0, np.nan], dtype=np.float32)
    back = decode_depth(encode_depth(d))
    assert back.dtype == np.float32
    assert np.abs(back[1:4] - d[1:4]).max() <= DEPTH_UNIT_M / 2 + 1e-7
    assert back[0] == 0 and back[4] == 0 and back[5] == 0  # invalid / out of range -> 0


def test_write_read_round_trip(tmp_path):
    with ShardWriter(tmp_path, {"seed": 1}, [{"object_id": 0, "name": "a"}], shard_size=3) as w:
        for i in range(7):
            w.add(_pair(i))
    ds = PairDataset(tmp_path)
    assert len(ds) == 7 and [s["pairs"] for s in ds.shards] == [3, 3, 1]
    rec = ds[4]
    assert isinstance(rec, PairRecord)
    src = _pair(4)
    assert np.array_equal(rec.ref_rgb, src["ref_rgb"]) and np.array_equal(rec.qry_mask,
                                                                          src["qry_mask"])
    assert rec.ref_depth.dtype == np.float32
    assert np.abs(rec.qry_depth - src["qry_depth"]).max() <= DEPTH_UNIT_M / 2 + 1e-6
    assert rec.rot_deg == pytest.approx(40.0) and rec.object_id == 1
    assert np.allclose(rec.T_ref_qry, np.eye(4))
    assert ds[-1].rot_deg == pytest.approx(60.0)
    with pytest.raises(IndexError):
        ds[7]
    arrays = ds.arrays()
    assert set(arrays) == set(SHARD_ARRAYS)
    assert arrays["ref_rgb"].shape == (7, 16, 16, 3) and arrays["ref_depth"].dtype == np.float32
    assert arrays["diameter"].shape == (7,)
    raw = ds.arrays(keys=("qry_depth",), depth_in_metres=False, limit=4)
    assert raw["qry_depth"].dtype == np.uint16 and raw["qry_depth"].shape == (4, 16, 16)
    assert ds.objects[0]["name"] == "a"
    view = rec.qry_view(with_pose=True)
    assert view.T_cam_obj is not None and rec.qry_view().T_cam_obj is None


def test_unlisted_and_temporary_shards_are_not_data(tmp_path):
    w = ShardWriter(tmp_path, {"seed": 1}, [], shard_size=2)
    for i in range(2):
        w.add(_pair(i))
    # a crash while writing shard 1: its temp file and even a renamed file not in the manifest
    (tmp_path / "shard_00001.tmp.999.npz").write_bytes(b"half")
    (tmp_path / "shard_00001.npz").write_bytes(b"half")
    assert len(PairDataset(tmp_path)) == 2
    w2 = ShardWriter(tmp_path, {"seed": 1}, [], shard_size=2, resume=True)
    assert w2.num_pairs == 2
    assert not any(".tmp" in n for n in os.listdir(tmp_path))
    for i in range(2, 4):
        w2.add(_pair(i))
    ds = PairDataset(tmp_path)
    assert len(ds) == 4 and ds[3].rot_deg == pytest.approx(30.0)


def test_existing_dataset_needs_resume_and_same_config(tmp_path):
    ShardWriter(tmp_path, {"seed": 1, "workers": 1}, [], shard_size=2)
    with pytest.raises(ValueError, match="resume"):
        ShardWriter(tmp_path, {"seed": 1}, [], shard_size=2)
    with pytest.raises(ValueError, match="seed"):
        ShardWriter(tmp_path, {"seed": 2}, [], shard_size=2, resume=True)
    ShardWriter(tmp_path, {"seed": 1, "workers": 4}, [], shard_size=2, resume=True)  # ok


def test_missing_fields_and_foreign_manifest(tmp_path):
    w = ShardWriter(tmp_path / "a", {}, [], shard_size=2)
    with pytest.raises(ValueError, match="missing"):
        w.add({"ref_rgb": np.zeros((4, 4, 3), np.uint8)})
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "manifest.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(ValueError, match="not a"):
        PairDataset(tmp_path / "b")
    with pytest.raises(ValueError, match="no manifest"):
        PairDataset(tmp_path / "c")


def test_stacked_arrays_are_memory_mapped_written_once_and_renewed_with_the_shards(tmp_path):
    with ShardWriter(tmp_path, {"seed": 1}, [{"object_id": 0, "name": "a"}], shard_size=3) as w:
        for i in range(5):
            w.add(_pair(i))
    ds = PairDataset(tmp_path)
    stacked = ds.stacked()
    raw = ds.arrays(depth_in_metres=False)
    assert set(stacked) == set(SHARD_ARRAYS)
    for key in SHARD_ARRAYS:
        assert isinstance(stacked[key], np.memmap) and stacked[key].dtype == raw[key].dtype
        assert np.array_equal(stacked[key], raw[key]), key
    index = tmp_path / "stacked" / "stacked.json"
    written = index.stat().st_mtime_ns
    assert np.array_equal(PairDataset(tmp_path).stacked(("qry_depth",))["qry_depth"],
                          raw["qry_depth"])
    assert index.stat().st_mtime_ns == written  # mapped again, not rewritten
    assert not [p for p in os.listdir(tmp_path) if ".partial" in p or ".old" in p]
    # a dataset grown since (a resumed generation) gets a new stack
    with ShardWriter(tmp_path, {"seed": 1}, [{"object_id": 0, "name": "a"}], shard_size=3,
                     resume=True) as w:
        w.add(_pair(5))
    grown = PairDataset(tmp_path).stacked(("rot_deg",))["rot_deg"]
    assert len(grown) == 6 and grown[5] == pytest.approx(50.0)
    with pytest.raises(Exception, match="unknown arrays"):
        ds.stacked(("nope",))
