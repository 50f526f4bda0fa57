"""``graspkit`` command line: pick-and-place trials and their sensitivity to pose error.

Usage::

    graspkit trials --objects test --trials 40 --pose-source gt,o3d --refs 8 --seed 0 --out out/t
    graspkit trials --task reorient --sources gt,coordar --trials 50 --out out/r
    graspkit trials --references onboard --sources gt --trials 10 --out out/o
    graspkit sensitivity --trials-per-bin 4 --out out/s
    graspkit onboard --objects test --object random_urdfs/130 --views 8 --out out/refs
    graspkit onboard --object random_urdfs/130 --resting-poses 2 --out out/refs2

``trials`` writes ``DIR/results.json`` (``{"config": {...}, "rows": [...]}``, the config with the
settings, the exact ``command`` and the code's git ``commit``; one row per pose source with ``pose_source, task, trials, success_rate, gave_up_rate, failure_rate, mean_looks,
pick_rate, place_rate, failure_reasons, gave_up_reasons, mean_rot_err_deg, mean_trans_err_mm, mean_final_pos_err_cm, median_final_pos_err_cm,
mean_final_rot_err_deg, median_final_rot_err_deg, s_per_trial``; the final-pose errors are
those of the ``reorient`` task, None for ``pick``), ``DIR/trials.json`` (every trial),
``DIR/summary.md`` and ``DIR/snapshots/*.png`` (the camera view with the target mask, and the
scene after the place). Each trial is appended to ``DIR/trials.jsonl`` as it ends; ``--resume``
keeps those and runs the rest (scenes depend on the seed and the trial's number alone). ``--references onboard`` takes each object's references with the
arm's wrist camera (:mod:`graspkit.onboard`) instead of the registration station.
``--look-again on`` refuses estimates the pipeline's look-again policy does not accept and
moves the camera to look again (up to ``--max-looks``), each look judged alone, then grasps or
gives up; ``fuse`` looks again while the estimate is a close call (margin < 0.1) and combines
the looks (every look's best hypotheses scored in every view), then grasps on the combined
estimate; ``off`` (the default) acts on the first estimate whatever its scores.
``sensitivity``: see :mod:`graspkit.sensitivity`; its trials go to
``DIR/sensitivity_trials.jsonl`` as they end, and ``--resume`` continues likewise. ``onboard`` records an object's reference
set with the wrist camera and writes it to ``DIR`` (``view_000.npz ...``, ``onboarding.json``);
``--resting-poses 2`` turns the object over and views it again (:mod:`graspkit.resting_pose`).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import time
from dataclasses import asdict, fields, replace

import numpy as np

from coordar.types import LookAgainPolicy
from graspkit.onboard import OnboardConfig
from graspkit.pipeline import PipelineConfig
from graspkit.pose_sources import PoseSourceUnavailable, make_pose_source, pose_source_names
from graspkit.sensitivity import SensitivityConfig
from graspkit.tasks import PICK, REORIENT, TASKS, ReorientConfig
from graspkit.trials import REFERENCE_SOURCES, STATION, TrialRecord

SENSITIVITY = SensitivityConfig()
#: ``--look-again`` values: one look; each look judged alone; the looks combined.
LOOK_AGAIN_MODES = ("off", "on", "fuse")


def _positive_int(text: str) -> int:
    value = int(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text}")
    return value


def _int_range(text: str) -> tuple[int, int]:
    parts = [int(x) for x in text.split(",")]
    if len(parts) == 1:
        parts = parts * 2
    if len(parts) != 2 or parts[0] < 0 or parts[1] < parts[0]:
        raise argparse.ArgumentTypeError(f"expected MIN,MAX with 0 <= MIN <= MAX, got {text}")
    return parts[0], parts[1]


def _source_list(text: str) -> list[str]:
    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise argparse.ArgumentTypeError("expected a comma-separated list such as gt,coordar,o3d")
    return names


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text}")
    return value


def _float_list(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text}")
    if not values or any(v < 0 for v in values):
        raise argparse.ArgumentTypeError(f"expected non-negative numbers, got {text}")
    return values


def _add_scene_arguments(t: argparse.ArgumentParser) -> None:
    """Flags shared by ``trials`` and ``sensitivity``: objects, scenes, task tolerances."""
    defaults = ReorientConfig()
    t.add_argument("--objects", default="test",
                   help="'test' (the held-out split) or a folder of OBJ/STL/URDF objects")
    t.add_argument("--millimetres", action="store_true",
                   help="meshes of an --objects folder are in millimetres")
    t.add_argument("--refs", type=_positive_int, default=8, help="reference views per object")
    t.add_argument("--seed", type=int, default=0, help="run seed (scenes depend on it only)")
    t.add_argument("--distractors", type=_int_range, default=(2, 5),
                   help="MIN,MAX distractor objects per scene (drawn from the test split)")
    t.add_argument("--no-depth-noise", action="store_true",
                   help="perfect depth for the robot camera (default: sensor noise model on)")
    t.add_argument("--position-tol-m", type=_positive_float, default=defaults.position_tol_m,
                   help="reorient: largest 3D distance of the final object centre to the "
                        "target's (metres)")
    t.add_argument("--rotation-tol-deg", type=_positive_float,
                   default=defaults.rotation_tol_deg,
                   help="reorient: largest rotation angle of the final pose to the target "
                        "(degrees; up to the symmetries of objects flagged symmetric)")
    t.add_argument("--out", required=True, help="output folder")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="graspkit",
        description="graspkit: a simulated Franka Panda picks, places and reorients objects "
                    "at the poses CoordAR estimates; onboarding references with a wrist camera; "
                    "task success against pose error.")
    sub = parser.add_subparsers(dest="command", required=True)
    t = sub.add_parser("trials", help="pose-driven pick-and-place trials in PyBullet")
    _add_scene_arguments(t)
    t.add_argument("--task", choices=TASKS, default=PICK,
                   help="pick: put the object down over a spot, any orientation; reorient: "
                        "put it down at a target position and yaw (the pose matters)")
    t.add_argument("--trials", type=_positive_int, default=40, help="trials per pose source")
    t.add_argument("--pose-source", "--sources", dest="pose_source", type=_source_list,
                   default=["gt"],
                   help=f"comma-separated pose sources (known: {', '.join(pose_source_names())})")
    t.add_argument("--snapshots", type=int, default=3, help="trials that save snapshot PNGs")
    t.add_argument("--references", choices=REFERENCE_SOURCES, default=STATION,
                   help="station: references from the registration station (knows the "
                        "object's pose); onboard: from the arm's wrist camera, frames from its "
                        "kinematics, in a scene of the object's own before its trials")
    t.add_argument("--look-again", choices=LOOK_AGAIN_MODES, default="off",
                   help="on: an estimate the calibrated look-again policy refuses is not grasped: "
                        "the robot moves the camera and estimates again, each look judged "
                        "alone, then grasps or gives up (on held-out objects it gives up on "
                        "many right poses); fuse: until the estimate passes "
                        f"{PipelineConfig().fuse_policy.describe()} the robot looks again and "
                        "combines the looks, every look's best hypotheses scored in every "
                        "view, and after the last look grasps on the combined estimate; off "
                        "(the default): it acts on the first estimate")
    t.add_argument("--max-looks", type=_positive_int, default=PipelineConfig().max_looks,
                   help="viewpoints tried with --look-again on or fuse, the first included")
    t.add_argument("--resume", action="store_true",
                   help="continue the run in --out: the trials recorded in OUT/trials.jsonl "
                        "(one line per trial, written as each finishes) are kept, the others "
                        "run; the scene options must be those of the run it continues "
                        "(--trials and --pose-source may grow)")
    o = sub.add_parser("onboard", help="record an object's reference views with the arm's "
                                       "wrist camera (frames from forward kinematics)")
    o.add_argument("--objects", default="test",
                   help="'test' (the held-out split) or a folder of OBJ/STL/URDF objects")
    o.add_argument("--millimetres", action="store_true",
                   help="meshes of an --objects folder are in millimetres")
    o.add_argument("--object", required=True, help="name of the object in --objects")
    o.add_argument("--views", type=_positive_int, default=OnboardConfig().views,
                   help="reference views to record (K)")
    o.add_argument("--resting-poses", type=int, choices=(1, 2),
                   default=OnboardConfig().resting_poses,
                   help="2: after the first views the arm turns the object onto another face "
                        "and views it again, half the views from each pose, the second pose "
                        "linked into the first pose's frame by the grasp (refined by "
                        "registration, checked; the first pose's views alone when that fails)")
    o.add_argument("--seed", type=int, default=0, help="seed of the object's resting pose")
    o.add_argument("--out", required=True, help="output folder of the reference set")
    s = sub.add_parser("sensitivity",
                       help="task success against pose error injected into the ground truth")
    _add_scene_arguments(s)
    s.add_argument("--tasks", type=_source_list, default=list(TASKS),
                   help=f"comma-separated tasks (known: {', '.join(TASKS)})")
    s.add_argument("--trials-per-bin", type=_positive_int, default=SENSITIVITY.trials_per_bin,
                   help="trials per error bin and task (raise it for tighter figures)")
    s.add_argument("--rotation-bins-deg", type=_float_list, default=SENSITIVITY.rotation_deg,
                   help="injected rotation angles (degrees, about random axes)")
    s.add_argument("--translation-bins-mm", type=_float_list,
                   default=SENSITIVITY.translation_mm,
                   help="injected translations (millimetres, random directions)")
    s.add_argument("--errors", nargs="*", metavar="TRIALS_JSON",
                   help="trials.json files of 'graspkit trials' runs: the distribution of "
                        "their sources' estimate errors is drawn on the plot (and kept in the "
                        "JSON)")
    s.add_argument("--resume", action="store_true",
                   help="continue the run in --out: the trials recorded in "
                        f"OUT/{SENSITIVITY_LOG} are kept, the others run (same scene options; "
                        "bins, tasks and trials per bin may change)")
    return parser


#: the trials of a ``graspkit trials`` / ``sensitivity`` run, one JSON line each as it ends
#: (what --resume reads), beside the options the run was started with (``<name>.options.json``)
TRIAL_LOG, SENSITIVITY_LOG = "trials.jsonl", "sensitivity_trials.jsonl"


def _trial_row(rec, **extra) -> dict:
    """A :class:`~graspkit.trials.TrialRecord` as JSON-friendly values, without its images,
    after ``extra`` (e.g. the sensitivity bin it belongs to)."""
    return {**extra, **{k: v for k, v in asdict(replace(rec, snapshot={})).items()
                        if k != "snapshot"}}


def _record(row: dict) -> TrialRecord:
    """:func:`_trial_row`'s inverse (other keys ignored)."""
    return TrialRecord(**{k: v for k, v in row.items() if k in _RECORD_FIELDS})


