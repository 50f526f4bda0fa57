"""``coordar demo``: the whole chain, perception to pick-and-place, in one command.

What it does, in order (everything seeded by ``--seed``):

1. registers a held-out object (``--object``, default the duck): ``--refs`` K reference views at
   the registration station (the object alone, cameras over the upper hemisphere, known poses;
   two resting poses, as ``graspkit trials`` does);
2. places it on a cluttered table in front of a Panda and takes the robot camera's RGB-D frame
   and the target mask (depth-sensor noise on);
3. estimates the pose from every reference with the checkpoint and keeps the best by the
   estimator's default selector (``EstimatorConfig.selector``);
4. plans a grasp from the estimate (graspkit) and executes the pick-and-place in PyBullet;
5. prints a report (pose error against the simulator's ground truth, selected reference and all
   scores, grasp outcome, timings) and writes pictures and ``report.json`` under ``--out``.

Pictures: ``query_poses.png`` (the robot camera's view with the predicted pose box in red and the
ground truth in green, plus a close-up), ``references.png`` (the reference views with their
selection scores), ``roc_maps.png`` (reference / predicted / ground-truth ROC maps side by side),
``token_steps.png`` (the token map filling in pass by pass), ``grasp.png`` (the planned grasp and
the scene after the place, PyBullet renders).

Example::

    coordar demo                                   # shipped checkpoint, out/demo
    coordar demo --checkpoint runs/estimator/model --seed 3 --refs 16 --out out/demo3
"""

from __future__ import annotations

import argparse
import sys
import time

from coordar_cli.commands._shared import add_estimator_arguments, estimator_overrides, positive_int

#: The keys of ``report.json`` (tests check them).
REPORT_KEYS = ("object", "seed", "refs", "checkpoint", "estimator", "pose", "selection", "grasp",
               "timings_s", "pictures", "wall_s")
#: The pictures written under ``--out``.
PICTURES = ("query_poses.png", "references.png", "roc_maps.png", "token_steps.png", "grasp.png")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    parser.add_argument("--seed", type=int, default=0, help="scene and reference seed (default 0)")
    parser.add_argument("--refs", type=positive_int, default=8,
                        help="reference views (default 8)")
    parser.add_argument("--references", choices=("station", "onboard"), default="station",
                        help="where the reference views come from: the registration station "
                             "(the object's pose known in each), or onboard: the arm's wrist "
                             "camera, poses from its kinematics in a frame of its own "
                             "(graspkit.onboard; the truth maps that frame onto the mesh for "
                             "the error report only)")
    parser.add_argument("--object", default="duck",
                        help="held-out object to pick, a name from the test split such as duck, "
                             "mug, teddy, lego or random_urdfs/120 (default duck)")
    add_estimator_arguments(parser)
    parser.add_argument("--trace-steps", type=positive_int, default=8,
                        help="passes shown in token_steps.png (default 8)")
    parser.add_argument("--no-depth-noise", action="store_true",
                        help="perfect depth for the robot camera (default: sensor noise on)")
    parser.add_argument("--quick", action="store_true",
                        help="reduced run for smoke tests: at most 4 references, 3 trace passes")


class _Progress:
    """Numbered progress lines with the time each stage took."""

    def __init__(self, total: int):
        self.total, self.i, self.t0, self.times = total, 0, None, {}
        self.key = None

    def start(self, key: str, text: str) -> None:
        self.i += 1
        self.key, self.t0 = key, time.perf_counter()
        print(f"[{self.i}/{self.total}] {text} ...", flush=True)

    def done(self, text: str = "") -> float:
        dt = time.perf_counter() - self.t0
        self.times[self.key] = round(dt, 3)
        print(f"      {text + ', ' if text else ''}{dt:.1f} s", flush=True)
        return dt


