import torch

from stages.speaker.model import DecoderStep, Speaker, SpeakerModelConfig, _sample, checkpoint_dict, load_speaker
from stages.text import Tokenizer, pad_batch


def _speaker(seed=0, dropout=0.0):
    tok = Tokenizer.build(["walk past the bed and turn left .", "go up the stairs , stop at the sofa ."])
    torch.manual_seed(seed)
    return Speaker(SpeakerModelConfig(feat_dim=16, vocab_size=len(tok), word_dim=8, hidden=12,
                                      dropout=dropout, max_len=12), tok).eval()


def _inputs(b=3, t=5, seed=1):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(b, t, 16, generator=g), torch.randn(b, t, 4, generator=g)


def test_nll_is_differentiable_wrt_view_features_and_per_instruction():
    m = _speaker()
    feats, angles = _inputs()
    feats.requires_grad_(True)
    ids, lengths = pad_batch([m.tokenizer.encode(t) for t in ["walk past the bed .", "turn left", "go up the stairs ."]])
    nll = m.nll(feats, angles, torch.tensor(ids), lengths)
    assert nll.shape == (3,) and torch.isfinite(nll).all() and (nll > 0).all()
    nll.sum().backward()
    assert feats.grad is not None and feats.grad.abs().sum() > 0


def test_nll_ignores_padding_of_words_and_steps():
    m = _speaker()
    feats, angles = _inputs(b=1, t=3)
    ids = m.tokenizer.encode("walk past the bed .")
    base = m.nll(feats, angles, torch.tensor([ids]), [len(ids)])
    padded_ids = torch.tensor([ids + [0, 0, 0]])
    pad_f = torch.cat([feats, torch.randn(1, 2, 16)], 1)
    pad_a = torch.cat([angles, torch.randn(1, 2, 4)], 1)
    again = m.nll(pad_f, pad_a, padded_ids, [len(ids)], feat_lengths=torch.tensor([3]))
    assert torch.allclose(base, again, atol=1e-6)
    # Without the step lengths the extra steps are attended to, and the loss changes.
    assert not torch.allclose(base, m.nll(pad_f, pad_a, padded_ids, [len(ids)]), atol=1e-6)


def test_fast_decoder_step_matches_teacher_forced_decoder():
    m = _speaker()
    feats, angles = _inputs()
    ids = torch.tensor([m.tokenizer.encode("walk past the bed and turn left")] * 3)
    with torch.no_grad():
        ctx, state, mask = m.encode(feats, angles)
        full, _ = m.decoder(ids, state, ctx, mask)
        step = DecoderStep(m.decoder, ctx)
        h, c = state[0][0], state[1][0]
        for t in range(ids.shape[1]):
            logits, h, c = step(ids[:, t], h, c, mask)
            assert torch.allclose(logits, full[:, t], atol=1e-5)


def test_greedy_beam_and_sampled_decoding():
    m = _speaker()
    feats, angles = _inputs()
    greedy = m.generate(feats, angles, method="greedy")
    assert len(greedy) == 3 and all(0 < len(g) <= 11 for g in greedy)
    assert all(i >= 4 for g in greedy for i in g)  # no pad, bos, eos or unk inside
    assert m.generate(feats, angles, method="beam", beam=1) == greedy
    beam = m.generate(feats, angles, method="beam", beam=4)
    assert len(beam) == 3
    s1 = m.generate(feats, angles, method="sample", generator=torch.Generator().manual_seed(5))
    s2 = m.generate(feats, angles, method="sample", generator=torch.Generator().manual_seed(5))
    assert s1 == s2
    assert isinstance(m.decode_texts(greedy)[0], str)


def test_beam_finds_a_sequence_at_least_as_likely_as_greedy():
    m = _speaker(seed=3)
    feats, angles = _inputs(b=4, seed=7)

    def mean_logp(seqs):
        ids, lengths = pad_batch([[1, *s, 2] for s in seqs])
        with torch.no_grad():
            return -m.nll(feats, angles, torch.tensor(ids), lengths)

    g, b = mean_logp(m.generate(feats, angles, method="greedy")), mean_logp(m.generate(feats, angles, method="beam", beam=5))
    assert (b >= g - 1e-4).all()


def test_inverse_cdf_sampling_follows_the_softmax():
    logits = torch.tensor([[0.0, 1.0, 2.0, -1.0]]).repeat(20000, 1)
    draws = _sample(logits, torch.Generator().manual_seed(0))
    freq = torch.bincount(draws, minlength=4).float() / len(draws)
    assert torch.allclose(freq, logits[0].softmax(-1), atol=0.015)


def test_checkpoint_round_trip_weights_only(tmp_path):
    m = _speaker()
    path = tmp_path / "speaker.pt"
    torch.save(checkpoint_dict(m, step=7), path)
    loaded = load_speaker(path, "cpu")
    assert not loaded.training and not any(p.requires_grad for p in loaded.parameters())
    assert loaded.tokenizer.words == m.tokenizer.words
    feats, angles = _inputs()
    assert loaded.generate(feats, angles) == m.generate(feats, angles)
    assert torch.load(path, weights_only=True)["step"] == 7
