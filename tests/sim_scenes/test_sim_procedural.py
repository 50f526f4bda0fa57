"""Procedural objects: closed outward meshes, sizes, determinism, splits, files, textures."""

import os
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from coordar_cli.main import main
from coordar.errors import InputError
from sim_scenes import procedural_library as plib
from sim_scenes.mesh import load_mesh
from sim_scenes.objects import (
    Library, _combined_library, library, procedural_objects, source_parts, uses_training_objects,
)
from sim_scenes.procedural import (
    FAMILIES, MIN_THICKNESS_M, SIZE_RANGE_M, extrude, label_uvs, make_object, polygon_area,
    signed_volume, split_creases, triangulate_polygon,
)
from sim_scenes.textures import label_texture, texture_file


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """Procedural meshes and rendering files in a fresh temporary cache."""
    monkeypatch.setenv("COORDAR_CACHE", str(tmp_path / "coordar"))
    monkeypatch.setenv("SIM_SCENES_CACHE", str(tmp_path / "sim"))
    return tmp_path


def _directed_edges(faces: np.ndarray) -> np.ndarray:
    return np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])


def assert_closed_and_outward(vertices: np.ndarray, faces: np.ndarray) -> None:
    """Every edge in exactly two faces, traversed once each way (consistent orientation), no
    zero-area face, and a positive enclosed volume."""
    edges = _directed_edges(faces)
    key = edges[:, 0] * len(vertices) + edges[:, 1]
    reverse = edges[:, 1] * len(vertices) + edges[:, 0]
    assert len(np.unique(key)) == len(key), "a directed edge is used twice"
    assert np.isin(reverse, key).all(), "an edge is bordered by one face only"
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    assert area.min() > 1e-10
    assert signed_volume(vertices, faces) > 0


@pytest.mark.parametrize("family", FAMILIES)
def test_every_family_is_closed_outward_and_in_size(family):
    for seed in range(8):
        v, f, symmetric = make_object(family, seed)
        assert v.dtype == np.float64 and f.dtype == np.int64 and v.shape[1] == f.shape[1] == 3
        assert f.min() == 0 and f.max() == len(v) - 1  # every vertex used
        assert_closed_and_outward(v, f)
        extent = np.ptp(v, axis=0)
        assert SIZE_RANGE_M[0] <= extent.max() <= SIZE_RANGE_M[1]
        assert extent.min() >= MIN_THICKNESS_M - 1e-9
        assert np.allclose(v.min(axis=0) + v.max(axis=0), 0, atol=1e-12)  # box-centred
        assert isinstance(symmetric, bool)


def test_flat_objects_are_thin_but_at_least_min_thickness():
    thin = [np.ptp(make_object("flat", s)[0], axis=0).min() for s in range(40)]
    assert min(thin) >= MIN_THICKNESS_M - 1e-9
    assert np.median(thin) < 0.02  # thin: discs, cards, tags (plates are a little deeper)


def test_same_seed_same_arrays_other_seed_differs():
    for family in FAMILIES:
        a, b, c = make_object(family, 5), make_object(family, 5), make_object(family, 6)
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2]
        assert a[0].shape != c[0].shape or not np.allclose(a[0], c[0])
    # the family is part of the seed: the same seed in two families gives two shapes
    assert not np.allclose(np.ptp(make_object("box", 3)[0], axis=0),
                           np.ptp(make_object("prism", 3)[0], axis=0))


def test_symmetric_flags():
    v, f, symmetric = make_object("cylinder", 0)
    assert symmetric
    radius = np.hypot(v[:, 0], v[:, 1])
    assert np.allclose(radius[radius > 1e-9], radius.max())  # round about z: a continuous symmetry
    non_convex = 0
    for seed in range(30):
        v, f, symmetric = make_object("extrusion", seed)
        assert not symmetric
        if signed_volume(v, f) < 0.97 * ConvexHull(v).volume:
            non_convex += 1
    assert non_convex >= 5  # stars, L shapes and radial outlines among them
    assert not any(make_object("composite", s)[2] for s in range(10))