class _FixedEstimate:
    """Hands the pipeline an estimate already made (so the network runs once per frame)."""

    def __init__(self, result, error: Exception | None):
        self.result, self.error = result, error

    def estimate(self, query, references):
        if self.error is not None:
            raise self.error
        return self.result


def _find_object(name: str):
    """(record, distractor pool) of a test-split object, or (None, message)."""
    from sim_scenes import library

    lib = library("test")
    for rec in lib.objects:
        if rec.name == name:
            return rec, lib.objects
    named = [r.name for r in lib.objects if not r.name.startswith("random_urdfs")]
    return None, (f"no object {name!r} in the test split; try one of {', '.join(named)} or "
                  "random_urdfs/NNN (NNN ending in 0)")


def run(args: argparse.Namespace) -> int:
    import json
    import os
    from dataclasses import replace

    import numpy as np
    import torch

    from coordar.errors import CheckpointError
    from coordar.estimator import PoseEstimator
    from graspkit.collision import PyBulletCollisionChecker
    from graspkit.execution import Executor
    from graspkit.kinematics import PandaKinematics
    from graspkit.pipeline import GraspPipeline
    from graspkit.trials import TrialConfig, build_world, capture_query, render_references
    from sim_scenes import load_model_points

    t_start = time.perf_counter()
    refs_k = min(args.refs, 4) if args.quick else args.refs
    trace_steps = min(args.trace_steps, 3) if args.quick else args.trace_steps
    record, pool = _find_object(args.object)
    if record is None:
        print(f"coordar demo: {pool}", file=sys.stderr)
        return 2
    os.makedirs(args.out, exist_ok=True)
    config = TrialConfig(refs=refs_k, camera_size_px=(640, 480), camera_distance_m=(0.38, 0.5),
                         distractors=(3, 5), depth_noise=not args.no_depth_noise)
    print(f"CoordAR demo: object {record.name} (held out, diameter {1e3 * record.diameter_m:.0f} "
          f"mm), seed {args.seed}, {refs_k} reference views", flush=True)
    prog = _Progress(6)

    prog.start("load", "loading the estimator")
    overrides = estimator_overrides(args)
    try:
        est = PoseEstimator.from_pretrained(args.checkpoint, **overrides)
    except CheckpointError as exc:
        print(f"coordar demo: cannot load the checkpoint: {exc}\n  pass --checkpoint PATH "
              "(a run's model, e.g. runs/estimator/model) or train one with "
              "`coordar train estimator`", file=sys.stderr)
        return 2
    if est.config.steps > est.net.config.num_tokens:
        print(f"coordar demo: --steps {est.config.steps} is more than the "
              f"{est.net.config.num_tokens} tokens of the map", file=sys.stderr)
        return 2
    n_params = sum(p.numel() for p in est.net.parameters())
    prog.done(f"{n_params / 1e6:.1f} M parameters, {torch.get_num_threads()} CPU threads, "
              f"{est.config.steps} generation step(s)")

    if args.references == "onboard":
        from graspkit.onboard import OnboardConfig, onboard_in_sim

        prog.start("references", f"onboarding: the arm's wrist camera takes {refs_k} views")
        onboarding, T_mesh_obj = onboard_in_sim(
            record, seed=args.seed, config=replace(OnboardConfig(), views=refs_k))
        references = onboarding.views
        prog.done(f"{len(references)} views from the arm ({sum(onboarding.skipped.values())} "
                  "viewpoints skipped), object frame at the first view's centroid")
    else:
        prog.start("references",
                   f"capturing {refs_k} reference views at the registration station")
        references = render_references(record, refs_k, config.ref_size_px, seed=args.seed,
                                       sessions=config.ref_sessions)
        T_mesh_obj = np.eye(4)  # the station's references are posed in the mesh frame
        prog.done(f"{len(references)} views of {config.ref_size_px[0]}x{config.ref_size_px[1]}")

    prog.start("scene", "building a cluttered scene and taking the robot camera's RGB-D frame")
    rng = np.random.default_rng(args.seed)
    world = build_world(record, pool, rng, config)
    try:
        query = capture_query(world, config, rng)
        if query is None:
            print(f"coordar demo: the target is hidden from every camera pose tried with seed "
                  f"{args.seed}; try another --seed", file=sys.stderr)
            return 1
        T_gt = query.T_cam_obj
        query_est = replace(query, T_cam_obj=None)  # the estimator never sees the truth
        prog.done(f"{len(world.scene.distractors)} distractors, {int(query.mask.sum())} target "
                  f"pixels in a {query.shape[1]}x{query.shape[0]} frame")

        prog.start("estimate", f"estimating the pose from each of the {len(references)} "
                   f"references, selecting with {est.config.selector}")
        estimate, est_error = None, None
        try:
            estimate = est.estimate(query_est, references)
        except ValueError as exc:  # EstimationError, or an InputError about the views
            est_error = exc
        prog.done("no pose: " + str(est_error) if estimate is None else
                  f"reference {estimate.reference_index} selected, confidence "
                  f"{estimate.confidence:.2f}, margin {estimate.margin:.2f}")

        prog.start("grasp", "planning and executing the pick-and-place")
        kin = PandaKinematics()
        pipeline = GraspPipeline(references, _FixedEstimate(estimate, est_error), kin,
                                 config=config.pipeline)
        obstacles = [world.scene.table_id] + [b.body_id for b in world.scene.distractors]
        checker = PyBulletCollisionChecker(world.robot, obstacles)
        t_plan = time.perf_counter()
        plan = pipeline.plan(query_est, q_current=world.robot.arm_q(),
                             T_world_base=world.robot.T_world_base, collision_checker=checker,
                             support_height_m=0.0)
        plan_s = time.perf_counter() - t_plan
        snap_cam = _snapshot_camera(world)
        grasp_img, result = None, None
        if plan.ok:
            grasp_img = _render_planned_grasp(world, plan, snap_cam)
            executor = Executor(world.robot, kin, config.execution, config.physics.timestep_s)
            result = executor.execute(plan.T_world_grip, plan.opening_m,
                                      world.scene.target.body_id, world.place_xy,
                                      object_center_world=plan.object_center_world,
                                      q_pregrasp=plan.q_pregrasp, preshape_m=plan.preshape_m)
            # the trial is over: send the arm home (teleport, no physics step) so it does not
            # hide the placed object in the picture
            world.robot.reset(world.robot.home_q)
        after_img = world.scene.render(snap_cam[0], snap_cam[1], *snap_cam[2]).rgb
        grasp = _grasp_report(plan, result, plan_s)
        prog.done(_grasp_line(grasp))

        prog.start("pictures", "writing the report and pictures")
        points = load_model_points(record, 2048)
        # evaluation only: the estimate and the references in the mesh frame of the truth
        estimate_mesh, references_mesh = _in_mesh_frame(estimate, references, T_mesh_obj)
        pose = _pose_report(estimate_mesh, T_gt, points, record)
        selection = _selection_report(estimate_mesh, est_error, T_gt, points, record,
                                      est.config.selector)
        pictures = _write_pictures(args.out, est, query, references_mesh, estimate_mesh, T_gt,
                                   points, plan, grasp, grasp_img, after_img, trace_steps)
        prog.done(f"{len(pictures)} pictures")
    finally:
        world.scene.close()

    wall = time.perf_counter() - t_start
    report = {
        "object": {"name": record.name, "diameter_m": record.diameter_m,
                   "symmetric": record.symmetric},
        "seed": args.seed,
        "refs": len(references),
        "references": args.references,
        "checkpoint": args.checkpoint or "shipped (coordar/checkpoints/coordar_small)",
        "estimator": {"steps": est.config.steps, "schedule": est.config.schedule,
                      "order": est.config.order, "temperature": est.config.temperature,
                      "selector": est.config.selector, "timing_ms": None if estimate is None else
                      {k: round(v, 1) for k, v in estimate.timing_ms.items()},
                      "trace_steps": trace_steps},
        "pose": pose,
        "selection": selection,
        "grasp": grasp,
        "timings_s": prog.times,
        "pictures": pictures,
        "wall_s": round(wall, 2),
    }
    with open(os.path.join(args.out, "report.json"), "w") as f:
        json.dump(report, f, indent=2)
    _print_report(report)
    print(f"wrote {os.path.join(args.out, 'report.json')} and {len(pictures)} pictures in "
          f"{args.out} ({wall:.1f} s in all)")
    return 0


