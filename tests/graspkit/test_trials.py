"""Pick-and-place and reorient trials end to end (sim_scenes table + Panda), their determinism,
and the CLI."""

import json
import os

import pytest

from coordar_cli.graspkit_main import main
from dataclasses import replace

from graspkit.pipeline import NO_GRASP_CANDIDATES
from graspkit.tasks import REORIENT
from graspkit.trials import TrialConfig, run_trials
from sim_scenes.objects import library

ROW_KEYS = {"pose_source", "task", "trials", "success_rate", "gave_up_rate", "failure_rate",
            "mean_looks", "pick_rate", "place_rate", "failure_reasons", "gave_up_reasons", "mean_rot_err_deg", "mean_trans_err_mm", "mean_final_pos_err_cm",
            "median_final_pos_err_cm", "mean_final_rot_err_deg", "median_final_rot_err_deg",
            "s_per_trial"}
FAST = TrialConfig(refs=6, distractors=(1, 2), snapshots=1)


def write_box_obj(path: str, size) -> None:
    """A closed box mesh (metres), centred on its origin, faces wound outward (CCW)."""
    hx, hy, hz = (s / 2 for s in size)
    v = [(x, y, z) for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)]
    faces = [(2, 4, 3, 1), (7, 8, 6, 5), (5, 6, 2, 1), (4, 8, 7, 3), (3, 7, 5, 1), (6, 8, 4, 2)]
    with open(path, "w") as f:
        for x, y, z in v:
            f.write(f"v {x} {y} {z}\n")
        for a, b, c, d in faces:
            f.write(f"f {a} {b} {c}\nf {a} {c} {d}\n")


@pytest.fixture(scope="module")
def box_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("boxes")
    write_box_obj(os.path.join(folder, "box.obj"), (0.045, 0.035, 0.05))
    return str(folder)


@pytest.fixture(scope="module")
def wide_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("wide")
    write_box_obj(os.path.join(folder, "wide.obj"), (0.12, 0.11, 0.10))
    return str(folder)


@pytest.fixture(scope="module")
def pool(box_folder):
    return library(box_folder).objects


@pytest.mark.slow
def test_gt_trials_pick_and_place_a_box(box_folder, pool):
    objects = library(box_folder).objects
    rows, records = run_trials(objects, 2, ["gt"], seed=3, config=FAST, distractor_pool=pool)
    assert set(rows[0]) == ROW_KEYS
    assert rows[0]["success_rate"] == 100.0, [r.detail or r.failure for r in records]
    for r in records:
        assert r.picked and r.placed and r.lift_m >= 0.10 and r.place_error_m <= 0.03
        assert r.rot_err_deg < 1e-3 and r.trans_err_mm < 1e-3


@pytest.mark.slow
def test_gt_reorient_puts_a_box_down_at_the_target(box_folder, pool):
    objects = library(box_folder).objects
    config = replace(FAST, task=REORIENT)
    rows, records = run_trials(objects, 1, ["gt"], seed=3, config=config, distractor_pool=pool)
    (r,) = records
    assert r.task == REORIENT and rows[0]["task"] == REORIENT
    assert r.success and r.failure is None, r.detail or r.failure
    assert abs(r.target_yaw_deg) > 15.0  # a real turn, judged against the final true pose
    assert r.final_pos_err_cm < 1.5 and r.final_rot_err_deg < 15.0
    assert rows[0]["median_final_rot_err_deg"] == r.final_rot_err_deg


def test_object_too_wide_is_a_counted_failure_not_a_crash(wide_folder, pool):
    objects = library(wide_folder).objects
    rows, records = run_trials(objects, 2, ["gt"], seed=0, config=FAST, distractor_pool=pool)
    assert rows[0]["success_rate"] == 0.0
    assert rows[0]["failure_reasons"] == {NO_GRASP_CANDIDATES: 2}
    assert all(r.failure == NO_GRASP_CANDIDATES for r in records)


@pytest.mark.slow
def test_trials_are_deterministic_under_a_seed(box_folder, pool):
    objects = library(box_folder).objects
    config = TrialConfig(refs=6, distractors=(2, 3), snapshots=0)
    _, first = run_trials(objects, 1, ["gt"], seed=11, config=config, distractor_pool=pool)
    _, second = run_trials(objects, 1, ["gt"], seed=11, config=config, distractor_pool=pool)
    for a, b in zip(first, second):
        assert (a.success, a.failure, a.grasp_width_m) == (b.success, b.failure, b.grasp_width_m)
        assert a.lift_m == b.lift_m and a.place_error_m == b.place_error_m


