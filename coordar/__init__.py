"""CoordAR: 6D pose of novel objects from posed reference RGB-D views, by autoregressive
coordinate maps.

The door to the library::

    from coordar import PoseEstimator, EstimatorConfig, RGBDView, PoseEstimate

:class:`RGBDView` in, :class:`PoseEstimate` out, via :class:`PoseEstimator` (configured by the
frozen :class:`EstimatorConfig`). ``import coordar`` is cheap: the estimator (and SciPy, which it
needs) loads on first use of ``PoseEstimator`` or ``EstimatorConfig``. Neither it nor anything
here loads a simulator (PyBullet, ``sim_scenes``) or the robot package (``graspkit``).
"""

from coordar.errors import CoordARError, InputError
from coordar.types import Hypothesis, PoseEstimate, RGBDView

__all__ = ["CoordARError", "EstimatorConfig", "Hypothesis", "InputError", "PoseEstimate",
           "PoseEstimator", "RGBDView"]
__version__ = "0.1.0"

_LAZY = {"PoseEstimator": "coordar.estimator", "EstimatorConfig": "coordar.estimator"}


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