def test_triangulation_of_non_convex_polygons_covers_them_exactly():
    ell = np.array([[0, 0], [4, 0], [4, 1], [1, 1], [1, 3], [0, 3]], float)
    t = np.arange(10) * np.pi / 5
    star = np.column_stack([np.cos(t), np.sin(t)]) * np.where(np.arange(10) % 2, 0.4, 1.0)[:, None]
    for poly in (ell, star):
        tri = triangulate_polygon(poly)
        assert tri.shape == (len(poly) - 2, 3)
        p = poly[tri]
        areas = 0.5 * ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
                       - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]))
        assert (areas > 0).all() and areas.sum() == pytest.approx(polygon_area(poly))
    v, f = extrude(ell, 0.0, 2.0)
    assert_closed_and_outward(v, f)
    assert signed_volume(v, f) == pytest.approx(2.0 * 6.0)  # area 4 x 1 + 1 x 2, height 2
    with pytest.raises(InputError, match="counter-clockwise"):
        triangulate_polygon(ell[::-1])


def test_split_creases_keeps_surface_and_splits_sharp_edges_only():
    v, f, _ = make_object("box", 1)
    vs, fs = split_creases(v, f)
    assert len(v) == 8 and len(vs) == 24 and fs.shape == f.shape  # each corner on 3 faces
    assert np.allclose(vs[fs], v[f])  # the same triangles, same order and orientation
    sphere_v, sphere_f, _ = make_object("ellipsoid", 0)
    vs, fs = split_creases(sphere_v, sphere_f)
    assert len(vs) == len(sphere_v)  # smooth: nothing to split


def test_label_uvs_wrap_around_the_axis():
    v, f, _ = make_object("cylinder", 2)
    uv = label_uvs(v, f)
    assert uv.shape == (len(f), 3, 2) and uv.dtype == np.float32
    tri = v[f]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    side = np.abs(fn[:, 2]) < 1e-9 * np.abs(fn).max()
    u = uv[side][..., 0]
    assert u.min() >= 0 and u.max() <= 1 + 1e-6 and np.ptp(u, axis=1).max() < 0.1  # no seam
    assert uv[side][..., 1].min() == pytest.approx(0) and uv[side][..., 1].max() == pytest.approx(1)


