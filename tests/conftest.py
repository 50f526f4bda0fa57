"""Fixtures shared across test folders."""

from __future__ import annotations

import pytest
import torch

from coordar.nn.model import CoordARConfig, CoordARNet


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory) -> str:
    """A tiny untrained CoordAR checkpoint (seeded): commands and examples run on it; accuracy is
    never checked against it."""
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ckpt") / "tiny"
    CoordARNet(CoordARConfig.tiny()).save(path)
    return str(path)
