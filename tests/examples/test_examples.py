"""Every script in examples/ runs as it is, in its reduced mode, with a tiny untrained
checkpoint, and writes what it says it writes (accuracy is not checked here)."""

from __future__ import annotations

import os
import runpy
import subprocess
import sys
from pathlib import Path

import pytest


EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

#: example -> (extra arguments, files expected under --out)
CASES = {
    "01_single_reference.py": ([], ["ref.npz", "query.npz", "T_cam_obj.txt"]),
    "02_multi_reference.py": ([], ["hypotheses.json"]),
    "03_your_own_data.py": ([], ["my_capture/intrinsics.json", "my_capture/ref_depth.png",
                                 "ref.npz", "query.npz", "pose.json"]),
    "04_pick_and_place.py": ([], ["after.png"]),
    "05_tracking.py": ([], ["errors.png"]),
}


def test_every_example_is_covered():
    assert sorted(p.name for p in EXAMPLES.glob("[0-9][0-9]_*.py")) == sorted(CASES)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CASES))
def test_example_runs_in_quick_mode(name, tiny_checkpoint, tmp_path, capsys):
    extra, outputs = CASES[name]
    argv = ["--quick", "--checkpoint", tiny_checkpoint, "--out", str(tmp_path)] + extra
    module = runpy.run_path(str(EXAMPLES / name))  # not as __main__: call main() directly
    assert module["main"](argv) == 0
    printed = capsys.readouterr().out
    assert printed.strip(), f"{name} printed nothing"
    for rel in outputs:
        assert (tmp_path / rel).is_file(), f"{name} did not write {rel}"
    if name == "02_multi_reference.py":
        assert "chosen reference by selector" in printed


@pytest.mark.slow
def test_an_example_runs_as_a_script(tiny_checkpoint, tmp_path):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / "01_single_reference.py"), "--quick", "--checkpoint",
         tiny_checkpoint, "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "T_cam_obj" in proc.stdout and (tmp_path / "T_cam_obj.txt").is_file()
