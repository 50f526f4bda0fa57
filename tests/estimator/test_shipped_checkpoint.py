"""The shipped checkpoint on fixed rendered cases: a checkpoint or pipeline change that breaks the
product fails here.

Two held-out objects (test split), each a cluttered 640x480 query with depth noise and one posed
reference from the registration station, rendered by ``coordar bench`` and stored by
``tests/estimator/regression_cases.py`` (the command is in each file's info):

- ``regression_37deg.npz``: random_urdfs/620, the query turned 37 degrees from the reference.
  With the checkpoint shipped when the cases were chosen, the network alone gets it wrong (0.11 d,
  28 degrees) and the default pipeline (virtual views, symmetry flips, gated ICP,
  ``fused+color``) right (0.006 d, 0.6 degrees).
- ``regression_3deg.npz``: random_urdfs/210, turned 3 degrees: easy. The network alone (one
  RANSAC fit, no ICP) 0.039 d, 4.4 degrees; the default pipeline 0.003 d, 0.5 degrees.

The tolerances are well inside the 0.1 d of ADD@0.1d and several times those errors, so a good
checkpoint passes them. An untrained network of the same shape fails the network test (0.39 d)
and the default pipeline at 37 degrees (0.51 d, turned the wrong way round); on the easy case the
default pipeline's search (virtual views, flips, ICP) finds the pose even from it, so that case
guards the pipeline, not the weights. Errors: ADD over the object's diameter (the objects are
not symmetric) and the rotation angle.
"""

from pathlib import Path

import numpy as np
import pytest

from coordar.estimator import PoseEstimator
from coordar.geometry.transforms import rotation_angle
from coordar.metrics import add
from tests.estimator.regression_cases import load_case

DATA = Path(__file__).resolve().parent / "data"

#: The default pipeline: a third of the ADD@0.1d threshold and 5 degrees (at most 0.006 d and
#: 0.6 degrees on these cases when they were chosen).
DEFAULT_ADD_TOL_D, DEFAULT_ROT_TOL_DEG = 0.03, 5.0
#: The network alone on the easy case: 0.07 d and 12 degrees (0.039 d, 4.4 degrees when chosen).
NETWORK_ADD_TOL_D, NETWORK_ROT_TOL_DEG = 0.07, 12.0
#: A right estimate must not be declined: graspkit declines below 0.1 (0.74 and 0.83 when
#: chosen).
MIN_CONFIDENCE = 0.3


@pytest.fixture(scope="module")
def estimator() -> PoseEstimator:
    return PoseEstimator.from_pretrained()


def pose_errors(T_cam_obj: np.ndarray, case) -> tuple[float, float]:
    """(ADD / diameter, rotation error in degrees) of an estimate on a case."""
    G = case.T_cam_obj_gt
    add_m = add(T_cam_obj[:3, :3], T_cam_obj[:3, 3], G[:3, :3], G[:3, 3], case.model_points)
    return add_m / case.info["diameter_m"], float(np.degrees(rotation_angle(T_cam_obj, G)))


def test_the_cases_are_what_the_tests_say():
    """The fixtures themselves: held-out, not symmetric, posed, at the stated rotations."""
    for name, rot_deg in (("regression_37deg.npz", 37.0), ("regression_3deg.npz", 3.0)):
        case = load_case(DATA / name)
        assert case.info["object"].startswith("random_urdfs/") and not case.info["symmetric"]
        assert case.info["rot_deg"] == pytest.approx(rot_deg, abs=1.0)
        assert case.query.T_cam_obj is None and case.reference.T_cam_obj is not None
        assert 0.05 < case.info["diameter_m"] < 0.15 and len(case.model_points) == 1000


@pytest.mark.slow
@pytest.mark.parametrize("name", ["regression_37deg.npz", "regression_3deg.npz"])
def test_the_default_pipeline_finds_the_pose(estimator, name):
    case = load_case(DATA / name)
    result = estimator.estimate(case.query, [case.reference])
    add_d, rot_deg = pose_errors(result.T_cam_obj, case)
    assert add_d < DEFAULT_ADD_TOL_D and rot_deg < DEFAULT_ROT_TOL_DEG, (add_d, rot_deg)
    assert result.confidence > MIN_CONFIDENCE


@pytest.mark.slow
def test_the_network_alone_finds_an_easy_pose(estimator):
    case = load_case(DATA / "regression_3deg.npz")
    network = estimator.with_config(virtual_views=0, symmetry_flips=False, refine_icp=False)
    result = network.estimate(case.query, [case.reference])
    assert len(result.hypotheses) == 1  # one network pass, one fit: nothing else helped
    add_d, rot_deg = pose_errors(result.T_cam_obj, case)
    assert add_d < NETWORK_ADD_TOL_D and rot_deg < NETWORK_ROT_TOL_DEG, (add_d, rot_deg)
