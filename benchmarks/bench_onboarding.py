"""Estimation accuracy with references onboarded by the arm against station references, on the
same queries.

For ``--num-objects`` objects of ``--objects`` (a seeded order, as ``graspkit trials`` draws
them), each object's K reference views are taken in two ways, as the trials take them
(:meth:`graspkit.trials.ObjectPlanner.references`): at sim_scenes' registration station
(``station``: the object alone, views split over four resting poses, posed in the mesh frame)
and by the Panda's wrist camera in a scene of the object's own (``onboard``,
:func:`graspkit.onboard.onboard_in_sim`: one resting pose, posed in the frame the first view
defines, no ground truth used); a control, ``station-1pose``, takes the station's views all in
one resting pose, so that what one resting pose costs is told apart from what the arm's views
cost. Every set has K views of 320 x 240, no depth noise. Then
``--queries`` views of the object in cluttered trial scenes (:func:`graspkit.trials.build_world`
and :func:`~graspkit.trials.capture_query`: distractors, the trial camera at 320 x 240, depth
noise on) are estimated from each set by the same estimator
(``PoseEstimator.from_pretrained()``, the default preset and its selector).

The onboarded estimate is in the onboarded frame; the simulator's truth maps it into the mesh
frame (:func:`graspkit.onboard.pose_in_mesh_frame`, evaluation only) and every estimate is
scored against the same mesh-frame ground truth by the benchmark's own code
(:class:`coordar.bench.runner.CaseEvaluator`, :func:`~coordar.bench.runner.make_record`,
:func:`coordar.bench.report.aggregate`): ADD(-S), ADD and ADD-S recall at 0.1 d, AUC of ADD,
BOP19 AR; beside them the mean and median rotation and translation errors of the estimates
made. A failed estimate (or an object the arm could not onboard) is a miss. The rotation
bins of a record are those of the query to the *nearest* reference of its set (how well the
set covers the query's view), recorded as ``rot_deg``.

    python benchmarks/bench_onboarding.py --objects test --num-objects 10 --queries 4 \\
        --seed 0 [--refs 8] [--sources station,station-1pose,onboard] [--checkpoint PATH] \
        [--threads 1] [--records OUT.jsonl] [--json OUT.json] [--note "a sentence"]

``--json`` writes a results table (``"kind": "table"``, the schema of
``coordar/bench/tables.py``) for ``scripts/results_tables.py``, with the run's settings under
``config``, the benchmark rows of every source (the keys of
:data:`coordar.bench.report.ROW_KEYS` plus the error statistics) under ``sources`` and, for
each station source beside the onboarded one, the paired outcome counts under ``paired``.
``--records`` writes every per-query record.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from dataclasses import asdict, replace

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from coordar.bench.cases import BenchCase  # noqa: E402
from coordar.bench.report import ROTATION_BINS, aggregate, errors_from_record  # noqa: E402
from coordar.bench.runner import CaseEvaluator, Outcome, Variant, make_record  # noqa: E402
from coordar.errors import InputError  # noqa: E402
from coordar.geometry.transforms import rotation_angle, translation_distance  # noqa: E402
from coordar.metrics import ADD_RECALL_FRACTION  # noqa: E402
from graspkit.onboard import OnboardConfig, pose_in_mesh_frame  # noqa: E402
from graspkit.trials import ONBOARD, STATION, TrialConfig  # noqa: E402

#: The control: the station's references from one resting pose, as the arm sees the object.
STATION_ONE_POSE = "station-1pose"
#: Onboarded by the arm over two resting poses (``--resting-poses 2``).
ONBOARD_TWO_POSES = "onboard-2poses"
#: Reference source -> (the trial settings that take its references, its name in the table).
SOURCES = {
    STATION: (dict(references=STATION), "registration station, 4 resting poses"),
    STATION_ONE_POSE: (dict(references=STATION, ref_sessions=1),
                       "registration station, 1 resting pose"),
    ONBOARD: (dict(references=ONBOARD), "onboarded by the arm, 1 resting pose"),
    ONBOARD_TWO_POSES: (dict(references=ONBOARD,
                             onboard=replace(OnboardConfig(), resting_poses=2)),
                        "onboarded by the arm, 2 resting poses"),
}
#: The sources run by default (``--resting-poses 2`` adds :data:`ONBOARD_TWO_POSES`).
DEFAULT_SOURCES = [STATION, STATION_ONE_POSE, ONBOARD]


def nearest_reference(references_mesh, T_cam_mesh_gt: np.ndarray) -> tuple[int, float]:
    """(index, degrees) of the reference whose object rotation is nearest the query's; every
    pose in the mesh frame."""
    angles = [float(np.degrees(rotation_angle(r.T_cam_obj, T_cam_mesh_gt)))
              for r in references_mesh]
    i = int(np.argmin(angles))
    return i, angles[i]


def error_stats(records: list[dict]) -> dict:
    """Mean and median rotation (degrees) and translation (millimetres) errors of the
    records with an estimate (``T_est`` and ``T_gt`` as :func:`make_record` stores them)."""
    made = [r for r in records if r["T_est"] is not None]
    rot = [np.degrees(rotation_angle(np.array(r["T_est"]), np.array(r["T_gt"]))) for r in made]
    trans = [1000 * translation_distance(np.array(r["T_est"]), np.array(r["T_gt"]))
             for r in made]

    def stat(values, fn):
        return float(fn(values)) if values else None

    return {"estimates": len(made),
            "mean_rot_err_deg": stat(rot, np.mean), "median_rot_err_deg": stat(rot, np.median),
            "mean_trans_err_mm": stat(trans, np.mean),
            "median_trans_err_mm": stat(trans, np.median),
            "median_nearest_ref_deg": stat([r["rot_deg"] for r in records], np.median)}


def is_right(record: dict) -> bool:
    """ADD(-S) below 0.1 x the diameter (a miss is wrong)."""
    e = errors_from_record(record)
    return bool(e.add_or_adds_m < ADD_RECALL_FRACTION * e.diameter_m)


def paired_counts(records: list[dict], a: str, b: str) -> dict:
    """Over the queries (``case_id``) that sources ``a`` and ``b`` both have records of: how
    many each got right (ADD(-S) < 0.1 d): ``both``, ``a`` only, ``b`` only, ``neither``."""
    by_case: dict[int, dict[str, bool]] = {}
    for r in records:
        by_case.setdefault(r["case_id"], {})[r["method"]] = is_right(r)
    out = {"both": 0, f"{a}_only": 0, f"{b}_only": 0, "neither": 0}
    for seen in by_case.values():
        if a not in seen or b not in seen:
            continue
        key = ("both" if seen[b] else f"{a}_only") if seen[a] else (
            f"{b}_only" if seen[b] else "neither")
        out[key] += 1
    return out


def two_pose_references(record, planner, fact: dict):
    """The references of ``record`` onboarded over two resting poses, taken as
    ``planner`` (an :class:`~graspkit.trials.ObjectPlanner` of the onboarded source) would
    take them (the same seed and settings), and ``T_mesh_ref``; the second pass's status and,
    from the simulator's truth, its link errors go into ``fact``."""
    from graspkit.onboard import onboard_in_sim

    cfg = planner.config
    truth: dict = {}
    onboarding, T_mesh_ref = onboard_in_sim(
        record, seed=planner.seed * 100_003 + record.object_id,
        config=replace(cfg.onboard, views=cfg.refs), robot_distance_m=cfg.robot_distance_m,
        kinematics=planner.kin, truth=truth)
    second = onboarding.resting_poses[1]
    fact["second_pose"] = {"status": second["status"], "views": second["views"],
                           **({"detail": second["detail"]} if "detail" in second else {}),
                           **truth.get("link", {})}
    return onboarding.views, T_mesh_ref


