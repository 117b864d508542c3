"""The speaker trained on the rendered houses' seed episodes (the session's ``models_root``)."""
import json

import torch

from schemas.layout import Dataset
from stages.clip.model import load_clip
from stages.speaker.model import load_speaker
from stages.speaker.train import SpeakerConfig, load_episodes, train_speaker
from stages.lib.text import Tokenizer, pad_batch
from tests.checks import assert_is_a_plot


def test_loss_falls_and_captions_beat_the_most_common_instruction(models_root):
    m = json.loads((models_root / "checkpoints" / "speaker_metrics.json").read_text())
    assert m["steps"] > 0 and m["last_loss"] < 0.6 * m["first_loss"]
    assert m["eval_paths"] >= 10
    sp, base = m["speaker"], m["most_common_instruction"]
    assert sp["bleu4"] > base["bleu4"] > 0, m
    assert sp["cider"] > base["cider"], m
    assert m["diversity"]["instructions"] == m["eval_paths"]
    assert_is_a_plot(models_root / "checkpoints" / "speaker_loss.png")


def test_frozen_speaker_scores_heldout_instructions_from_real_features(models_root):
    root = models_root
    speaker = load_speaker(root / "checkpoints" / "speaker.pt", "cpu")
    assert torch.load(root / "checkpoints" / "speaker.pt", weights_only=True)["step"] > 0
    clip = load_clip(root / "checkpoints" / "clip.pt", "cpu")
    held = load_episodes(root, Dataset(root).houses(["heldout"]), clip)
    n = len(held.trajectories)
    ids, lengths = pad_batch([speaker.tokenizer.encode(ts[0]) for ts in held.instructions])
    pano, view_ix, angles, steps = held.trajectories.batch(slice(None))
    pano = pano.clone().requires_grad_(True)
    nll = speaker.nll(pano, view_ix, angles, torch.tensor(ids), lengths, steps)
    assert nll.shape == (n,)
    nll.mean().backward()
    assert pano.grad.abs().sum() > 0
    # Its own instruction is likelier than another path's: it reads the trajectory.
    with torch.no_grad():
        other = speaker.nll(*held.trajectories.batch(torch.roll(torch.arange(n), 1))[:3], torch.tensor(ids), lengths,
                            steps.roll(1))
    assert nll.mean() < other.mean()
    for method in ("greedy", "sample", "beam"):
        out = speaker.generate(*held.trajectories.batch(slice(0, 4)), method=method, no_repeat_ngram=3,
                               generator=torch.Generator().manual_seed(0))
        assert len(out) == 4 and all(speaker.decode_texts(out))


def test_training_resumes_after_interruption_to_the_same_weights(models_root, tmp_path):
    clip = load_clip(models_root / "checkpoints" / "clip.pt", "cpu")
    data = load_episodes(models_root, Dataset(models_root).houses(["train"])[:1], clip)
    tok = Tokenizer.build([t for ts in data.instructions for t in ts])
    p = SpeakerConfig(steps=6, batch_size=8, hidden=16, word_dim=8, save_every=2, warmup=2)
    whole, losses = train_speaker(p, data, tok, seed=5)
    resume = tmp_path / "resume.pt"
    train_speaker(p, data, tok, seed=5, resume_path=resume, stop_after=3)
    again, rest = train_speaker(p, data, tok, seed=5, resume_path=resume)
    assert rest == losses
    for a, b in zip(whole.state_dict().values(), again.state_dict().values()):
        assert torch.equal(a, b)
