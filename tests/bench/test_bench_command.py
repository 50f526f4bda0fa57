"""``coordar bench`` end to end on a tiny set of rendered cases (sim_scenes, CPU)."""

import json

import numpy as np
import pytest
import torch

from coordar.bench.cases import BenchCase
from coordar_cli.main import main

ROW_KEYS = {"method", "steps", "refs", "selector", "n", "add_01d", "adds_01d", "adds_auc",
            "add_auc", "ar", "ar_vsd", "ar_mssd", "ar_mspd", "ms_per_query", "by_rotation_bin"}
BINS = {"0-30", "30-60", "60-90", "90-180"}
SCORES = ROW_KEYS - {"method", "steps", "refs", "selector", "n", "ms_per_query",
                     "by_rotation_bin"}


@pytest.fixture(scope="module")
def clean_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    argv = ["bench", "--objects", "test", "--pairs", "2", "--refs", "2", "--seed", "3",
            "--methods", "o3d,gt-roc", "--noise", "off", "--out", str(out), "--gallery", "2"]
    assert main(argv) == 0
    return out, argv


@pytest.mark.slow
def test_results_json_is_well_formed_with_every_key(clean_run):
    out, _ = clean_run
    data = json.loads((out / "results.json").read_text())
    assert data["config"]["pairs"] == 2 and data["config"]["refs"] == 2
    # the estimator's presets are recorded, with the run's seed
    presets = data["config"]["estimator"]
    assert presets["default"]["seed"] == 3 and presets["thorough"]["flip_axes"] == "cube"
    assert presets["fast"]["virtual_views"] == 0 and not presets["fast"]["symmetry_flips"]
    assert (presets["default"]["selector"] == "fused+color"
            and presets["default"]["ransac"]["iterations"] == 256)
    rows = data["rows"]
    got = {(r["method"], r["refs"], r["selector"]) for r in rows}
    selectors = ("miou", "fused", "fused+color", "confidence", "miou+confidence", "oracle")
    assert got == ({("o3d", 1, "single"), ("o3d", 2, "fitness"), ("gt-roc", 1, "single")}
                   | {(m, 2, s) for m in ("o3d", "gt-roc") for s in selectors})
    for r in rows:
        assert ROW_KEYS <= set(r) and r["n"] == 2 and r["steps"] is None
        for k in SCORES:
            assert 0.0 <= r[k] <= 100.0, (k, r[k])
        assert r["ms_per_query"] > 0
        assert set(r["by_rotation_bin"]) == BINS
        assert sum(b["n"] for b in r["by_rotation_bin"].values()) == 2
        for b in r["by_rotation_bin"].values():
            assert {"n", "add_01d", "adds_01d"} <= set(b)
    for name in ("results.md", "recall_vs_threshold.png", "accuracy_by_rotation.png",
                 "speed_accuracy.png", "worst_cases.png"):
        assert (out / name).stat().st_size > 0
    assert "| gt-roc |" in (out / "results.md").read_text()


@pytest.mark.slow
def test_gt_roc_on_clean_depth_scores_100(clean_run):
    out, _ = clean_run
    rows = json.loads((out / "results.json").read_text())["rows"]
    for r in rows:
        if r["method"] == "gt-roc":
            assert r["add_01d"] == 100.0 and r["adds_01d"] == 100.0, r
            assert r["ar_mssd"] > 90.0


@pytest.mark.slow
def test_cases_are_recorded_cached_and_resumable(clean_run):
    out, argv = clean_run
    lines = (out / "cases.jsonl").read_text().splitlines()
    # per case: o3d single + 7 selectors, gt-roc single + 6 selectors
    assert len(lines) == 2 * (8 + 7)
    recs = [json.loads(line) for line in lines]
    for r in recs:
        assert 0.0 <= r["rot_deg"] <= 180.0 and 0.3 <= r["visib_fract"] <= 1.0
        assert 0.0 <= r["view_deg"] <= r["rot_deg"] + 5.0  # cameras look at the object
    cached = sorted((out / "cases").glob("*/case_*.npz"))
    assert len(cached) == 2
    case = BenchCase.load(cached[0])
    assert case.query.shape == (480, 640) and case.k == 2 and case.query.T_cam_obj is None
    # the angle to the single reference is the one the case asked for (exact camera placement)
    assert case.rot_deg == pytest.approx(case.meta["target_rot_deg"], abs=1e-3)
    # --resume with everything done runs nothing and rewrites the same figures
    before = json.loads((out / "results.json").read_text())["rows"]
    assert main(argv + ["--resume"]) == 0
    assert len((out / "cases.jsonl").read_text().splitlines()) == len(lines)
    after = json.loads((out / "results.json").read_text())["rows"]
    assert [r["add_01d"] for r in after] == [r["add_01d"] for r in before]


def _render_case(argv: list[str], case_id: int) -> BenchCase:
    """Case ``case_id`` of the bench command line ``argv``, rendered afresh (no cache)."""
    from coordar_cli.commands.bench import CaseBuilder, case_options
    from coordar_cli.main import build_parser
    from sim_scenes.objects import library

    objects = library("test").objects
    builder = CaseBuilder(objects, objects, case_options(build_parser().parse_args(argv), "test"))
    try:
        return builder.build(case_id)
    finally:
        builder.close()