def link_stats(facts: dict) -> dict:
    """How many objects got a second pass linked into their set, and the link errors (from
    the simulator's truth) of the kinematic and the refined links, over the objects whose
    second pass was viewed (linked or rejected)."""
    seconds = [o["second_pose"] for o in facts["per_object"] if "second_pose" in o]
    viewed = [s for s in seconds if "kinematic_rot_deg" in s and "refined_rot_deg" in s]
    linked = [s for s in viewed if s["status"] == "linked"]
    statuses: dict[str, int] = {}
    for s in seconds:
        statuses[s["status"]] = statuses.get(s["status"], 0) + 1

    def stat(rows, key):
        values = [r[key] for r in rows]
        return ({"median": float(np.median(values)), "max": float(np.max(values))}
                if values else None)

    return {"objects": len(seconds), "statuses": statuses, "linked": len(linked),
            **{f"{group}_{name}_{key}": stat(rows, f"{name}_{key}")
               for group, rows in (("viewed", viewed), ("linked", linked))
               for name in ("kinematic", "refined")
               for key in ("rot_deg", "trans_mm", "add_frac")}}


def run(args) -> tuple[list[dict], dict]:
    """Every per-query record of both sources, and facts about the run (onboardings)."""
    import torch
    from tqdm import tqdm

    from coordar.estimator import PoseEstimator
    from graspkit.kinematics import PandaKinematics
    from graspkit.trials import ObjectPlanner, build_world, capture_query
    from sim_scenes.objects import library, load_model_points, load_object_mesh, model_vertices

    torch.set_num_threads(args.threads)
    lib = library(args.objects)
    if not len(lib):
        raise InputError(f"--objects: no usable objects in {args.objects!r}")
    pool = library("test").objects
    order = np.random.default_rng(args.seed).permutation(len(lib.objects))
    chosen = [lib.objects[int(i)] for i in order[:args.num_objects]]
    estimator = PoseEstimator.from_pretrained(args.checkpoint)
    config = TrialConfig(refs=args.refs)
    # JSON-safe: tuples as lists, anything else as its text
    facts_estimator = json.loads(json.dumps(asdict(estimator.config), default=str))
    kin = PandaKinematics()
    planners = {s: ObjectPlanner(replace(config, **SOURCES[s][0]), {}, kin, args.seed)
                for s in args.sources}
    evaluator = CaseEvaluator()
    records: list[dict] = []
    facts = {"estimator": facts_estimator, "per_object": [], "queries_not_visible": 0}
    bar = tqdm(total=len(chosen) * args.queries, unit="query", desc="bench-onboarding")
    for i, record in enumerate(chosen):
        points = load_model_points(record, 2048)
        verts, faces = model_vertices(record), load_object_mesh(record.mesh_path).faces
        refs, fact = {}, {"name": record.name, "diameter_m": record.diameter_m}
        for source in args.sources:
            t0 = time.perf_counter()
            try:
                if source == ONBOARD_TWO_POSES:
                    views, T_mesh_ref = two_pose_references(record, planners[source], fact)
                else:
                    views, T_mesh_ref = planners[source].references(record)
                # evaluation only: the references posed in the mesh frame, for rot_deg
                refs[source] = (views, T_mesh_ref, [
                    replace(v, T_cam_obj=pose_in_mesh_frame(v.T_cam_obj, T_mesh_ref))
                    for v in views])
            except InputError as exc:
                fact[f"{source}_error"] = str(exc)
            fact[f"{source}_s"] = round(time.perf_counter() - t0, 2)
        facts["per_object"].append(fact)
        # a source without references (a failed onboarding) is scored on another source's
        # case; when no source has any, on the station's (evaluation only, mesh frame)
        stand_in = next(iter(refs.values()), None)
        if stand_in is None:
            station = planners.get(STATION) or ObjectPlanner(
                replace(config, **SOURCES[STATION][0]), {}, kin, args.seed)
            views, T_mesh_ref = station.references(record)
            stand_in = (views, T_mesh_ref, views)
        for j in range(args.queries):
            case_id = i * args.queries + j
            rng = np.random.default_rng([args.seed, i, j])
            world = build_world(record, pool, rng, config)
            try:
                view = capture_query(world, config, rng)
            finally:
                world.scene.close()
            if view is None:
                facts["queries_not_visible"] += 1
                bar.update(1)
                continue
            query, T_gt = replace(view, T_cam_obj=None), view.T_cam_obj
            for source in args.sources:
                variant = Variant(source, estimator.config.steps, args.refs,
                                  estimator.config.selector)
                views, T_mesh_ref, views_mesh = refs.get(source) or stand_in
                nearest, _ = nearest_reference(views_mesh, T_gt)
                case = BenchCase(case_id=case_id, object_name=record.name,
                                 diameter_m=record.diameter_m, symmetric=record.symmetric,
                                 model_points=points, mesh_vertices=verts, mesh_triangles=faces,
                                 query=query, T_cam_obj_gt=T_gt, references=tuple(views_mesh),
                                 single_ref_index=nearest)
                if source not in refs:
                    outcome = Outcome(None, 0.0, error=f"onboarding: {fact[f'{source}_error']}")
                else:
                    t0 = time.perf_counter()
                    try:
                        est = estimator.estimate(query, views)
                        outcome = Outcome(pose_in_mesh_frame(est.T_cam_obj, T_mesh_ref),
                                          (time.perf_counter() - t0) * 1e3,
                                          reference_index=est.reference_index,
                                          confidence=float(est.confidence))
                    except ValueError as exc:  # EstimationError / InputError: a miss
                        outcome = Outcome(None, (time.perf_counter() - t0) * 1e3,
                                          error=f"{type(exc).__name__}: {exc}"[:500])
                rec = make_record(case, variant, outcome, evaluator.evaluate(case, outcome.T_est))
                records.append(rec)
            done = [r for r in records if r["case_id"] == case_id]
            bar.set_postfix_str(" ".join(f"{r['method']}:{'ok' if is_right(r) else 'x'}"
                                         for r in done), refresh=False)
            bar.update(1)
    bar.close()
    return records, facts