@pytest.mark.slow
def test_cli_writes_results_summary_and_snapshots(box_folder, tmp_path):
    out = str(tmp_path / "run")
    code = main(["trials", "--objects", box_folder, "--trials", "1", "--pose-source", "gt",
                 "--refs", "6", "--seed", "1", "--distractors", "1,2", "--snapshots", "1",
                 "--out", out])
    assert code == 0
    with open(os.path.join(out, "results.json")) as f:
        results = json.load(f)
    assert set(results) == {"config", "rows"}
    assert [set(r) for r in results["rows"]] == [ROW_KEYS]
    row = results["rows"][0]
    assert row["pose_source"] == "gt" and row["trials"] == 1
    assert results["config"]["seed"] == 1 and results["config"]["refs"] == 6
    assert os.path.getsize(os.path.join(out, "summary.md")) > 100
    snaps = os.listdir(os.path.join(out, "snapshots"))
    assert snaps and all(s.endswith(".png") for s in snaps)
    with open(os.path.join(out, "trials.json")) as f:
        assert len(json.load(f)) == 1


def test_cli_resume_keeps_the_recorded_trials_and_runs_the_rest(wide_folder, tmp_path, capsys):
    out = str(tmp_path / "run")
    common = ["trials", "--objects", wide_folder, "--pose-source", "gt", "--refs", "6",
              "--distractors", "1,2", "--snapshots", "0", "--out", out]
    assert main([*common, "--seed", "2", "--trials", "1"]) == 0
    log = os.path.join(out, "trials.jsonl")
    with open(log) as f:
        first = f.read().splitlines()
    assert len(first) == 1 and json.loads(first[0])["trial"] == 0
    with open(log, "a") as f:
        f.write('{"trial": 1, "object_na')  # the line a crash cut short
    capsys.readouterr()
    assert main([*common, "--seed", "2", "--trials", "2", "--resume"]) == 0
    printed = capsys.readouterr().out
    assert "resuming, 1 trial(s)" in printed
    assert "trial 0 " not in printed and "trial 1 " in printed  # only the missing one ran
    with open(log) as f:
        lines = f.read().splitlines()
    assert lines[0] == first[0] and [json.loads(x)["trial"] for x in lines] == [0, 1]
    with open(os.path.join(out, "results.json")) as f:
        assert json.load(f)["rows"][0]["trials"] == 2
    with open(os.path.join(out, "trials.json")) as f:
        assert [r["trial"] for r in json.load(f)] == [0, 1]
    # other scene options would mix two runs: refused, naming what differs
    assert main([*common, "--seed", "3", "--trials", "2", "--resume"]) == 2
    assert "seed" in capsys.readouterr().err


def test_cli_sensitivity_resume_runs_only_the_missing_trials(wide_folder, tmp_path, capsys):
    out = str(tmp_path / "sens")
    common = ["sensitivity", "--objects", wide_folder, "--tasks", "pick", "--refs", "6",
              "--distractors", "1,2", "--rotation-bins-deg", "0,90",
              "--translation-bins-mm", "10", "--out", out]
    assert main([*common, "--trials-per-bin", "1"]) == 0
    capsys.readouterr()
    assert main([*common, "--trials-per-bin", "2", "--resume"]) == 0
    printed = capsys.readouterr().out
    assert "resuming, 3 trial(s)" in printed  # one per bin
    assert "] trial 0 " not in printed and printed.count("] trial 1 ") == 3
    with open(os.path.join(out, "sensitivity.json")) as f:
        rows = json.load(f)["rows"]
    assert [(r["rotation_deg"], r["translation_mm"], r["trials"]) for r in rows] == [
        (0.0, 0.0, 2), (90.0, 0.0, 2), (0.0, 10.0, 2)]
    with open(os.path.join(out, "sensitivity_trials.jsonl")) as f:
        assert len(f.read().splitlines()) == 6


def test_cli_refuses_an_unknown_pose_source(box_folder, tmp_path, capsys):
    code = main(["trials", "--objects", box_folder, "--trials", "1", "--pose-source",
                 "gt,nonexistent", "--out", str(tmp_path / "x")])
    assert code == 2
    assert "nonexistent" in capsys.readouterr().err


@pytest.mark.slow
def test_sensitivity_injects_the_binned_error_into_the_ground_truth(box_folder, pool):
    from graspkit.sensitivity import SensitivityConfig, run_sensitivity

    objects = library(box_folder).objects
    config = SensitivityConfig(rotation_deg=(0.0, 90.0), translation_mm=(), trials_per_bin=1,
                               tasks=("reorient",))
    results = run_sensitivity(objects, config, FAST, seed=3, distractor_pool=pool)
    exact, turned = results["rows"]
    assert (exact["rotation_deg"], turned["rotation_deg"]) == (0.0, 90.0)
    assert exact["mean_injected_rot_deg"] < 1e-3 and exact["success_rate"] == 100.0
    assert abs(turned["mean_injected_rot_deg"] - 90.0) < 1e-3  # as measured by the trial
    assert turned["success_rate"] == 0.0 and turned["failure_reasons"]
