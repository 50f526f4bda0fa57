"""The README's Python API example runs as written, with the shipped checkpoint, on views saved
as .npz files, and finds the pose."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import numpy as np
import pytest

README = Path(__file__).resolve().parents[2] / "README.md"


def readme_example() -> str:
    """The first ```python block after the "## Python API" heading."""
    text = README.read_text()
    section = text[text.index("## Python API"):]
    match = re.search(r"```python\n(.*?)```", section, flags=re.S)
    assert match, "README: no python block under '## Python API'"
    return match.group(1)


def test_the_readme_example_is_short():
    assert len(readme_example().strip().splitlines()) <= 12


@pytest.mark.slow
def test_the_readme_example_runs_and_finds_the_pose(tmp_path, monkeypatch):
    from coordar.geometry.transforms import rotation_angle, translation_distance
    from sim_scenes import build_scene, camera_intrinsics, library, orbit_pose
    from sim_scenes.station import capture_references

    lib = library("test")
    duck = next(r for r in lib.objects if r.name == "duck")
    for i, view in enumerate(capture_references(duck, k=2, seed=0, width=320, height=240)):
        view.save(str(tmp_path / f"ref{i}.npz"))
    scene = build_scene(duck, seed=1, distractors=lib.objects)
    try:
        K = camera_intrinsics(320, 240, fov_y_deg=45.0)
        query = scene.view(orbit_pose(scene.target_center(), 0.34, azimuth=1.0, elevation=0.7),
                           K, 320, 240)
    finally:
        scene.close()
    query.save(str(tmp_path / "query.npz"))

    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    with contextlib.redirect_stdout(io.StringIO()) as printed:
        exec(compile(readme_example(), str(README), "exec"), namespace)
    assert "[[" in printed.getvalue()
    T = namespace["result"].T_cam_obj  # two references, the default pipeline
    assert np.degrees(rotation_angle(T, query.T_cam_obj)) < 10.0
    assert translation_distance(T, query.T_cam_obj) < 0.01
    assert 0.0 <= namespace["result"].confidence <= 1.0