def source_rows(records: list[dict]) -> list[dict]:
    """The benchmark rows (:func:`aggregate`) of the sources, with :func:`error_stats`."""
    rows = []
    for row in aggregate(records):
        mine = [r for r in records if r["method"] == row["method"]]
        rows.append({**row, **error_stats(mine), "label": SOURCES[row["method"]][1]})
    return rows


def _f(x, digits: int = 1) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


COLUMNS = ["references", "queries", "ADD(-S)", "ADD-S", "AUC ADD", "AR",
           "rot. err mean / median", "trans. err mean / median", "nearest reference (median)",
           *(f"ADD(-S), nearest {name}° (n)" for name, _, _ in ROTATION_BINS), "ms/query"]


def table_rows(rows: list[dict]) -> list[list[str]]:
    """The cells of :data:`COLUMNS`, one row per source."""
    out = []
    for r in rows:
        bins = r["by_rotation_bin"]
        out.append([r["label"], str(r["n"]), _f(r["add_s_01d"]), _f(r["adds_01d"]),
                    _f(r["add_auc"]), _f(r["ar"]),
                    f"{_f(r['mean_rot_err_deg'], 0)}° / {_f(r['median_rot_err_deg'], 0)}°",
                    f"{_f(r['mean_trans_err_mm'])} / {_f(r['median_trans_err_mm'])} mm",
                    f"{_f(r['median_nearest_ref_deg'], 0)}°",
                    *(f"{_f(bins[name]['add_s_01d'], 0)} ({bins[name]['n']})"
                      for name, _, _ in ROTATION_BINS),
                    _f(r["ms_per_query"], 0)])
    return out


