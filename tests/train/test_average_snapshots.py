"""scripts/average_snapshots.py: a run's snapshots in a step range become their mean."""

import importlib.util
import sys
from pathlib import Path

import torch

from coordar.checkpoint import load_checkpoint_config, load_checkpoint_tensors, save_checkpoint

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("average_snapshots",
                                              ROOT / "scripts/average_snapshots.py")
avg = importlib.util.module_from_spec(spec)
spec.loader.exec_module(avg)


def test_the_snapshots_from_a_step_on_are_averaged(tmp_path, monkeypatch, capsys):
    for step, value in ((100, 1.0), (200, 2.0), (300, 6.0)):
        save_checkpoint(tmp_path / "run" / "snapshots" / f"step{step:06d}",
                        {"w": torch.full((2, 3), value, dtype=torch.float16)}, "coordar",
                        {"model": {}}, {"step": step}, half=True)
    monkeypatch.setattr(sys, "argv", ["average_snapshots.py", str(tmp_path / "run"),
                                      "--from-step", "200", "--out", str(tmp_path / "mean")])
    assert avg.main() == 0
    w = load_checkpoint_tensors(tmp_path / "mean")["w"]
    assert w.dtype == torch.float16 and torch.equal(w, torch.full((2, 3), 4.0,
                                                                   dtype=torch.float16))
    meta = load_checkpoint_config(tmp_path / "mean")["meta"]
    assert meta["averaged"] == ["step000200", "step000300"] and meta["step"] == 300
    monkeypatch.setattr(sys, "argv", ["average_snapshots.py", str(tmp_path / "run"),
                                      "--from-step", "400", "--out", str(tmp_path / "none")])
    assert avg.main() == 2
    assert "no snapshot" in capsys.readouterr().err


def test_with_model_the_last_model_joins_the_mean(tmp_path, monkeypatch):
    for name, step, value in (("snapshots/step000100", 100, 1.0), ("snapshots/step000200", 200, 2.0),
                              ("model", 250, 9.0)):
        save_checkpoint(tmp_path / "run" / name,
                        {"w": torch.full((2,), value, dtype=torch.float16)}, "coordar",
                        {"model": {}}, {"step": step}, half=True)
    monkeypatch.setattr(sys, "argv", ["average_snapshots.py", str(tmp_path / "run"),
                                      "--from-step", "200", "--with-model",
                                      "--out", str(tmp_path / "mean")])
    assert avg.main() == 0
    assert torch.equal(load_checkpoint_tensors(tmp_path / "mean")["w"],
                       torch.full((2,), 5.5, dtype=torch.float16))
    meta = load_checkpoint_config(tmp_path / "mean")["meta"]
    assert meta["averaged"] == ["step000200", "model"] and meta["step"] == 250
