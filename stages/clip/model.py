"""A small CLIP-like image/text encoder (Radford et al. 2021), and a loader for real CLIP weights.

Both kinds answer the same three things, which is all the rest of the pipeline uses:
``encode_image`` (differentiable w.r.t. the images), ``encode_text`` and ``image_size``.
Features are L2-normalised so that cosine similarity is a dot product.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
import torch.nn as nn
import torch.nn.functional as F

from stages.lib.text import PAD_ID, Tokenizer, pad_batch

# Channel statistics of natural images (the usual ImageNet values); views are rendered RGB.
_MEAN = (0.485, 0.456, 0.406)
_STD = (0.229, 0.224, 0.225)


@dataclass
class ClipModelConfig:
    image_h: int = 48
    """Height of the perspective views the image encoder takes (4:3 with image_w)."""
    image_w: int = 64
    widths: tuple[int, ...] = (16, 32, 64, 128)
    """Channels of the conv stages; each halves the resolution."""
    embed_dim: int = 128
    """Size of the joint image/text embedding."""
    vocab_size: int = 1000
    text_width: int = 128
    text_layers: int = 2
    text_heads: int = 4
    max_text_len: int = 48
    dropout: float = 0.0
    init_temperature: float = 0.07


class ConvBlock(nn.Module):
    """Two 3x3 convolutions, the first with stride 2, GroupNorm and GELU."""

    def __init__(self, cin: int, cout: int):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride=2, padding=1, bias=False)
        self.norm1 = nn.GroupNorm(8, cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, padding=1, bias=False)
        self.norm2 = nn.GroupNorm(8, cout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = F.gelu(self.norm1(self.conv1(x)))
        return F.gelu(x + self.norm2(self.conv2(x)))


class ImageEncoder(nn.Module):
    def __init__(self, cfg: ClipModelConfig):
        super().__init__()
        chans = (3, *cfg.widths)
        self.blocks = nn.Sequential(*(ConvBlock(a, b) for a, b in zip(chans[:-1], chans[1:])))
        self.proj = nn.Linear(cfg.widths[-1], cfg.embed_dim)
        self.register_buffer("mean", torch.tensor(_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        x = self.blocks((images - self.mean) / self.std)
        return self.proj(x.mean(dim=(2, 3)))


class TextEncoder(nn.Module):
    """A pre-norm transformer over word embeddings, mean-pooled over the non-pad tokens."""

    def __init__(self, cfg: ClipModelConfig):
        super().__init__()
        self.tok = nn.Embedding(cfg.vocab_size, cfg.text_width, padding_idx=PAD_ID)
        self.pos = nn.Embedding(cfg.max_text_len, cfg.text_width)
        layer = nn.TransformerEncoderLayer(
            cfg.text_width, cfg.text_heads, 4 * cfg.text_width, cfg.dropout,
            activation="gelu", batch_first=True, norm_first=True,
        )
        self.layers = nn.TransformerEncoder(layer, cfg.text_layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(cfg.text_width)
        self.proj = nn.Linear(cfg.text_width, cfg.embed_dim)

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        pad = tokens == PAD_ID
        pos = torch.arange(tokens.shape[1], device=tokens.device)
        x = self.layers(self.tok(tokens) + self.pos(pos), src_key_padding_mask=pad)
        keep = (~pad).unsqueeze(-1).to(x.dtype)
        x = (self.norm(x) * keep).sum(1) / keep.sum(1).clamp(min=1)
        return self.proj(x)


class ClipLike(nn.Module):
    """The project's own CLIP: a conv image tower and a transformer text tower."""

    def __init__(self, cfg: ClipModelConfig, tokenizer: Tokenizer):
        super().__init__()
        if len(tokenizer) != cfg.vocab_size:
            raise ValueError(f"tokenizer has {len(tokenizer)} words, config says {cfg.vocab_size}")
        self.cfg = cfg
        self.tokenizer = tokenizer
        self.image = ImageEncoder(cfg)
        self.text = TextEncoder(cfg)
        self.logit_scale = nn.Parameter(torch.tensor(math.log(1 / cfg.init_temperature)))

    @property
    def image_size(self) -> tuple[int, int]:
        return (self.cfg.image_h, self.cfg.image_w)

    @property
    def device(self) -> torch.device:
        return self.logit_scale.device

    def tokenize(self, texts: list[str]) -> torch.Tensor:
        ids, _ = pad_batch([self.tokenizer.encode(t, self.cfg.max_text_len) for t in texts])
        return torch.tensor(ids, dtype=torch.long, device=self.device)

    def encode_image(self, images: torch.Tensor) -> torch.Tensor:
        """[B,3,h,w] RGB in [0,1] -> [B,D] unit vectors; other sizes are resized first."""
        if tuple(images.shape[-2:]) != self.image_size:
            images = F.interpolate(images, size=self.image_size, mode="bilinear", align_corners=False, antialias=False)
        return F.normalize(self.image(images), dim=-1)

    def encode_tokens(self, tokens: torch.Tensor) -> torch.Tensor:
        return F.normalize(self.text(tokens), dim=-1)

    def encode_text(self, texts: list[str]) -> torch.Tensor:
        return self.encode_tokens(self.tokenize(texts))

    def loss(self, images: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
        """Symmetric InfoNCE over the batch: pair i is the positive of row and column i.

        Two pairs with the same text (two views of an empty corridor both read "a hallway")
        need no special case: their text embeddings are equal, and the two hard targets add up
        to the same loss as a shared soft target would.
        """
        img = self.encode_image(images)
        txt = self.encode_tokens(tokens)
        # Clamped as in CLIP so that the temperature cannot collapse to zero.
        logits = self.logit_scale.clamp(max=math.log(100)).exp() * img @ txt.T
        target = torch.arange(len(img), device=img.device)
        return (F.cross_entropy(logits, target) + F.cross_entropy(logits.T, target)) / 2


class ExternalClip(nn.Module):
    """Real CLIP weights from a local directory, through ``transformers``' CLIPModel.

    The directory is what ``CLIPModel.save_pretrained`` and ``CLIPTokenizer.save_pretrained``
    write (the layout of the OpenAI checkpoints on model hubs). Views keep their 4:3 aspect in
    the pipeline; they are resized on the short side and centre-cropped to CLIP's square
    input, as CLIP's own preprocessing does.
    """

    def __init__(self, directory: Path):
        super().__init__()
        try:
            from transformers import CLIPModel, CLIPTokenizer
        except ImportError as exc:  # an optional dependency: only this path needs it
            raise ImportError("loading an external CLIP needs the 'transformers' package") from exc
        self.model = CLIPModel.from_pretrained(str(directory))
        self.hf_tokenizer = CLIPTokenizer.from_pretrained(str(directory))
        side = self.model.config.vision_config.image_size
        self.side = side
        self.max_text_len = self.model.config.text_config.max_position_embeddings
        proc = Path(directory) / "preprocessor_config.json"
        mean, std = (0.48145466, 0.4578275, 0.40821073), (0.26862954, 0.26130258, 0.27577711)
        if proc.exists():
            import json

            p = json.loads(proc.read_text())
            mean, std = tuple(p.get("image_mean", mean)), tuple(p.get("image_std", std))
        self.register_buffer("mean", torch.tensor(mean).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(std).view(1, 3, 1, 1), persistent=False)

    @property
    def image_size(self) -> tuple[int, int]:
        return (self.side * 3 // 4, self.side)

    @property
    def device(self) -> torch.device:
        return self.mean.device

    def encode_image(self, images: torch.Tensor) -> torch.Tensor:
        h, w = images.shape[-2:]
        scale = self.side / min(h, w)
        nh, nw = max(self.side, round(h * scale)), max(self.side, round(w * scale))
        x = F.interpolate(images, size=(nh, nw), mode="bicubic", align_corners=False).clamp(0, 1)
        top, left = (nh - self.side) // 2, (nw - self.side) // 2
        x = x[..., top : top + self.side, left : left + self.side]
        return F.normalize(self._features(self.model.get_image_features(pixel_values=(x - self.mean) / self.std)), dim=-1)

    def encode_text(self, texts: list[str]) -> torch.Tensor:
        batch = self.hf_tokenizer(texts, padding=True, truncation=True, max_length=self.max_text_len, return_tensors="pt")
        batch = {k: v.to(self.device) for k, v in batch.items()}
        return F.normalize(self._features(self.model.get_text_features(**batch)), dim=-1)

    @staticmethod
    def _features(out) -> torch.Tensor:
        # Newer transformers return a model-output object with the projected embeddings.
        if isinstance(out, torch.Tensor):
            return out
        return out.pooler_output


def _freeze(model: nn.Module, device) -> nn.Module:
    model.to(device).eval()
    for p in model.parameters():
        p.requires_grad_(False)
    return model


def checkpoint_dict(model: ClipLike, step: int) -> dict:
    """What ``clip.pt`` holds: plain types only, so it loads with ``weights_only=True``."""
    return {"kind": "clip-like", "config": asdict(model.cfg), "model": model.state_dict(),
            "vocab": list(model.tokenizer.words), "step": step}


def model_from_checkpoint(ckpt: dict) -> ClipLike:
    cfg = dict(ckpt["config"])
    cfg["widths"] = tuple(cfg["widths"])
    model = ClipLike(ClipModelConfig(**cfg), Tokenizer(ckpt["vocab"]))
    model.load_state_dict(ckpt["model"])
    return model


def load_clip(path: Path, device="cpu"):
    """The frozen encoder of ``checkpoints/clip.pt``: eval mode, no parameter needs a gradient.

    A checkpoint of kind ``external`` names a directory of real CLIP weights instead.
    """
    ckpt = torch.load(Path(path), map_location="cpu", weights_only=True)
    if ckpt.get("kind") == "external":
        return _freeze(ExternalClip(Path(ckpt["external_path"])), device)
    return _freeze(model_from_checkpoint(ckpt), device)