# ------------------------------------------------------------------------------ reports
def _pose_report(estimate, T_gt, points, record) -> dict:
    """Errors of the selected pose against the simulator's truth (None without a pose)."""
    import numpy as np

    from coordar.geometry.transforms import rotation_angle, translation_distance
    from coordar.metrics import evaluate_pose

    out = {"T_cam_obj_gt": np.round(T_gt, 6).tolist(), "T_cam_obj_est": None,
           "rot_err_deg": None, "trans_err_mm": None, "add_m": None, "adds_m": None,
           "add_over_diameter": None, "adds_over_diameter": None, "correct_at_0.1d": False}
    if estimate is None:
        return out
    err = evaluate_pose(estimate.T_cam_obj, T_gt, points, record.diameter_m,
                        symmetric=record.symmetric)
    out.update({
        "T_cam_obj_est": np.round(estimate.T_cam_obj, 6).tolist(),
        "rot_err_deg": round(float(np.rad2deg(rotation_angle(estimate.T_cam_obj, T_gt))), 3),
        "trans_err_mm": round(1e3 * translation_distance(estimate.T_cam_obj, T_gt), 2),
        "add_m": round(err.add_m, 5), "adds_m": round(err.adds_m, 5),
        "add_over_diameter": round(err.add_m / record.diameter_m, 4),
        "adds_over_diameter": round(err.adds_m / record.diameter_m, 4),
        "correct_at_0.1d": bool(err.add_or_adds_m < 0.1 * record.diameter_m),
    })
    return out


