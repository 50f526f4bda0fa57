"""How accurate must a pose be? Task success against pose error injected into the ground truth.

For each task (``pick``, ``reorient``; :mod:`graspkit.tasks`) and each bin of injected error,
trials run as in :mod:`graspkit.trials` with the ground-truth pose turned by exactly the bin's
angle about a random axis through the object's centre and moved by exactly the bin's distance in
a random direction (:func:`perturb_pose`). Two sweeps share the error-free bin: rotation alone
(``rotation_deg``) and translation alone (``translation_mm``). Trial ``i`` of every bin and task
sees the same scene, object and reorient target, and the error's axis and direction come from
``(seed, i)`` alone, so the bins of a trial differ only in the size of the error.

:func:`run_sensitivity` returns the figures as a JSON-friendly dict; :func:`plot_sensitivity`
draws them (success against rotation, and against translation, one line per task), optionally
with the distribution of the estimate errors that pose sources made in ``graspkit trials`` runs
(:func:`source_errors`) on the same axes.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, replace
from typing import Callable, Sequence

import numpy as np

from coordar.errors import EstimationError, InputError
from coordar.geometry.transforms import axis_angle_to_matrix, make_transform
from coordar.types import PoseEstimate, RGBDView
from coordar.validation import check_transform


@dataclass(frozen=True)
class SensitivityConfig:
    """The error bins and trial count of a sensitivity run.

    Attributes:
        rotation_deg: injected rotation angles (degrees, about random axes), 0 included.
        translation_mm: injected translations (millimetres, random directions), run with no
            rotation; a 0 here is dropped (the rotation sweep's 0 bin stands for it).
        trials_per_bin: trials per bin and task (each one a full simulated pick).
        tasks: the tasks measured.
    """

    rotation_deg: tuple[float, ...] = (0.0, 10.0, 20.0, 45.0, 90.0)
    translation_mm: tuple[float, ...] = (5.0, 10.0, 20.0)
    trials_per_bin: int = 3
    tasks: tuple[str, ...] = ("pick", "reorient")

    def __post_init__(self) -> None:
        from graspkit.tasks import check_task

        if not self.rotation_deg or any(not 0 <= a <= 180 for a in self.rotation_deg):
            raise InputError(f"rotation_deg: expected angles in [0, 180], got {self.rotation_deg}")
        if any(not d >= 0 for d in self.translation_mm):
            raise InputError(f"translation_mm: expected distances >= 0, got {self.translation_mm}")
        if self.trials_per_bin <= 0:
            raise InputError(f"trials_per_bin: must be positive, got {self.trials_per_bin}")
        if not self.tasks:
            raise InputError("tasks: give at least one task")
        for i, task in enumerate(self.tasks):
            check_task(task, f"tasks[{i}]")

    def bins(self) -> list[tuple[str, float, float]]:
        """(sweep, rotation_deg, translation_mm) of every bin, rotation sweep first."""
        out = [("rotation", float(a), 0.0) for a in sorted(set(self.rotation_deg))]
        out += [("translation", 0.0, float(d)) for d in sorted(set(self.translation_mm)) if d > 0]
        return out


def random_unit(rng: np.random.Generator) -> np.ndarray:
    """(3,) a direction drawn uniformly on the sphere."""
    v = rng.normal(size=3)
    while np.linalg.norm(v) < 1e-9:  # pragma: no cover - measure-zero event
        v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def perturb_pose(T_a_obj: np.ndarray, angle_rad: float, translation_m: float,
                 axis_obj: np.ndarray, direction_a: np.ndarray,
                 center_obj: np.ndarray | None = None) -> np.ndarray:
    """``T_a_obj`` turned by ``angle_rad`` about ``axis_obj`` (object frame) through
    ``center_obj``, then its centre moved by ``translation_m`` along ``direction_a`` (frame a).

    The result's rotation angle to ``T_a_obj`` is exactly ``angle_rad`` and its centre is exactly
    ``translation_m`` away (4x4, metres, radians).

    Args:
        T_a_obj: 4x4 pose. axis_obj, direction_a: (3,) non-zero vectors (normalised here).
        center_obj: (3,) the point the rotation keeps fixed (object frame; default the origin).
    """
    T_a_obj = check_transform(T_a_obj, "T_a_obj")
    if not (np.isfinite(angle_rad) and angle_rad >= 0):
        raise InputError(f"angle_rad: expected a finite angle >= 0, got {angle_rad}")
    if not (np.isfinite(translation_m) and translation_m >= 0):
        raise InputError(f"translation_m: expected a finite distance >= 0, got {translation_m}")
    axis = np.asarray(axis_obj, dtype=np.float64).reshape(-1)
    direction = np.asarray(direction_a, dtype=np.float64).reshape(-1)
    for name, v in (("axis_obj", axis), ("direction_a", direction)):
        if v.shape != (3,) or not np.all(np.isfinite(v)) or np.linalg.norm(v) < 1e-12:
            raise InputError(f"{name}: expected a non-zero 3-vector, got {v}")
    c = np.zeros(3) if center_obj is None else np.asarray(center_obj, dtype=np.float64).reshape(3)
    R_e = axis_angle_to_matrix(axis, float(angle_rad))
    T = T_a_obj @ make_transform(R_e, c - R_e @ c)
    T[:3, 3] += float(translation_m) * direction / np.linalg.norm(direction)
    return T


class InjectedErrorEstimator:
    """The query's ground-truth ``T_cam_obj`` with a fixed error (evaluation only).

    Args:
        angle_rad, translation_m: the error's size (see :func:`perturb_pose`).
        axis_obj: (3,) rotation axis in the object frame.
        direction_cam: (3,) translation direction in the camera frame.
        center_obj: (3,) the object's centre (object frame), kept fixed by the rotation.
    """

    def __init__(self, angle_rad: float, translation_m: float, axis_obj: np.ndarray,
                 direction_cam: np.ndarray, center_obj: np.ndarray | None = None) -> None:
        self.angle_rad = float(angle_rad)
        self.translation_m = float(translation_m)
        self.axis_obj = np.asarray(axis_obj, dtype=np.float64)
        self.direction_cam = np.asarray(direction_cam, dtype=np.float64)
        self.center_obj = None if center_obj is None else np.asarray(center_obj, dtype=np.float64)

    def estimate(self, query: RGBDView, references: Sequence[RGBDView]) -> PoseEstimate:
        if query.T_cam_obj is None:
            raise EstimationError("injected error: the query view carries no ground truth")
        T = perturb_pose(query.T_cam_obj, self.angle_rad, self.translation_m, self.axis_obj,
                         self.direction_cam, self.center_obj)
        return PoseEstimate(T_cam_obj=T, reference_index=-1, confidence=1.0, inlier_ratio=1.0)


def run_sensitivity(objects: Sequence, config: SensitivityConfig = SensitivityConfig(),
                    trial_config=None, seed: int = 0, distractor_pool: Sequence | None = None,
                    progress: Callable[[dict, object], None] | None = None,
                    done: dict | None = None) -> dict:
    """Run every bin of ``config`` for every task; see the module docstring.

    Args:
        objects: object records; trial ``i`` uses ``perm[i % len(objects)]`` of a seeded
            permutation (as :func:`graspkit.trials.run_trials`).
        trial_config: :class:`graspkit.trials.TrialConfig` (its ``task`` is overridden per task).
        seed: scenes depend only on ``(seed, trial)``.
        distractor_pool: records distractors are drawn from (default ``objects``).
        progress: called with (bin row, :class:`graspkit.trials.TrialRecord`) per trial.
        done: records of trials already run with these settings (a resumed run), by
            ``(task, sweep, rotation_deg, translation_mm, trial)``: those are not run again.

    Returns:
        ``{"config": ..., "rows": [...]}``, one row per (task, bin): ``task, sweep,
        rotation_deg, translation_mm, trials, success_rate, failure_reasons,
        mean_final_pos_err_cm, mean_final_rot_err_deg, mean_injected_rot_deg``.
    """
    from graspkit.kinematics import PandaKinematics
    from graspkit.pose_sources import GROUND_TRUTH, GroundTruthEstimator
    from graspkit.tasks import object_center
    from graspkit.trials import ObjectPlanner, TrialConfig

    if not objects:
        raise InputError("objects: the object list is empty")
    base = TrialConfig(snapshots=0) if trial_config is None else trial_config
    pool = list(distractor_pool) if distractor_pool is not None else list(objects)
    planner = ObjectPlanner(base, {GROUND_TRUTH: GroundTruthEstimator()}, PandaKinematics(), seed)
    planners = {task: planner.with_config(replace(base, task=task)) for task in config.tasks}
    bins = config.bins()
    records: dict[tuple[str, int], list] = {(t, b): [] for t in config.tasks for b in range(len(bins))}
    order = np.random.default_rng(seed).permutation(len(objects))
    t0 = time.perf_counter()
    from graspkit.trials import failure_counts, run_trial

    for i in range(config.trials_per_bin):
        record = objects[int(order[i % len(objects)])]
        rng = np.random.default_rng([seed, i, 2])  # the error's axis and direction
        axis, direction = random_unit(rng), random_unit(rng)
        center = object_center(record)
        for task in config.tasks:
            for b, (sweep, rot_deg, trans_mm) in enumerate(bins):
                key = (task, sweep, rot_deg, trans_mm, i)
                if done and key in done:
                    records[(task, b)].append(done[key])
                    continue
                estimator = InjectedErrorEstimator(np.deg2rad(rot_deg), trans_mm / 1000.0, axis,
                                                   direction, center)
                rec = run_trial(i, record, pool, GROUND_TRUTH, planners[task], seed,
                                estimator=estimator)
                records[(task, b)].append(rec)
                if progress is not None:
                    progress({"task": task, "sweep": sweep, "rotation_deg": rot_deg,
                              "translation_mm": trans_mm}, rec)
    rows = []
    for task in config.tasks:
        for b, (sweep, rot_deg, trans_mm) in enumerate(bins):
            recs = records[(task, b)]
            reasons = failure_counts(recs)
            pos = [r.final_pos_err_cm for r in recs if r.final_pos_err_cm is not None]
            rot = [r.final_rot_err_deg for r in recs if r.final_rot_err_deg is not None]
            inj = [r.rot_err_deg for r in recs if r.rot_err_deg is not None]
            rows.append({
                "task": task, "sweep": sweep, "rotation_deg": rot_deg, "translation_mm": trans_mm,
                "trials": len(recs),
                "success_rate": 100.0 * sum(r.success for r in recs) / max(len(recs), 1),
                "failure_reasons": dict(sorted(reasons.items())),
                "mean_final_pos_err_cm": float(np.mean(pos)) if pos else None,
                "mean_final_rot_err_deg": float(np.mean(rot)) if rot else None,
                "mean_injected_rot_deg": float(np.mean(inj)) if inj else None,
            })
    return {"config": {**asdict(config), "seed": seed, "wall_s": time.perf_counter() - t0},
            "rows": rows}


def plot_sensitivity(results: dict, path: str,
                     source_errors: dict[str, tuple[Sequence[float], Sequence[float]]]
                     | None = None) -> None:
    """Write the sensitivity figure as a PNG at ``path`` (matplotlib, Agg).

    Args:
        results: :func:`run_sensitivity`'s dict.
        source_errors: optional ``{pose source: (rotation errors deg, translation errors mm)}``
            of measured estimates (:func:`source_errors`), drawn on the same axes as the share
            of estimates within each error (a cumulative distribution, percent): where a
            source's curve lies left of a task's success curve, its errors are ones the task
            survives.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = results["rows"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True)
    for ax, sweep, key, label in ((axes[0], "rotation", "rotation_deg", "rotation error (deg)"),
                                  (axes[1], "translation", "translation_mm",
                                   "translation error (mm)")):
        for task in dict.fromkeys(r["task"] for r in rows):
            pts = [r for r in rows if r["task"] == task and (
                r["sweep"] == sweep or (r["rotation_deg"] == 0 and r["translation_mm"] == 0))]
            pts.sort(key=lambda r: r[key])
            n = pts[0]["trials"] if pts else 0
            ax.plot([r[key] for r in pts], [r["success_rate"] for r in pts], "o-",
                    label=f"{task} success, error injected ({n} trials a bin)")
        hi = max((r[key] for r in rows), default=1.0)
        for k, (name, errs) in enumerate(sorted((source_errors or {}).items())):
            e = np.sort(np.asarray(errs[0] if sweep == "rotation" else errs[1], np.float64))
            e = e[np.isfinite(e)]
            if not len(e):
                continue
            share = 100.0 * np.arange(1, len(e) + 1) / len(e)
            ax.step(np.concatenate([[0.0], np.minimum(e, hi), [hi]]),
                    np.concatenate([[0.0], share, [share[-1]]]), where="post", ls="--",
                    color=f"C{k + 3}",
                    label=f"{name} estimates: % with a smaller error (of {len(e)})")
        ax.set_xlabel(label)
        ax.set_ylim(-5, 105)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_ylabel("percent")
    fig.suptitle("Task success against pose error injected into the ground truth, "
                 "and the errors pose sources make")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def source_errors(trial_rows: Sequence[dict]) -> dict[str, tuple[list[float], list[float]]]:
    """``{pose source: (rotation errors deg, translation errors mm)}`` of the estimates of the
    non-ground-truth sources in ``graspkit trials``' ``trials.json`` rows (trials without an
    estimate left out)."""
    out: dict[str, tuple[list[float], list[float]]] = {}
    for name in dict.fromkeys(r["pose_source"] for r in trial_rows):
        if name == "gt":
            continue
        rot = [float(r["rot_err_deg"]) for r in trial_rows
               if r["pose_source"] == name and r.get("rot_err_deg") is not None]
        trans = [float(r["trans_err_mm"]) for r in trial_rows
                 if r["pose_source"] == name and r.get("trans_err_mm") is not None]
        if rot:
            out[name] = (rot, trans)
    return out


def source_median_errors(trial_rows: Sequence[dict]) -> dict[str, tuple[float, float]]:
    """``{pose source: (median rot err deg, median trans err mm)}`` of :func:`source_errors`."""
    return {name: (float(np.median(rot)), float(np.median(trans)) if trans else float("nan"))
            for name, (rot, trans) in source_errors(trial_rows).items()}
