"""Speed of the CLIP-like encoder and the speaker with their default configs.

Captioning throughput is measured on random weights with a fixed instruction length, since a
random speaker never stops by itself: 32 tokens, R2R's mean (26-29 words plus punctuation).
A trained speaker stops at its own lengths, so its throughput follows its mean length.
"""
from __future__ import annotations

import time

import torch

from schemas.views import N_VIEWS
from stages.caption.stage import CaptionConfig
from stages.speaker.decoding import Decoding
from stages.clip.model import ClipLike
from stages.clip.train import ClipConfig, model_config
from stages.speaker.model import Speaker, SpeakerModelConfig
from stages.speaker.train import SpeakerConfig
from stages.lib.text import Tokenizer

VOCAB = 1000
TOKENS = 32
STEPS = 7  # R2R paths have 5-7 viewpoints


def _tokenizer(n: int = VOCAB) -> Tokenizer:
    return Tokenizer.build([f"w{i}" for i in range(n - 4)])


def _timed(fn, repeat: int) -> float:
    fn()  # warm-up: first calls allocate and pick kernels
    start = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - start) / repeat


def _speaker(device) -> Speaker:
    p = SpeakerConfig()
    cfg = SpeakerModelConfig(feat_dim=ClipConfig().embed_dim, vocab_size=VOCAB, word_dim=p.word_dim,
                             hidden=p.hidden, dropout=p.dropout, max_len=p.max_len)
    torch.manual_seed(0)
    return Speaker(cfg, _tokenizer()).to(device)


def _trajectories(model: Speaker, batch: int, device):
    """Random inputs of the caption stage's shape: 36 view features per step, a view walked along."""
    g = torch.Generator().manual_seed(0)
    pano = torch.randn(batch, STEPS, N_VIEWS, model.cfg.feat_dim, generator=g).to(device)
    view_ix = torch.randint(0, N_VIEWS, (batch, STEPS), generator=g).to(device)
    angles = torch.randn(batch, STEPS, 4, generator=g).to(device)
    return pano, view_ix, angles


def bench_caption(device, name: str, decoding: Decoding, target: float | None) -> dict:
    model = _speaker(device).eval()
    cfg = CaptionConfig()
    inputs = _trajectories(model, cfg.batch_size, device)
    gen = torch.Generator(device=device).manual_seed(0)

    def decode():
        with torch.inference_mode():
            model.generate(*inputs, max_len=TOKENS + 1, generator=gen, **decoding.kwargs())

    sec = _timed(decode, 3)
    how = decoding.method if decoding.method != "sample" else f"sample, temperature {decoding.temperature}, top-p {decoding.top_p}"
    return {"name": f"caption decoding, {name}", "value": cfg.batch_size / sec, "unit": "instructions/s", "target": target,
            "note": f"default speaker, {how}, no repeated {decoding.no_repeat_ngram}-grams, "
                    f"batch {cfg.batch_size}, {TOKENS} tokens, {STEPS} steps of 36 views, vocab {VOCAB}"}


def bench_speaker_training(device) -> dict:
    model = _speaker(device).train()
    p = SpeakerConfig()
    opt = torch.optim.AdamW(model.parameters(), lr=p.lr)
    inputs = _trajectories(model, p.batch_size, device)
    tokens = torch.randint(4, VOCAB, (p.batch_size, TOKENS + 2), device=device)

    def step():
        loss = model.nll(*inputs, tokens, [TOKENS + 2] * p.batch_size).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()

    sec = _timed(step, 5)
    return {"name": "speaker training", "value": 1 / sec, "unit": "steps/s", "target": None,
            "note": f"batch {p.batch_size}, {TOKENS + 2} tokens"}


def _clip(device) -> ClipLike:
    torch.manual_seed(0)
    return ClipLike(model_config(ClipConfig(), VOCAB), _tokenizer()).to(device)


def bench_clip_training(device) -> dict:
    p = ClipConfig()
    model = _clip(device).train()
    opt = torch.optim.AdamW(model.parameters(), lr=p.lr)
    images = torch.rand(p.batch_size, 3, p.image_h, p.image_w, device=device)
    tokens = torch.randint(4, VOCAB, (p.batch_size, 12), device=device)

    def step():
        loss = model.loss(images, tokens)
        opt.zero_grad()
        loss.backward()
        opt.step()

    sec = _timed(step, 5)
    return {"name": "clip training", "value": 1 / sec, "unit": "steps/s", "target": None,
            "note": f"batch {p.batch_size}, {p.image_w}x{p.image_h} views"}


def bench_clip_encoding(device) -> dict:
    p = ClipConfig()
    model = _clip(device).eval()
    images = torch.rand(256, 3, p.image_h, p.image_w, device=device)

    def encode():
        with torch.inference_mode():
            model.encode_image(images)

    sec = _timed(encode, 5)
    return {"name": "clip image encoding", "value": 256 / sec, "unit": "views/s", "target": None,
            "note": "frozen, batch 256 (captioning encodes about one view per path step)"}


def run() -> list[dict]:
    device = "cuda" if torch.cuda.is_available() else "cpu"
    cfg = CaptionConfig()
    return [bench_caption(device, "greedy", Decoding(), 1000), bench_caption(device, "caption.first", cfg.first, None),
            bench_caption(device, "caption.more", cfg.more, None), bench_speaker_training(device),
            bench_clip_training(device), bench_clip_encoding(device)]


if __name__ == "__main__":
    for row in run():
        print(row)
