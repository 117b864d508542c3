import json
import math
import string

import pytest
import torch

from stages.clip.model import ClipLike, ClipModelConfig, checkpoint_dict, load_clip
from stages.clip.train import _chance_any_in_top_k
from stages.lib.text import Tokenizer


def _clip():
    tok = Tokenizer.build(["a bedroom with a bed", "a kitchen with a stove and a sink", "walk into the hallway"])
    torch.manual_seed(0)
    return ClipLike(ClipModelConfig(vocab_size=len(tok), widths=(8, 8, 16, 16), embed_dim=16,
                                    text_width=16, text_layers=1, text_heads=2), tok)


def test_encoders_give_unit_vectors_and_image_gradients():
    m = _clip()
    img = torch.rand(2, 3, *m.image_size, requires_grad=True)
    f = m.encode_image(img)
    assert f.shape == (2, 16) and torch.allclose(f.norm(dim=-1), torch.ones(2), atol=1e-5)
    f.sum().backward()
    assert img.grad.abs().sum() > 0
    t = m.encode_text(["a bedroom with a bed", "walk into the hallway"])
    assert t.shape == (2, 16) and torch.allclose(t.norm(dim=-1), torch.ones(2), atol=1e-5)
    # Views of another size are resized, not rejected.
    assert m.encode_image(torch.rand(1, 3, 72, 96)).shape == (1, 16)


def test_symmetric_infonce_value():
    m = _clip()
    eye = torch.eye(2, 16)
    m.encode_image = lambda x: eye
    m.encode_tokens = lambda t: eye
    with torch.no_grad():
        m.logit_scale.fill_(math.log(3.0))
        matched = m.loss(torch.zeros(2), None)
        m.encode_tokens = lambda t: eye.flip(0)
        swapped = m.loss(torch.zeros(2), None)
    assert matched == pytest.approx(-math.log(math.exp(3) / (math.exp(3) + 1)), rel=1e-5)
    assert swapped == pytest.approx(-math.log(1 / (math.exp(3) + 1)), rel=1e-5)


def test_checkpoint_round_trip_weights_only(tmp_path):
    m = _clip().eval()
    path = tmp_path / "clip.pt"
    torch.save(checkpoint_dict(m, step=3), path)
    loaded = load_clip(path, "cpu")
    assert not loaded.training and not any(p.requires_grad for p in loaded.parameters())
    img = torch.rand(2, 3, *m.image_size)
    assert torch.allclose(loaded.encode_image(img), m.encode_image(img), atol=1e-6)
    assert loaded.image_size == m.image_size
    # Frozen, but still differentiable w.r.t. its input (the dreamer's semantic loss).
    x = img.clone().requires_grad_(True)
    loaded.encode_image(x).sum().backward()
    assert x.grad.abs().sum() > 0


def test_chance_of_any_match_in_top_k():
    assert _chance_any_in_top_k(10, torch.tensor([1]).numpy(), 1)[0] == pytest.approx(0.1)
    assert _chance_any_in_top_k(10, torch.tensor([2]).numpy(), 5)[0] == pytest.approx(1 - (8 * 7 * 6 * 5 * 4) / (10 * 9 * 8 * 7 * 6))
    assert _chance_any_in_top_k(4, torch.tensor([4]).numpy(), 1)[0] == pytest.approx(1.0)


def _tiny_hf_clip(directory):
    transformers = pytest.importorskip("transformers", reason="external CLIP loading needs transformers")
    vocab = {"<|startoftext|>": 0, "<|endoftext|>": 1}
    for suffix in ("", "</w>"):
        for c in string.ascii_lowercase:
            vocab[c + suffix] = len(vocab)
    (directory / "vocab.json").write_text(json.dumps(vocab))
    (directory / "merges.txt").write_text("#version: 0.2\n")
    tok = transformers.CLIPTokenizer(str(directory / "vocab.json"), str(directory / "merges.txt"))
    text = dict(vocab_size=len(vocab), hidden_size=32, intermediate_size=64, num_hidden_layers=1,
                num_attention_heads=2, max_position_embeddings=32, bos_token_id=0, eos_token_id=1, pad_token_id=1)
    vision = dict(hidden_size=32, intermediate_size=64, num_hidden_layers=1, num_attention_heads=2,
                  image_size=32, patch_size=8)
    torch.manual_seed(0)
    model = transformers.CLIPModel(transformers.CLIPConfig(text_config=text, vision_config=vision, projection_dim=16))
    model.save_pretrained(str(directory))
    tok.save_pretrained(str(directory))
    return model


def test_external_clip_loads_from_a_local_directory(tmp_path):
    (tmp_path / "tinyclip").mkdir()
    hf = _tiny_hf_clip(tmp_path / "tinyclip")
    ckpt = tmp_path / "clip.pt"
    torch.save({"kind": "external", "external_path": str(tmp_path / "tinyclip"), "config": {}, "step": 0}, ckpt)
    clip = load_clip(ckpt, "cpu")
    assert clip.image_size == (24, 32)
    assert not any(p.requires_grad for p in clip.parameters())
    img = torch.rand(2, 3, 24, 32, requires_grad=True)
    f = clip.encode_image(img)
    assert f.shape == (2, 16) and torch.allclose(f.norm(dim=-1), torch.ones(2), atol=1e-5)
    f.sum().backward()
    assert img.grad.abs().sum() > 0
    t = clip.encode_text(["a bed", "go left"])
    assert t.shape == (2, 16)
    # The same numbers as the library's own model on the same (cropped, normalised) input.
    with torch.no_grad():
        x = torch.nn.functional.interpolate(img.detach(), size=(32, 43), mode="bicubic", align_corners=False).clamp(0, 1)
        x = (x[..., :, 5:37] - clip.mean) / clip.std
        ref = hf.get_image_features(pixel_values=x)
        ref = getattr(ref, "pooler_output", ref)
    assert torch.allclose(f.detach(), torch.nn.functional.normalize(ref, dim=-1), atol=1e-5)
