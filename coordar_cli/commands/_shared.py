"""Argument types and set-up steps shared by several ``coordar`` commands."""

from __future__ import annotations

import argparse
import sys
from typing import Callable


def int_at_least(minimum: int) -> Callable[[str], int]:
    """argparse type: an integer >= ``minimum``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {value}")
        return value
    return parse


#: argparse type: an integer >= 1.
positive_int = int_at_least(1)


def on_off(text: str) -> bool:
    """An ``on|off`` flag value as a bool."""
    if text not in ("on", "off"):
        raise argparse.ArgumentTypeError("expected on or off")
    return text == "on"


def fraction(text: str) -> float:
    """A flag value in [0, 1]."""
    value = float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a value in [0, 1], got {value}")
    return value


def add_estimator_arguments(parser: argparse.ArgumentParser) -> None:
    """``--checkpoint``, ``--preset``, ``--steps``, ``--virtual-views``, ``--no-symmetry-flips``,
    ``--flip-axes`` and ``--early-stop-score``, as every command that runs the estimator takes
    them; :func:`estimator_overrides` turns them into
    ``PoseEstimator.from_pretrained`` arguments."""
    parser.add_argument("--checkpoint", default=None,
                        help="estimator checkpoint name (default: the shipped one), e.g. "
                             "runs/estimator/model")
    from coordar.estimator import PRESETS

    parser.add_argument("--preset", choices=tuple(PRESETS), default=None,
                        help="named estimator settings (default: default): fast (network, "
                             "robust fit, gated ICP), default, thorough (every stage always); "
                             "the options below override them")
    parser.add_argument("--steps", type=positive_int, default=None,
                        help="generation steps (default: the estimator's, 1)")
    parser.add_argument("--virtual-views", type=int_at_least(0), default=None,
                        help="turned virtual views when there is a single reference, two "
                             "rolled ones beside them (default: the estimator's, 4; 0 = none)")
    parser.add_argument("--no-symmetry-flips", dest="symmetry_flips", action="store_false",
                        default=None,
                        help="do not add the half-turned hypotheses (faster, less accurate)")
    from coordar.pose.flips import FLIP_AXES

    parser.add_argument("--flip-axes", choices=tuple(FLIP_AXES), default=None,
                        help="axes of the half turns (default: the estimator's, cube: 13 axes; "
                             "principal: the 3 principal axes, faster)")
    parser.add_argument("--early-stop-score", type=fraction, default=None,
                        help="staged search: stop at the first stage whose best hypothesis "
                             "scores this much (default: the preset's, 0.55; 0 = every stage, "
                             "as thorough)")


def estimator_overrides(args: argparse.Namespace) -> dict:
    """The ``PoseEstimator.from_pretrained`` arguments named on the command line: the preset and
    the ``EstimatorConfig`` overrides (none for defaults)."""
    names = {"preset": args.preset, "steps": args.steps, "virtual_views": args.virtual_views,
             "symmetry_flips": args.symmetry_flips,
             "flip_axes": args.flip_axes,
             "early_stop_score": args.early_stop_score}
    return {k: v for k, v in names.items() if v is not None}


def load_library(objects: str, millimetres: bool = False, scale: float | None = None):
    """The sim_scenes object library for ``--objects``, with skipped files reported on stderr;
    None (after printing the error) when it cannot be loaded or holds no object."""
    from coordar.errors import CoordARError
    from sim_scenes import library

    try:
        lib = library(objects, millimetres=millimetres, scale=scale)
    except CoordARError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return None
    for path, reason in lib.skipped.items():
        print(f"skipped {path}: {reason}", file=sys.stderr)
    if len(lib) == 0:
        print(f"error: no loadable objects in {objects}", file=sys.stderr)
        return None
    return lib