@pytest.mark.slow
def test_case_rendering_is_deterministic_by_seed(clean_run):
    out, argv = clean_run
    fresh = _render_case(argv, 1)
    cached = BenchCase.load(next((out / "cases").glob("*/case_00001.npz")))
    assert fresh.object_name == cached.object_name
    np.testing.assert_array_equal(fresh.query.depth, cached.query.depth)
    np.testing.assert_allclose(fresh.T_cam_obj_gt, cached.T_cam_obj_gt)


@pytest.mark.slow
def test_resting_poses_split_the_references_and_keep_one_pose_caches(clean_run):
    from coordar_cli.commands.bench import _hash, case_options
    from coordar_cli.main import build_parser
    from coordar.geometry.transforms import rotation_angle

    out, argv = clean_run
    one = build_parser().parse_args(argv)
    two = build_parser().parse_args(argv + ["--resting-poses", "2"])
    # the default adds no key, so the caches rendered before the option stay valid
    assert "resting_poses" not in case_options(one, "test")
    assert (out / "cases" / _hash(case_options(one, "test"))).is_dir()
    assert case_options(two, "test")["resting_poses"] == 2
    case = _render_case(argv + ["--resting-poses", "2"], 0)
    T_world_obj = [r.T_world_cam @ r.T_cam_obj for r in case.references]
    assert len(T_world_obj) == 2  # --refs 2: one view in each resting pose
    assert np.degrees(rotation_angle(T_world_obj[0], T_world_obj[1])) > 10.0


@pytest.mark.slow
def test_coordar_methods_with_a_tiny_untrained_checkpoint(tmp_path):
    from coordar.nn.model import CoordARConfig, CoordARNet

    ckpt = tmp_path / "tiny"
    CoordARNet(CoordARConfig.tiny()).save(ckpt)
    out = tmp_path / "b"
    argv = ["bench", "--objects", "test", "--pairs", "1", "--refs", "2", "--seed", "5",
            "--methods", "coordar,fast,default,thorough,tokenizer-oracle",
            "--steps", "1,2",
            "--checkpoint", str(ckpt), "--ablation", f"coordar-rgb={ckpt}", "--out", str(out),
            "--gallery", "0"]
    assert main(argv) == 0
    results = json.loads((out / "results.json").read_text())
    rows = results["rows"]
    keys = {(r["method"], r["steps"], r["refs"], r["selector"]) for r in rows}
    for m in ("coordar", "coordar-rgb"):
        for s in (1, 2):
            assert (m, s, 1, "single") in keys and (m, s, 2, "oracle") in keys
    assert ("tokenizer-oracle", None, 1, "single") in keys
    # each preset: single, its own selector and the oracle over the same hypotheses
    for m in ("fast", "default", "thorough"):
        assert {k for k in keys if k[0] == m} == {
            (m, s, k, sel) for s in (1, 2)
            for k, sel in ((1, "single"), (2, "fused+color"), (2, "oracle"))}
    # 2 methods x 2 step counts x (single + 6 selectors) + tokenizer-oracle (single + 6)
    # + 3 presets x 2 step counts x 3
    assert len(rows) == 2 * 2 * 7 + 7 + 3 * 2 * 3
    # the run config names every preset's settings, so another default is not resumed
    assert set(results["config"]["estimator"]) == {"fast", "default", "thorough"}
    for r in rows:
        assert ROW_KEYS <= set(r) and r["n"] == 1  # an untrained net may miss: never a crash


@pytest.mark.slow
def test_the_run_records_its_weights_and_refuses_to_resume_on_others(tmp_path, capsys):
    from coordar.checkpoint import weights_sha256
    from coordar.nn.model import CoordARConfig, CoordARNet

    ckpt = tmp_path / "tiny"
    torch.manual_seed(0)
    CoordARNet(CoordARConfig.tiny()).save(ckpt)
    out = tmp_path / "b"
    argv = ["bench", "--objects", "test", "--pairs", "1", "--refs", "1", "--seed", "5",
            "--methods", "coordar", "--checkpoint", str(ckpt), "--out", str(out),
            "--gallery", "0"]
    assert main(argv) == 0
    config = json.loads((out / "results.json").read_text())["config"]
    assert config["weights_sha256"] == weights_sha256(ckpt) is not None
    torch.manual_seed(1)
    CoordARNet(CoordARConfig.tiny()).save(ckpt)  # new weights under the same name
    capsys.readouterr()
    assert main(argv + ["--resume"]) == 2
    assert "written with other options" in capsys.readouterr().err


def test_bad_requests_fail_cleanly(tmp_path, capsys):
    base = ["bench", "--objects", "test", "--pairs", "1", "--out", str(tmp_path)]
    assert main(base + ["--methods", "o3d,magic"]) == 2
    assert "unknown" in capsys.readouterr().err
    assert main(base + ["--methods", "coordar", "--checkpoint", str(tmp_path / "none")]) == 2
    with pytest.raises(SystemExit):
        main(base + ["--steps", "0"])
    for objects in ("train", "train:uniform"):  # training objects only as a development set
        dev = ["bench", "--objects", objects, "--pairs", "1", "--out", str(tmp_path)]
        assert main(dev + ["--methods", "o3d"]) == 2
        assert f"--objects {objects}" in capsys.readouterr().err
