"""The trainers' shared parts: checkpoint bytes, the learning-rate schedule."""
import pytest
import torch

from stages.lib.training import lr_at, save_checkpoint


def test_checkpoint_bytes_do_not_depend_on_the_file_name(tmp_path):
    """torch.save records the name of the file it writes in its archive; a checkpoint written
    under a temporary (per-process) name would differ from run to run and between executors."""
    obj = {"step": 3, "model": {"w": torch.arange(6.0).reshape(2, 3)}, "config": {"a": [1, 2]}}
    save_checkpoint(obj, tmp_path / "a" / "clip.pt")
    save_checkpoint(obj, tmp_path / "b" / "resume-of-another-name.pt")
    assert (tmp_path / "a" / "clip.pt").read_bytes() == (tmp_path / "b" / "resume-of-another-name.pt").read_bytes()
    back = torch.load(tmp_path / "a" / "clip.pt", weights_only=True)
    assert back["step"] == 3 and torch.equal(back["model"]["w"], obj["model"]["w"])
    assert not list(tmp_path.rglob("*.envdream-tmp"))


def test_learning_rate_warms_up_then_decays_to_a_tenth():
    assert lr_at(0, 100, 1.0, 10) == pytest.approx(0.1)
    assert lr_at(9, 100, 1.0, 10) == pytest.approx(1.0)
    assert lr_at(10, 100, 1.0, 10) == pytest.approx(1.0)
    assert lr_at(100, 100, 1.0, 10) == pytest.approx(0.1)
    assert lr_at(55, 100, 1.0, 10) == pytest.approx(0.55)
