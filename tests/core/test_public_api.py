"""The package's one door, and the estimator's independence from the simulator."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import coordar


def test_the_door_gives_the_estimator_and_its_types():
    from coordar import EstimatorConfig, PoseEstimate, PoseEstimator, RGBDView
    from coordar.estimator import EstimatorConfig as Config, PoseEstimator as Estimator
    from coordar.types import PoseEstimate as Estimate, RGBDView as View

    assert (PoseEstimator, EstimatorConfig, RGBDView, PoseEstimate) == (
        Estimator, Config, View, Estimate)
    assert set(coordar.__all__) >= {"PoseEstimator", "EstimatorConfig", "RGBDView",
                                    "PoseEstimate"}
    assert {"PoseEstimator", "EstimatorConfig"} <= set(dir(coordar))


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no_such_thing"):
        coordar.no_such_thing  # noqa: B018


def _modules_after(statement: str) -> list[str]:
    """Top-level module names loaded in a fresh interpreter after ``statement``."""
    code = f"import sys, json\n{statement}\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True, timeout=120).stdout
    return json.loads(out.strip().splitlines()[-1])


# The simulator, the robot and the classical baseline: none is needed to estimate a pose.
_NOT_FOR_THE_ESTIMATOR = ("pybullet", "pybullet_data", "sim_scenes", "graspkit", "pinocchio",
                          "open3d")


@pytest.mark.parametrize("statement", [
    "import coordar.estimator",
    "from coordar import PoseEstimator, EstimatorConfig, RGBDView, PoseEstimate",
])
def test_the_estimator_loads_no_simulator(statement):
    modules = _modules_after(statement)
    unwanted = {name.split(".")[0] for name in modules} & set(_NOT_FOR_THE_ESTIMATOR)
    assert not unwanted, sorted(unwanted)
    assert "coordar.estimator" in modules


def test_importing_the_package_alone_leaves_the_estimator_unloaded():
    loaded = _modules_after("import coordar")
    assert "coordar.estimator" not in loaded and "coordar.types" in loaded


def test_the_libraries_never_import_the_command_line_layer():
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    offenders = []
    for package in ("coordar", "sim_scenes", "graspkit"):
        for path in sorted((root / package).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                         [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
                offenders += [f"{path.relative_to(root)}: {n}" for n in names
                              if n.split(".")[0] == "coordar_cli"]
    assert not offenders, offenders
    # and the estimator's package imports neither the simulator nor the robot anywhere
    coordar_imports = set()
    for path in (root / "coordar").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                coordar_imports |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                coordar_imports.add(node.module.split(".")[0])
    assert not coordar_imports & {"sim_scenes", "graspkit", "pybullet", "pinocchio"}
