"""Project-specific exceptions.

Every public function validates its inputs and raises a subclass of ``ValueError`` naming the
argument and what was wrong, so callers can ``except ValueError`` or catch the precise kind.
"""

from __future__ import annotations


class CoordARError(ValueError):
    """Base class of every error this project raises on bad input or failed estimation."""


class InputError(CoordARError):
    """An argument has the wrong shape, dtype, units or values."""


class DegenerateGeometryError(CoordARError):
    """Too few or degenerate (e.g. collinear) correspondences to determine a rigid transform."""


class EstimationError(CoordARError):
    """No usable pose hypothesis could be produced from the given views."""


class CheckpointError(CoordARError):
    """A checkpoint file is missing, truncated or does not match the expected configuration."""
