"""CoordAR: 6D pose of novel objects from posed reference RGB-D views, by autoregressive
coordinate maps.

The door to the library::

    from coordar import PoseEstimator, EstimatorConfig, RGBDView, PoseEstimate, ReferenceSet

:class:`RGBDView` in, :class:`PoseEstimate` out, via :class:`PoseEstimator` (configured by the
frozen :class:`EstimatorConfig`). ``import coordar`` is cheap: the estimator (and SciPy, which it
needs) loads on first use of ``PoseEstimator`` or ``EstimatorConfig``. Neither it nor anything
here loads a simulator (PyBullet, ``sim_scenes``) or the robot package (``graspkit``).

Where things are (the pipeline in order; docs/architecture.md tells it in full)::

    types, errors, validation   RGBDView, PoseEstimate, Hypothesis, LookAgainPolicy; the errors;
                   input checks
    estimator      PoseEstimator, EstimatorConfig: the pipeline, step by step
    references     ReferenceSet: the references' own work made once, for many estimates
    views/         zoom-in crops (crops), virtual reference views (virtual)
    nn/            the network: ROC tokenizer (tokenizer), encoders, fusion, masked-AR decoder
                   and its sampler (mar), the assembled model (model)
    pose/          the pose solver: Umeyama, RANSAC, ICP, the ROC solver, symmetry flips
    selection/     the selector among hypotheses (select, SELECTORS)
    geometry/      transforms, cameras, crops, ROC frames, surface sampling
    checkpoint     reading and writing checkpoints
    metrics/       ADD, ADD-S, AUC, BOP19 VSD / MSSD / MSPD / AR
    baselines/     the Open3D registration peer
    bench/         the benchmark (cases, runner, ceilings and oracle, reports, tracking)
    bop/, data/, train/   the BOP format; the pair datasets; training
    viz            pictures of views, ROC maps and poses

The command-line tools (``coordar ...``, ``graspkit ...``) wire this package to the simulator
and the robot; they live apart, in the ``coordar_cli`` package.
"""

from coordar.errors import CoordARError, InputError
from coordar.types import Hypothesis, LookAgainPolicy, PoseEstimate, RGBDView

__all__ = ["CoordARError", "EstimatorConfig", "Hypothesis", "InputError", "LookAgainPolicy",
           "PoseEstimate", "PoseEstimator", "RGBDView", "ReferenceSet"]
__version__ = "0.1.0"

_LAZY = {"PoseEstimator": "coordar.estimator", "EstimatorConfig": "coordar.estimator",
         "ReferenceSet": "coordar.references"}


def __getattr__(name: str):
    # Module-level __getattr__ (PEP 562): the estimator is imported on first use, not with the
    # package, so that importing the data types stays light.
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'coordar' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