def _selection_report(estimate, error, T_gt, points, record, selector: str) -> dict:
    """Every hypothesis with its selection score and its true error (what an oracle would pick)."""
    import numpy as np

    from coordar.geometry.transforms import rotation_angle
    from coordar.metrics import add

    if estimate is None:
        return {"selector": selector, "reference_index": None, "confidence": None,
                "margin": None, "hypotheses": [], "skipped": {}, "error": str(error)}
    hyps = []
    for h in estimate.hypotheses:
        a = add(h.T_cam_obj[:3, :3], h.T_cam_obj[:3, 3], T_gt[:3, :3], T_gt[:3, 3], points)
        hyps.append({"reference_index": h.reference_index, "view": h.view, "flip": h.flip,
                     "score": round(float(h.score), 4),
                     "inlier_ratio": round(float(h.inlier_ratio), 4),
                     "token_confidence": round(float(h.token_confidence), 4),
                     "rot_err_deg": round(float(np.rad2deg(rotation_angle(h.T_cam_obj, T_gt))), 2),
                     "add_over_diameter": round(float(a / record.diameter_m), 4)})
    best = min(hyps, key=lambda h: h["add_over_diameter"])["reference_index"] if hyps else None
    return {"selector": selector, "reference_index": estimate.reference_index,
            "confidence": round(float(estimate.confidence), 4),
            "margin": round(float(estimate.margin), 4),
            "oracle_reference_index": best, "hypotheses": hyps,
            "skipped": {str(k): v for k, v in estimate.skipped.items()}, "error": None}


def _hypothesis_label(h: dict) -> str:
    """``3`` for reference 3's own hypothesis, ``3v2`` its 2nd virtual view, ``3f1`` flipped
    about the 1st flip axis (``3v2f1`` both)."""
    return (f"{h['reference_index']}" + (f"v{h['view']}" if h.get("view") else "")
            + (f"f{h['flip']}" if h.get("flip") else ""))