_RECORD_FIELDS = {f.name for f in fields(TrialRecord)}


def _trial_log(out: str, name: str, options: dict, resume: bool, command: str) -> list[dict]:
    """The rows of the log ``out/name`` when resuming (said on stdout, ``command`` first; else
    none, and a fresh log); the run's ``options`` are written beside it.

    Raises:
        ValueError: resuming with options other than the recorded run's.
    """
    log = os.path.join(out, name)
    options_path = os.path.join(out, os.path.splitext(name)[0] + ".options.json")
    done = []
    if resume and os.path.isfile(log) and os.path.isfile(options_path):
        with open(options_path) as f:
            saved = json.load(f)
        if saved != options:
            changed = sorted(k for k in set(saved) | set(options)
                             if saved.get(k) != options.get(k))
            raise ValueError(f"--resume: {out} holds a run with other options "
                             f"({', '.join(changed)}); give those again, or another --out")
        with open(log) as f:
            for line in f:
                try:
                    done.append(json.loads(line))
                except json.JSONDecodeError:  # the line a crash cut short
                    continue
    with open(options_path, "w") as f:
        json.dump(options, f, indent=1)
    tmp = log + ".tmp"  # the good lines only, so the next ones start on a line of their own
    with open(tmp, "w") as f:
        f.writelines(json.dumps(row) + "\n" for row in done)
    os.replace(tmp, log)
    if done:
        print(f"{command}: resuming, {len(done)} trial(s) already in {log}", flush=True)
    return done


