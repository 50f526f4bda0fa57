"""The benchmark and maintenance scripts, which no other test imports, are valid code for the
interpreter and shell the project runs on (a syntax error there shows only when someone runs
them)."""

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PYTHON = sorted((ROOT / "benchmarks").glob("*.py")) + sorted((ROOT / "scripts").glob("*.py"))
SHELL = sorted((ROOT / "scripts").glob("*.sh"))


def test_there_are_scripts_to_check():
    names = {p.name for p in PYTHON + SHELL}
    assert {"bench_latency.py", "bench_ablation.py", "results_tables.py", "train_all.sh"} <= names


@pytest.mark.parametrize("path", PYTHON, ids=lambda p: p.name)
def test_a_python_script_compiles(path):
    compile(path.read_text(), str(path), "exec")  # raises SyntaxError


@pytest.mark.skipif(shutil.which("bash") is None, reason="no bash")
@pytest.mark.parametrize("path", SHELL, ids=lambda p: p.name)
def test_a_shell_script_parses(path):
    result = subprocess.run(["bash", "-n", str(path)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