def _grasp_report(plan, result, plan_s: float) -> dict:
    out = {"planned": plan.ok, "decline_reason": plan.decline_reason, "detail": plan.detail,
           "opening_m": None if not plan.ok else round(float(plan.opening_m), 4),
           "candidates_tried": plan.tried, "plan_s": round(plan_s, 3),
           "picked": False, "placed": False, "success": False, "failure": plan.decline_reason,
           "lift_m": None, "place_error_m": None, "stages": []}
    if result is not None:
        import math
        out.update({"picked": result.picked, "placed": result.placed,
                    "success": result.success, "failure": result.failure,
                    "lift_m": round(float(result.lift_m), 4),
                    "place_error_m": None if math.isnan(result.place_error_m)
                    else round(float(result.place_error_m), 4),
                    "stages": list(result.stages), "sim_time_s": round(result.sim_time_s, 2)})
    return out


def _grasp_line(grasp: dict) -> str:
    if not grasp["planned"]:
        return f"grasp declined: {grasp['decline_reason']} ({grasp['detail']})"
    if grasp["success"]:
        return (f"picked and placed {100 * grasp['place_error_m']:.1f} cm from the target spot")
    return f"grasp failed: {grasp['failure']}" + (" (picked)" if grasp["picked"] else "")


#: How many of the best-scored hypotheses the report line names (report.json keeps them all).
SHOWN_HYPOTHESES = 5


def _print_report(r: dict) -> None:
    pose, sel, g = r["pose"], r["selection"], r["grasp"]
    print("\nResult")
    if pose["T_cam_obj_est"] is None:
        print(f"  pose:      no estimate ({sel['error']})")
    else:
        verdict = "correct" if pose["correct_at_0.1d"] else "wrong"
        print(f"  pose:      rotation error {pose['rot_err_deg']:.1f} deg, translation error "
              f"{pose['trans_err_mm']:.1f} mm, ADD {pose['add_over_diameter']:.3f} d "
              f"({1e3 * pose['add_m']:.1f} mm) -> {verdict} at 0.1 d")
        # the hypotheses run to a hundred with the flips: the best few say what was chosen
        ranked = sorted(sel["hypotheses"], key=lambda h: -h["score"])
        scores = ", ".join(f"{_hypothesis_label(h)}: {h['score']:.3f}"
                           for h in ranked[:SHOWN_HYPOTHESES])
        print(f"  selection: reference {sel['reference_index']} of {r['refs']} ({sel['selector']}, "
              f"best {min(SHOWN_HYPOTHESES, len(ranked))} of {len(ranked)} hypotheses: "
              f"{scores}); confidence {sel['confidence']:.2f}; the best in hindsight was "
              f"reference {sel['oracle_reference_index']}")
    print(f"  grasp:     {_grasp_line(g)}")
    t = r["timings_s"]
    est_ms = r["estimator"]["timing_ms"] or {}
    parts = ", ".join(f"{k} {v:.0f} ms" for k, v in est_ms.items() if k != "total")
    print(f"  timings:   estimate {t.get('estimate', 0):.2f} s ({parts}); load "
          f"{t.get('load', 0):.1f} s; references {t.get('references', 0):.1f} s; scene "
          f"{t.get('scene', 0):.1f} s; grasp {t.get('grasp', 0):.1f} s; pictures "
          f"{t.get('pictures', 0):.1f} s")