def _append_row(out: str, name: str, row: dict) -> None:
    with open(os.path.join(out, name), "a") as f:
        f.write(json.dumps(row) + "\n")


def _write_snapshot(path: str, snapshot: dict) -> None:
    import cv2

    query = snapshot["query"].copy()
    mask = snapshot["mask"]
    query[mask] = (0.5 * query[mask] + 0.5 * np.array([0, 255, 0])).astype(np.uint8)
    panels = [query] + ([snapshot["after"]] if "after" in snapshot else [])
    cv2.imwrite(path, cv2.cvtColor(np.concatenate(panels, axis=1), cv2.COLOR_RGB2BGR))


def _fmt(value, digits: int = 1) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def summary_markdown(results: dict) -> str:
    """The Markdown summary of a results dict."""
    cfg = results["config"]
    task = cfg.get("task", PICK)
    reorient = task == REORIENT
    header = ("| pose source | trials | success % | gave up % | failed % | looks | pick % "
              "| place % (of picked) | rot err (deg) | trans err (mm) |")
    rule = "|---|---|---|---|---|---|---|---|---|---|"
    if reorient:
        header += " final pos err (cm) mean / median | final rot err (deg) mean / median |"
        rule += "---|---|"
    lines = [
        f"# graspkit trials: {task}", "",
        f"Objects `{cfg['objects']}`, {cfg['trials']} trials per pose source, {cfg['refs']} "
        f"reference views, seed {cfg['seed']}, depth noise "
        f"{'off' if cfg['no_depth_noise'] else 'on'}, look again "
        f"{_look_again_words(cfg)}; {cfg['wall_s']:.0f} s in all.", "",
        header + " s / trial |", rule + "---|",
    ]
    for row in results["rows"]:
        line = (f"| {row['pose_source']} | {row['trials']} | {_fmt(row['success_rate'])} | "
                f"{_fmt(row.get('gave_up_rate'))} | {_fmt(row.get('failure_rate'))} | "
                f"{_fmt(row.get('mean_looks'), 2)} | {_fmt(row['pick_rate'])} | {_fmt(row['place_rate'])} | "
                f"{_fmt(row['mean_rot_err_deg'], 2)} | {_fmt(row['mean_trans_err_mm'], 1)} |")
        if reorient:
            line += (f" {_fmt(row.get('mean_final_pos_err_cm'), 2)} / "
                     f"{_fmt(row.get('median_final_pos_err_cm'), 2)} | "
                     f"{_fmt(row.get('mean_final_rot_err_deg'), 1)} / "
                     f"{_fmt(row.get('median_final_rot_err_deg'), 1)} |")
        lines.append(line + f" {_fmt(row['s_per_trial'], 2)} |")
    lines += ["", "## Failure reasons", ""]
    for row in results["rows"]:
        reasons = ", ".join(f"{k}: {v}" for k, v in row["failure_reasons"].items()) or "none"
        gave_up = ", ".join(f"{k}: {v}" for k, v in (row.get("gave_up_reasons") or {}).items())
        lines.append(f"- **{row['pose_source']}**: {reasons}"
                     + (f"; gave up ({gave_up})" if gave_up else ""))
    lines += ["", "Gave up: the robot refused to grasp (no estimate it trusted after its looks), "
              "apart from the failed grasps; looks: viewpoints per trial, mean."]
    lift = ("Success: lifted at least 10 cm and held 1 s with both fingers in contact, then ")
    if reorient:
        tol = cfg.get("reorient", {})
        lines += [
            "", lift + "put down at the target pose (the spot and a yaw drawn per trial, the "
            "same face up), placed from the estimated pose: the final true pose's centre within "
            f"{100 * tol.get('position_tol_m', 0.015):.1f} cm (3D) and its rotation within "
            f"{tol.get('rotation_tol_deg', 15.0):.0f} degrees of the target (up to the mesh "
            "symmetries of objects flagged symmetric). Estimate errors are means over the "
            "trials where the source produced a pose; final-pose errors are over the trials "
            "where the object was put down.", ""]
    else:
        lines += [
            "", lift + "released within 3 cm (horizontally) of the target spot. Pose errors "
            "are means over the trials where the source produced a pose.", ""]
    return "\n".join(lines)