def test_splits_are_disjoint_sized_and_mixed_in_fixed_proportions():
    train, test = plib.split_plan("train"), plib.split_plan("test")
    assert len(train) == 2000 and len(test) == 200
    assert {e.seed for e in train}.isdisjoint({e.seed for e in test})
    assert {e.name for e in train}.isdisjoint({e.name for e in test})
    for entries in (train, test):
        counts = Counter(e.family for e in entries)
        assert counts == {f: n * len(entries) // 20 for f, n in plib.FAMILY_COUNTS.items()}
    shares = Counter(e.texture for e in train)
    assert shares["uniform"] / 2000 == pytest.approx(0.25, abs=0.04)
    assert shares["label"] / 2000 == pytest.approx(0.375, abs=0.04)
    assert shares["procedural"] / 2000 == pytest.approx(0.375, abs=0.04)
    assert plib.split_plan("test", 3) == test[:3]


def test_mesh_files_are_byte_identical_and_load(cache, monkeypatch):
    path_a, info_a = plib.mesh_file("revolution", 11)
    monkeypatch.setenv("COORDAR_CACHE", str(cache / "other"))
    path_b, info_b = plib.mesh_file("revolution", 11)
    assert path_a != path_b and info_a == info_b
    with open(path_a, "rb") as fa, open(path_b, "rb") as fb:
        assert fa.read() == fb.read()
    assert not [n for n in os.listdir(os.path.dirname(path_b)) if ".tmp" in n]
    mesh = load_mesh(path_a)
    v, f, symmetric = make_object("revolution", 11)
    assert mesh.corner_uvs is not None and mesh.corner_uvs.shape == (len(f), 3, 2)
    assert mesh.texture_path is None
    assert np.allclose(mesh.vertices[mesh.faces], v[f], atol=1e-6)  # same triangles, split
    assert info_a["symmetric"] is symmetric
    assert info_a["volume_m3"] == pytest.approx(signed_volume(v, f))
    from sim_scenes.mesh import diameter
    assert info_a["diameter_m"] == pytest.approx(diameter(v), abs=2e-6)


def test_records_and_warm_start_from_the_index(cache):
    cold = procedural_objects("test", count=6)
    assert [o.object_id for o in cold] == list(range(6))
    assert {o.split for o in cold} == {"test"} and all(o.mesh_scale == (1.0, 1.0, 1.0)
                                                         for o in cold)
    assert all(0.02 < o.diameter_m < 0.4 and 0.03 <= o.mass_kg <= 1.0 for o in cold)
    index = os.path.join(plib.cache_dir(), "index_test_6.json")
    assert os.path.isfile(index)
    os.remove(cold[0].mesh_path)  # a lost file is regenerated, the rest read from the index
    assert procedural_objects("test", count=6) == cold
    assert os.path.isfile(cold[0].mesh_path)


def test_label_texture_is_deterministic_and_varies_around():
    a, b, c = label_texture(3), label_texture(3), label_texture(4)
    assert a.shape == (128, 128, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    # localised elements: the columns (azimuths) of a label are not all alike
    assert np.ptp(a.astype(float).mean(axis=0), axis=0).max() > 10
    with pytest.raises(ValueError, match="size"):
        label_texture(0, size=4)


def test_texture_file_kinds(cache):
    path = texture_file("label", 9, 32)
    assert os.path.basename(path) == "label_9_32.png"
    with pytest.raises(ValueError, match="kind"):
        texture_file("marble", 0, 32)


def test_a_procedural_object_renders_in_a_scene(cache):
    from sim_scenes import build_scene, camera_intrinsics, orbit_pose

    records = procedural_objects("test", count=8)
    for texture in ("label", "procedural", "uniform"):
        rec = next(o for o in records if o.texture == texture)
        scene = build_scene(rec, seed=1)
        try:
            K = camera_intrinsics(64, 64, 40.0)
            T = orbit_pose(scene.target_center(), 4 * rec.diameter_m, azimuth=0.4, elevation=0.8)
            view = scene.view(T, K, 64, 64)
        finally:
            scene.close()
        assert view.mask.sum() > 50 and (view.depth[view.mask] > 0).all()
        assert view.rgb[view.mask].std() > 0 or texture == "uniform"


def test_sources_and_combinations():
    assert source_parts("train+procedural:train") == ["train", "procedural:train"]
    assert source_parts("/some/folder+x") == ["/some/folder+x"]  # not all built-in: a path
    assert uses_training_objects("procedural:train") and uses_training_objects("test+train")
    assert not uses_training_objects("procedural:test") and not uses_training_objects("test")
    test = library("test")
    few = Library([replace(o, name=o.name + ":b") for o in test.objects[3:5]], "few",
                  {"a.obj": "broken"})
    both = _combined_library("test+few", [test, few])
    assert len(both) == len(test) + 2 and both.source == "test+few"
    assert [o.object_id for o in both.objects] == list(range(len(both)))
    assert both.objects[-1] == replace(few.objects[1], object_id=len(test) + 1)
    assert both.skipped["a.obj"] == "broken"
    with pytest.raises(InputError, match="twice"):
        library("test+test")


def test_bad_inputs_refused(tmp_path, capsys):
    with pytest.raises(InputError, match="family"):
        make_object("teapot", 0)
    for seed in (-1, 1.5, True):
        with pytest.raises(InputError, match="seed"):
            make_object("box", seed)
    with pytest.raises(InputError, match="split"):
        plib.split_plan("val")
    with pytest.raises(InputError, match="count"):
        plib.split_plan("test", 201)
    with pytest.raises(InputError, match="objects"):
        library("procedural:val")
    # the training part is a development set for the benchmark only
    for objects in ("procedural:train", "test+procedural:train"):
        assert main(["bench", "--objects", objects, "--pairs", "1", "--methods", "o3d",
                     "--out", str(tmp_path)]) == 2
        assert f"--objects {objects}" in capsys.readouterr().err


def test_bench_report_marks_training_objects_as_a_development_run():
    from coordar.bench.report import markdown

    def warned(objects):
        return "Development run" in markdown({"objects": objects, "pairs": 1}, [])
    assert warned("procedural:train") and warned("train") and warned("test+procedural:train")
    assert not warned("procedural:test") and not warned("test") and not warned("/data/train")