# ------------------------------------------------------------------------------ pictures
def _snapshot_camera(world):
    """A side camera that sees the robot, the target and the target spot."""
    import numpy as np

    from coordar.geometry.camera import intrinsics_from_fov
    from coordar.geometry.transforms import look_at

    target = world.scene.object_pose(world.scene.target)[:3, 3]
    spot = np.r_[world.place_xy, 0.0]
    side = np.sign(spot[1] - target[1]) or 1.0
    centre = 0.5 * (target + spot) + np.array([-0.08, 0.0, 0.06])
    eye = centre + np.array([0.42, side * 0.42, 0.36])
    T_world_cam = look_at(eye, centre)
    return T_world_cam, intrinsics_from_fov(640, 480, 50.0), (640, 480)


def _render_planned_grasp(world, plan, snap_cam):
    """The arm teleported to the planned grasp (fingers pre-shaped), rendered, and put back;
    no physics step happens in between, so the scene is left as it was."""
    q0, opening0 = world.robot.arm_q(), world.robot.opening()
    world.robot.reset(plan.q_grasp, plan.preshape_m)
    img = world.scene.render(snap_cam[0], snap_cam[1], *snap_cam[2]).rgb
    world.robot.reset(q0, opening0)
    return img


def _in_mesh_frame(estimate, references, T_mesh_obj):
    """``estimate`` (None passes through) and ``references`` with every ``T_cam_obj`` of the
    references' object frame re-expressed in the mesh frame, ``T_cam_mesh = T_cam_obj @
    inv(T_mesh_obj)``: what the report and pictures compare with the truth."""
    from dataclasses import replace

    from graspkit.onboard import pose_in_mesh_frame

    def to_mesh(T_cam_obj):
        return pose_in_mesh_frame(T_cam_obj, T_mesh_obj)

    refs = [replace(r, T_cam_obj=to_mesh(r.T_cam_obj)) for r in references]
    if estimate is None:
        return None, refs
    hyps = [replace(h, T_cam_obj=to_mesh(h.T_cam_obj)) for h in estimate.hypotheses]
    return replace(estimate, T_cam_obj=to_mesh(estimate.T_cam_obj), hypotheses=hyps), refs