def _look_again_words(cfg: dict) -> str:
    if not cfg.get("look_again", False):
        return "off"
    if cfg.get("look_mode") == "fuse":
        return (f"fuse (up to {cfg.get('max_looks', '?')} looks combined, grasp when "
                f"{cfg.get('look_again_policy', '?')})")
    return f"on (up to {cfg.get('max_looks', '?')} looks, accept {cfg.get('look_again_policy', '?')})"


def run_trials_command(args: argparse.Namespace) -> int:
    from sim_scenes.objects import library

    from graspkit.trials import TrialConfig, run_trials

    estimators = {}
    for name in args.pose_source:
        try:
            estimators[name] = make_pose_source(name)
        except PoseSourceUnavailable as exc:
            print(f"graspkit trials: pose source {name!r} is unavailable: {exc}", file=sys.stderr)
            return 2
    lib = library(args.objects, millimetres=args.millimetres)
    if not len(lib):
        print(f"graspkit trials: no usable objects in {args.objects!r} "
              f"(skipped: {lib.skipped})", file=sys.stderr)
        return 2
    pool = library("test").objects
    config = TrialConfig(refs=args.refs, distractors=tuple(args.distractors),
                         depth_noise=not args.no_depth_noise, snapshots=max(0, args.snapshots),
                         task=args.task, reorient=_reorient_config(args),
                         references=args.references, look_again=args.look_again != "off",
                         pipeline=PipelineConfig(max_looks=args.max_looks,
                                                 fuse_looks=args.look_again == "fuse"))
    os.makedirs(os.path.join(args.out, "snapshots"), exist_ok=True)
    commit = _git_commit()  # the code the trials run, before anyone commits more
    # what a resumed run must share with the run it continues (scenes, references, task)
    options = _jsonable({
        "task": args.task, "reorient": asdict(config.reorient), "objects": args.objects,
        "millimetres": args.millimetres, "refs": args.refs, "references": args.references,
        "seed": args.seed, "distractors": list(args.distractors),
        "no_depth_noise": args.no_depth_noise, "look_mode": args.look_again,
        "max_looks": args.max_looks})
    try:
        rows = _trial_log(args.out, TRIAL_LOG, options, args.resume, "graspkit trials")
    except ValueError as exc:
        print(f"graspkit trials: {exc}", file=sys.stderr)
        return 2
    done = [_record(row) for row in rows]
    t0 = time.perf_counter()

    def progress(rec) -> None:
        # each trial is on disk as soon as it ends: a crash loses the one running
        if rec.snapshot:
            _write_snapshot(os.path.join(args.out, "snapshots",
                                         f"trial{rec.trial:03d}_{rec.pose_source}.png"),
                            rec.snapshot)
        _append_row(args.out, TRIAL_LOG, _trial_row(rec))
        status = "ok" if rec.success else ("gave up: " if rec.gave_up else "") + str(rec.failure)
        print(f"[{rec.pose_source}] trial {rec.trial} {rec.object_name}: {status} "
              f"({rec.looks} look{'s' if rec.looks != 1 else ''}, {rec.wall_s:.1f} s)", flush=True)

    rows, records = run_trials(lib.objects, args.trials, args.pose_source, seed=args.seed,
                               config=config, distractor_pool=pool, estimators=estimators,
                               progress=progress, done=done)
    wall = time.perf_counter() - t0
    run_config = {
        "task": args.task, "reorient": _jsonable(asdict(config.reorient)),
        "objects": args.objects, "trials": args.trials, "pose_sources": args.pose_source,
        "refs": args.refs, "references": args.references, "seed": args.seed,
        "distractors": list(args.distractors),
        "no_depth_noise": args.no_depth_noise, "objects_skipped": lib.skipped,
        "look_again": args.look_again != "off", "look_mode": args.look_again,
        "max_looks": args.max_looks,
        "look_again_policy": (config.pipeline.fuse_policy if config.pipeline.fuse_looks
                              else config.pipeline.look_again
                              or LookAgainPolicy.calibrated(args.refs)).describe(),
        "wall_s": wall, "trial_config": _jsonable(asdict(config)),
        "command": "graspkit " + shlex.join(args.argv), "commit": commit,
    }
    results = {"config": run_config, "rows": rows}
    with open(os.path.join(args.out, "results.json"), "w") as f:
        json.dump(results, f, indent=2)
    with open(os.path.join(args.out, "trials.json"), "w") as f:
        json.dump([_trial_row(rec) for rec in records], f, indent=1)
    with open(os.path.join(args.out, "summary.md"), "w") as f:
        f.write(summary_markdown(results))
    for row in rows:
        final = ""
        if row["median_final_rot_err_deg"] is not None:
            final = (f", final pose median {row['median_final_pos_err_cm']:.2f} cm "
                     f"{row['median_final_rot_err_deg']:.1f} deg")
        print(f"{row['pose_source']} ({row['task']}): success {row['success_rate']:.1f}%, "
              f"gave up {row['gave_up_rate']:.1f}%, failed {row['failure_rate']:.1f}% "
              f"(pick {row['pick_rate']:.1f}%, place {row['place_rate']:.1f}% of picked), "
              f"{row['mean_looks']:.2f} looks{final}, {row['s_per_trial']:.2f} s/trial, "
              f"failures {row['failure_reasons']}, gave up {row['gave_up_reasons']}")
    return 0