def _sources(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in SOURCES]
    if not names or unknown:
        raise argparse.ArgumentTypeError(f"expected names among {', '.join(SOURCES)}, got "
                                         f"{text!r}")
    return list(dict.fromkeys(names))


def _pairs(sources: list[str]) -> list[tuple[str, str]]:
    """The station sources each set beside the onboarded one."""
    return [(s, ONBOARD) for s in sources if s != ONBOARD] if ONBOARD in sources else []


def _paired_words(counts: dict, a: str, b: str) -> str:
    return (f"{SOURCES[a][1]} against {SOURCES[b][1]}: right with both {counts['both']}, "
            f"the first only {counts[f'{a}_only']}, the second only {counts[f'{b}_only']}, "
            f"neither {counts['neither']}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="test", help="object library (default: test)")
    parser.add_argument("--num-objects", type=int, default=10, help="objects (seeded order)")
    parser.add_argument("--queries", type=int, default=4, help="query views per object")
    parser.add_argument("--refs", type=int, default=TrialConfig().refs,
                        help="reference views per set, the same for every source")
    parser.add_argument("--sources", type=_sources, default=list(DEFAULT_SOURCES),
                        help=f"comma-separated reference sources among {', '.join(SOURCES)} "
                             f"(default {','.join(DEFAULT_SOURCES)})")
    parser.add_argument("--resting-poses", type=int, default=1, choices=(1, 2),
                        help=f"2: add the arm's set over two resting poses "
                             f"({ONBOARD_TWO_POSES}) to the sources")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--checkpoint", default=None, help="default: the shipped checkpoint")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    parser.add_argument("--records", default=None, help="write every per-query record (JSONL)")
    parser.add_argument("--json", default=None, help="write the results table (JSON)")
    parser.add_argument("--note", default="",
                        help="a sentence on the machine added to the table's note")
    args = parser.parse_args(argv)
    for name in ("num_objects", "queries", "refs", "threads"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')}: must be >= 1")
    if args.resting_poses == 2 and ONBOARD_TWO_POSES not in args.sources:
        args.sources.append(ONBOARD_TWO_POSES)

    t0 = time.perf_counter()
    records, facts = run(args)
    wall = time.perf_counter() - t0
    for path in (args.records, args.json):
        if path and os.path.dirname(path):
            os.makedirs(os.path.dirname(path), exist_ok=True)
    if args.records:
        with open(args.records, "w") as f:
            f.writelines(json.dumps(r) + "\n" for r in records)
    rows = source_rows(records)
    paired = {f"{a}|{b}": paired_counts(records, a, b) for a, b in _pairs(args.sources)}
    for line in table_rows(rows):
        print(" | ".join(line))
    failed = [o["name"] for o in facts["per_object"] if f"{ONBOARD}_error" in o]
    n_queries = len({r["case_id"] for r in records})
    links = link_stats(facts) if ONBOARD_TWO_POSES in args.sources else None
    print(f"{n_queries} queries; paired {paired}; onboarding failed for {failed or 'none'}; "
          f"{facts['queries_not_visible']} queries not visible; {wall:.0f} s")
    if links is not None:
        print(f"second resting pose: {json.dumps(links)}")
    if args.json:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, cwd=ROOT).stdout.strip() or "unknown"
        command = (f"python benchmarks/bench_onboarding.py --objects {args.objects} "
                   f"--num-objects {args.num_objects} --queries {args.queries} "
                   f"--seed {args.seed}"
                   + (f" --resting-poses {args.resting_poses}" if args.resting_poses > 1 else "")
                   + f" --json {args.json}")
        pairs = "; ".join(_paired_words(paired[f"{a}|{b}"], a, b) for a, b in _pairs(args.sources))
        note = (
            f"The same {n_queries} queries of {len(facts['per_object'])} objects ({args.objects} "
            f"split; {args.queries} cluttered trial scenes each, the trial camera at 320x240, "
            "depth noise on) estimated by the default preset from reference sets of "
            f"{args.refs} views of 320x240 each: the registration station's (the object alone, "
            "posed with the simulator's truth; its views split over four resting poses as the "
            "trials take them, or all in one) and the arm's wrist camera's (`graspkit "
            "onboard`: one resting pose, posed by forward kinematics in the frame of the first "
            "view"
            + ("; and with `--resting-poses 2`: the object turned over by the arm and viewed "
               "again, half the views from each pose, the second pose linked into the first "
               "pose's frame by the grasp's kinematics refined by registration, the first "
               "pose's views alone where it could not be turned or the link failed its check"
               + (f" ({links['linked']} of {links['objects']} objects got a linked second "
                  f"pose)" if links else "")
               if ONBOARD_TWO_POSES in args.sources else "")
            + "). The onboarded estimates are mapped onto the mesh with the simulator's "
            "truth for scoring only. Nearest reference: the rotation from the query to the "
            "closest view of the set (its median, and ADD(-S) by its bin). "
            + (f"Paired per query (ADD(-S) < 0.1 d), {pairs}. " if pairs else "")
            + (f"The arm could not onboard {', '.join(failed)} (its queries count as misses of "
               "the onboarded row). " if failed else "")
            + f"{args.threads} thread(s), one run at commit {commit}"
            + (f"; {args.note}" if args.note else "") + ".")
        data = {"kind": "table", "title": "Onboarded against station references",
                "command": command, "note": note, "columns": COLUMNS,
                "rows": table_rows(rows),
                "config": {"objects": args.objects, "num_objects": args.num_objects,
                           "queries": args.queries, "refs": args.refs,
                           "sources": args.sources, "seed": args.seed,
                           "checkpoint": args.checkpoint, "threads": args.threads,
                           "commit": commit, "wall_s": round(wall, 1),
                           "trial_config": json.loads(json.dumps(asdict(TrialConfig(
                               refs=args.refs)), default=str)),
                           **facts},
                "sources": rows, "paired": paired,
                **({"second_pose": links} if links is not None else {})}
        with open(args.json, "w") as f:
            f.write(json.dumps(data, indent=1, allow_nan=False) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
