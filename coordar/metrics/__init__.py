"""Pose-error metrics following the published definitions (LINEMOD, YCB-Video, BOP19).

Convention: the metric functions take ``(R_est, t_est, R_gt, t_gt, ...)`` like the BOP toolkit,
``R`` 3x3 and ``t`` (3,) in metres, mapping object-frame points into the camera frame (the blocks
of ``T_cam_obj``). :func:`evaluate_pose` wraps them for 4x4 ``T_cam_obj`` transforms, and
:func:`summarize` turns many samples into recalls in percent.

Modules:
    pose_error  ADD, ADD-S, ADD(-S), MSSD, MSPD.
    vsd         VSD (BOP19), visibility masks, depth -> distance maps.
    render      z-depth rendering of a mesh by Open3D raycasting (reusable elsewhere).
    recall      recall at 0.1 d, AUC (0..10 cm), BOP average recall, summary in percent.
    thresholds  the threshold grids of each protocol.
    evaluate    PoseErrors, evaluate_pose (4x4 poses), summarize.
    confidence  AUROC of a confidence score for correctness, accuracy by confidence bin.
"""

from coordar.metrics.confidence import CONFIDENCE_BIN_EDGES, accuracy_by_confidence, auroc
from coordar.metrics.evaluate import PoseErrors, evaluate_pose, summarize
from coordar.metrics.pose_error import add, add_or_adds, adds, mspd, mssd
from coordar.metrics.recall import auc, average_recall, recall_at_diameter, summarize_errors
from coordar.metrics.render import MeshDepthRenderer, mesh_arrays, render_depth
from coordar.metrics.thresholds import (
    ADD_RECALL_FRACTION, AUC_MAX_THRESHOLD_M, BOP19_MSPD_PX_AT_640, BOP19_MSSD_FRACTIONS,
    BOP19_VSD_DELTA_M, BOP19_VSD_TAUS, BOP19_VSD_THETAS, mspd_thresholds_px,
)
from coordar.metrics.vsd import depth_to_distance, visibility_mask, vsd

__all__ = [
    "PoseErrors", "evaluate_pose", "summarize",
    "add", "adds", "add_or_adds", "mssd", "mspd", "vsd",
    "auc", "average_recall", "recall_at_diameter", "summarize_errors",
    "auroc", "accuracy_by_confidence", "CONFIDENCE_BIN_EDGES",
    "MeshDepthRenderer", "mesh_arrays", "render_depth", "depth_to_distance", "visibility_mask",
    "ADD_RECALL_FRACTION", "AUC_MAX_THRESHOLD_M", "BOP19_MSPD_PX_AT_640", "BOP19_MSSD_FRACTIONS",
    "BOP19_VSD_DELTA_M", "BOP19_VSD_TAUS", "BOP19_VSD_THETAS", "mspd_thresholds_px",
]