def run_sensitivity_command(args: argparse.Namespace) -> int:
    from sim_scenes.objects import library

    from graspkit.sensitivity import (
        plot_sensitivity, run_sensitivity, source_errors, source_median_errors,
    )
    from graspkit.trials import TrialConfig

    try:
        config = SensitivityConfig(rotation_deg=tuple(args.rotation_bins_deg),
                                   translation_mm=tuple(args.translation_bins_mm),
                                   trials_per_bin=args.trials_per_bin, tasks=tuple(args.tasks))
    except ValueError as exc:
        print(f"graspkit sensitivity: {exc}", file=sys.stderr)
        return 2
    errors, medians = {}, {}
    for path in args.errors or []:
        with open(path) as f:
            rows = json.load(f)
        errors.update(source_errors(rows))
        medians.update(source_median_errors(rows))
    lib = library(args.objects, millimetres=args.millimetres)
    if not len(lib):
        print(f"graspkit sensitivity: no usable objects in {args.objects!r} "
              f"(skipped: {lib.skipped})", file=sys.stderr)
        return 2
    trial_config = TrialConfig(refs=args.refs, distractors=tuple(args.distractors),
                               depth_noise=not args.no_depth_noise, snapshots=0,
                               reorient=_reorient_config(args))
    os.makedirs(args.out, exist_ok=True)
    commit = _git_commit()  # the code the trials run, before anyone commits more
    options = _jsonable({  # what a resumed run must share with the run it continues
        "objects": args.objects, "millimetres": args.millimetres, "refs": args.refs,
        "seed": args.seed, "distractors": list(args.distractors),
        "no_depth_noise": args.no_depth_noise, "reorient": asdict(trial_config.reorient)})
    try:
        rows = _trial_log(args.out, SENSITIVITY_LOG, options, args.resume,
                          "graspkit sensitivity")
    except ValueError as exc:
        print(f"graspkit sensitivity: {exc}", file=sys.stderr)
        return 2
    done = {(r["task"], r["sweep"], r["rotation_deg"], r["translation_mm"], r["trial"]):
            _record(r) for r in rows}

    def progress(row: dict, rec) -> None:
        _append_row(args.out, SENSITIVITY_LOG, _trial_row(rec, **row))
        status = "ok" if rec.success else rec.failure
        print(f"[{row['task']} rot {row['rotation_deg']:g} deg, trans "
              f"{row['translation_mm']:g} mm] trial {rec.trial} {rec.object_name}: {status} "
              f"({rec.wall_s:.1f} s)", flush=True)

    results = run_sensitivity(lib.objects, config, trial_config, seed=args.seed,
                              distractor_pool=library("test").objects, progress=progress,
                              done=done)
    results["config"].update({"objects": args.objects, "refs": args.refs,
                              "distractors": list(args.distractors),
                              "no_depth_noise": args.no_depth_noise,
                              "reorient": _jsonable(asdict(trial_config.reorient)),
                              "source_median_errors": medians,
                              "source_errors": {k: {"rot_deg": r, "trans_mm": t}
                                                for k, (r, t) in errors.items()},
                              "command": "graspkit " + shlex.join(args.argv), "commit": commit})
    with open(os.path.join(args.out, "sensitivity.json"), "w") as f:
        json.dump(results, f, indent=2)
    plot_sensitivity(results, os.path.join(args.out, "sensitivity.png"), errors)
    for row in results["rows"]:
        print(f"{row['task']:8s} rot {row['rotation_deg']:5.1f} deg trans "
              f"{row['translation_mm']:5.1f} mm: success {row['success_rate']:5.1f}% "
              f"of {row['trials']}, failures {row['failure_reasons']}")
    return 0


