"""CoordAR: one-reference 6D pose estimation of novel objects by autoregressive coordinate maps.

Public API: :class:`RGBDView` in, :class:`PoseEstimate` out, via :class:`PoseEstimator`.
"""

from coordar.errors import CoordARError, InputError
from coordar.types import Hypothesis, PoseEstimate, RGBDView

__all__ = ["CoordARError", "InputError", "Hypothesis", "PoseEstimate", "RGBDView"]
__version__ = "0.1.0"
