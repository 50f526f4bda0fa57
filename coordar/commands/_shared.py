"""Argument types and set-up steps shared by several ``coordar`` commands."""

from __future__ import annotations

import argparse
import sys


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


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