def run_onboard_command(args: argparse.Namespace) -> int:
    from sim_scenes.objects import library

    from graspkit.onboard import onboard_in_sim, save_onboarding

    lib = library(args.objects, millimetres=args.millimetres)
    records = [r for r in lib.objects if r.name == args.object]
    if not records:
        names = ", ".join(r.name for r in lib.objects[:8])
        print(f"graspkit onboard: no object {args.object!r} in {args.objects!r} "
              f"(for example: {names})", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    onboarding, _ = onboard_in_sim(records[0], seed=args.seed,
                                   config=replace(OnboardConfig(), views=args.views,
                                                  resting_poses=args.resting_poses))
    path = save_onboarding(onboarding, args.out)
    print(f"{args.object}: {len(onboarding.views)} views in {time.perf_counter() - t0:.1f} s, "
          f"object frame origin {np.round(onboarding.T_base_obj[:3, 3], 4).tolist()} m in the "
          f"robot base ({onboarding.frame['origin']}), viewpoints skipped "
          f"{onboarding.skipped or 'none'}; wrote {path}")
    for record in onboarding.resting_poses[1:]:
        print(f"second resting pose: {record['status']}, {record['views']} views"
              + (f" ({record['detail']})" if record.get("detail") else ""))
    return 0


def _reorient_config(args: argparse.Namespace) -> ReorientConfig:
    return replace(ReorientConfig(), position_tol_m=args.position_tol_m,
                   rotation_tol_deg=args.rotation_tol_deg)


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


def _git_commit() -> str | None:
    """The short commit of the checkout the command runs from, or None outside git."""
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, cwd=os.path.dirname(os.path.abspath(__file__)), timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.argv = argv  # recorded in the results, so a figure names the command that made it
    commands = {"trials": run_trials_command, "sensitivity": run_sensitivity_command,
                "onboard": run_onboard_command}
    from coordar.errors import CoordARError

    try:
        return commands[args.command](args)
    except CoordARError as exc:  # bad input: one line, not a traceback
        print(f"graspkit {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