def _write_pictures(out_dir, est, query, references, estimate, T_gt, points, plan, grasp,
                    grasp_img, after_img, trace_steps) -> dict:
    import os

    import numpy as np

    from coordar import viz
    from coordar.geometry.roc import query_roc_map, reference_roc_map
    from coordar.geometry.transforms import invert

    paths = {}
    corners = viz.box_corners(points)

    # 1. the query with the predicted (red) and ground-truth (green) boxes
    img = viz.draw_pose_box(query.rgb, T_gt, query.K, corners, viz.GT_COLOR)
    if estimate is not None:
        img = viz.draw_pose_box(img, estimate.T_cam_obj, query.K, corners, viz.PRED_COLOR)
    title = "robot camera: prediction red, ground truth green"
    if estimate is None:
        title = "robot camera: ground truth green (no estimate)"
    close = viz.zoom_to_mask(img, query.mask, margin=2.2, size=img.shape[0])
    paths["query_poses"] = viz.save_png(
        os.path.join(out_dir, "query_poses.png"),
        viz.hstack([viz.caption(img, title), viz.caption(close, "close-up")]))

    # 2. the references, scored; the selected one framed in red
    scores = {}  # a reference's best hypothesis (itself, its virtual views, their flips)
    for h in [] if estimate is None else estimate.hypotheses:
        scores[h.reference_index] = max(h.score, scores.get(h.reference_index, -np.inf))
    chosen = None if estimate is None else estimate.reference_index
    thumbs = []
    for i, r in enumerate(references):
        t = viz.zoom_to_mask(r.rgb, r.mask, margin=1.6, size=160)
        if i == chosen:
            t = t.copy()
            t[:4], t[-4:], t[:, :4], t[:, -4:] = viz.PRED_COLOR, viz.PRED_COLOR, viz.PRED_COLOR, \
                viz.PRED_COLOR
        label = f"ref {i}: " + (f"score {scores[i]:.3f}" if i in scores else "no hypothesis")
        thumbs.append(viz.caption(t, [label, "selected" if i == chosen else ""]))
    paths["references"] = viz.save_png(os.path.join(out_dir, "references.png"),
                                       viz.grid(thumbs, cols=min(4, len(thumbs))))

    # 3. reference / predicted / ground-truth ROC maps of the selected pair
    i = 0 if chosen is None else chosen
    ref, q_crop, r_crop = references[i], est.crop(query), est.crop(references[i])
    # the frame S of the reference crop, as the network computes it (coordar.nn.inputs)
    ref_roc, ref_valid, frame = reference_roc_map(r_crop.depth, r_crop.mask, r_crop.K)
    gt_roc, gt_valid = query_roc_map(q_crop.depth, q_crop.mask, q_crop.K,
                                     ref.T_cam_obj @ invert(T_gt), frame)
    if estimate is not None:
        pred_roc = estimate.roc_map
    else:
        pred_roc = est.predict(query, [ref])[0].roc
    pred_valid = np.any(pred_roc != 0, axis=-1) & q_crop.mask
    both = pred_valid & gt_valid
    def panel(img, text):
        return viz.caption(_upscale(img, 192), text)

    panels = [
        panel(r_crop.rgb, f"reference {i} (crop)"),
        panel(viz.roc_to_rgb(ref_roc, ref_valid), "reference ROC"),
        panel(q_crop.rgb, "query (crop)"),
        panel(viz.roc_to_rgb(pred_roc, pred_valid), "predicted ROC"),
        panel(viz.roc_to_rgb(gt_roc, gt_valid), "ground-truth ROC"),
        panel(viz.roc_error_to_rgb(pred_roc, gt_roc, both),
              f"|pred-gt| 0-0.2, mean {_mean(pred_roc, gt_roc, both):.3f}"),
    ]
    paths["roc_maps"] = viz.save_png(os.path.join(out_dir, "roc_maps.png"), viz.hstack(panels))

    # 4. the token map filling in, pass by pass
    if getattr(est.net.config, "head", None) == "tokens":
        steps = max(1, min(trace_steps, est.net.config.num_tokens))
        trace = viz.trace_generation(est.net, [r_crop], q_crop, steps=steps,
                                     schedule=est.config.schedule, order=est.config.order,
                                     temperature=est.config.temperature, seed=est.config.seed)[0]
        sheet = viz.caption(viz.token_step_grid(trace, cols=4),
                            f"token generation for reference {i}, {steps} passes "
                            f"({est.config.schedule} schedule, {est.config.order} order); "
                            f"the estimate used {est.config.steps}")
    else:
        sheet = viz.caption(np.full((192, 192, 3), 60, np.uint8),
                            "regression head: no tokens")
    paths["token_steps"] = viz.save_png(os.path.join(out_dir, "token_steps.png"), sheet)

    # 5. the grasp: planned configuration, and the scene after the attempt
    if grasp_img is not None:
        first = viz.caption(grasp_img, f"planned grasp (opening {100 * grasp['opening_m']:.1f} "
                                       "cm, from the estimated pose)")
    else:
        first = viz.caption(after_img, f"grasp declined: {grasp['decline_reason']}")
    status = "success" if grasp["success"] else f"failed: {grasp['failure']}"
    panels = [first]
    if grasp_img is not None:
        panels.append(viz.caption(after_img, f"after the pick-and-place: {status} (arm sent home)"))
    paths["grasp"] = viz.save_png(os.path.join(out_dir, "grasp.png"), viz.hstack(panels))
    return paths


def _upscale(img, size: int):
    """A square crop resized to ``size`` pixels (nearest neighbour: pixels stay visible)."""
    import cv2

    if img.shape[:2] == (size, size):
        return img
    return cv2.resize(img, (size, size), interpolation=cv2.INTER_NEAREST)


def _mean(a, b, valid) -> float:
    import numpy as np

    if not valid.any():
        return float("nan")
    return float(np.linalg.norm(a[valid] - b[valid], axis=-1).mean())
