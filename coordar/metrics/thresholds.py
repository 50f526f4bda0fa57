"""Threshold grids of the evaluation protocols, in one place.

- ADD / ADD-S recall (LINEMOD convention, Hinterstoisser et al. 2012): an estimate is correct
  when its error is below 0.1 x the object diameter.
- AUC of ADD / ADD-S (YCB-Video convention, PoseCNN, Xiang et al. 2018): area under the
  accuracy-vs-threshold curve for thresholds 0 to 10 cm, normalised to [0, 1].
- BOP19 (Hodan et al., BOP challenge 2019): VSD with delta = 15 mm, tau = 0.05..0.5 x diameter
  (step 0.05) and correctness thresholds theta = 0.05..0.5 (step 0.05); MSSD thresholds
  0.05..0.5 x diameter (step 0.05); MSPD thresholds 5..50 px (step 5) times ``width / 640``.

"Below a threshold" is strict (``error < threshold``) throughout, as in the BOP toolkit.
"""

from __future__ import annotations

import numpy as np

from coordar.metrics._checks import check_image_size

#: ADD / ADD-S: correct when the error is below this fraction of the object diameter.
ADD_RECALL_FRACTION = 0.1
#: AUC of ADD / ADD-S: thresholds run from 0 to this many metres (10 cm).
AUC_MAX_THRESHOLD_M = 0.1

# The published grid is 0.05 to 0.50 in steps of 0.05. The BOP toolkit builds it as
# ``np.arange(0.05, 0.51, 0.05)``, whose doubles are the decimal literals except at 0.15 and 0.35
# (one ulp above). Written out here, so that an error lying exactly on a grid point is scored as
# the reference evaluation scores it (``np.arange(1, 11) * 0.05`` puts 0.3 one ulp above 0.3
# and counts an error of exactly 0.3 as correct, which the reference does not).
_BOP19_STEPS = np.array([0.05, 0.1, 0.15000000000000002, 0.2, 0.25, 0.3, 0.35000000000000003,
                         0.4, 0.45, 0.5])

#: VSD misalignment tolerance tau, as fractions of the object diameter.
BOP19_VSD_TAUS = _BOP19_STEPS.copy()
#: VSD correctness thresholds theta on the VSD error (which lies in [0, 1]).
BOP19_VSD_THETAS = _BOP19_STEPS.copy()
#: VSD visibility tolerance delta in metres (15 mm).
BOP19_VSD_DELTA_M = 0.015
#: MSSD correctness thresholds, as fractions of the object diameter.
BOP19_MSSD_FRACTIONS = _BOP19_STEPS.copy()
#: MSPD correctness thresholds in pixels for a 640-pixel-wide image.
BOP19_MSPD_PX_AT_640 = np.arange(5, 51, 5).astype(np.float64)  # 5, 10, ..., 50: exact
#: The image width the MSPD thresholds are quoted for.
BOP19_MSPD_REFERENCE_WIDTH_PX = 640


def mspd_thresholds_px(image_width: int) -> np.ndarray:
    """BOP19 MSPD thresholds (10,) in pixels for an image ``image_width`` pixels wide.

    ``[5, 10, ..., 50] * image_width / 640``, BOP's normalisation by image width.
    """
    width, _ = check_image_size(image_width, 1, ("image_width", "unused"))
    return BOP19_MSPD_PX_AT_640 * (width / BOP19_MSPD_REFERENCE_WIDTH_PX)
