import torch

import math

import pytest

from stages.speaker.model import (DecoderStep, Speaker, SpeakerModelConfig, _block_repeats, _sample, checkpoint_dict,
                                  load_speaker, pano_angle_features)
from stages.lib.text import EOS_ID, Tokenizer, pad_batch


def _speaker(seed=0, dropout=0.0):
    tok = Tokenizer.build(["walk past the bed and turn left .", "go up the stairs , stop at the sofa ."])
    torch.manual_seed(seed)
    return Speaker(SpeakerModelConfig(feat_dim=16, vocab_size=len(tok), word_dim=8, hidden=12,
                                      dropout=dropout, max_len=12), tok).eval()


def _inputs(b=3, t=5, seed=1):
    """(pano features [b,t,36,16], view walked along [b,t], its angles [b,t,4])."""
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(b, t, 36, 16, generator=g), torch.randint(0, 36, (b, t), generator=g),
            torch.randn(b, t, 4, generator=g))


def test_nll_is_differentiable_wrt_view_features_and_per_instruction():
    m = _speaker()
    feats, ix, angles = _inputs()
    feats.requires_grad_(True)
    ids, lengths = pad_batch([m.tokenizer.encode(t) for t in ["walk past the bed .", "turn left", "go up the stairs ."]])
    nll = m.nll(feats, ix, angles, torch.tensor(ids), lengths)
    assert nll.shape == (3,) and torch.isfinite(nll).all() and (nll > 0).all()
    nll.sum().backward()
    assert feats.grad is not None and feats.grad.abs().sum() > 0
    # Views not walked along still matter: the speaker attends over the whole panorama.
    others = torch.ones(36, dtype=torch.bool)
    others[ix[0, 0]] = False
    assert feats.grad[0, 0, others].abs().sum() > 0


def test_nll_ignores_padding_of_words_and_steps():
    m = _speaker()
    feats, ix, angles = _inputs(b=1, t=3)
    ids = m.tokenizer.encode("walk past the bed .")
    base = m.nll(feats, ix, angles, torch.tensor([ids]), [len(ids)])
    padded_ids = torch.tensor([ids + [0, 0, 0]])
    pad_f = torch.cat([feats, torch.randn(1, 2, 36, 16)], 1)
    pad_ix = torch.cat([ix, torch.tensor([[5, 7]])], 1)
    pad_a = torch.cat([angles, torch.randn(1, 2, 4)], 1)
    again = m.nll(pad_f, pad_ix, pad_a, padded_ids, [len(ids)], feat_lengths=torch.tensor([3]))
    assert torch.allclose(base, again, atol=1e-6)
    # Without the step lengths the extra steps are attended to, and the loss changes.
    assert not torch.allclose(base, m.nll(pad_f, pad_ix, pad_a, padded_ids, [len(ids)]), atol=1e-6)


def test_fast_decoder_step_matches_teacher_forced_decoder():
    m = _speaker()
    feats, ix, angles = _inputs()
    ids = torch.tensor([m.tokenizer.encode("walk past the bed and turn left")] * 3)
    with torch.no_grad():
        ctx, state, mask = m.encode(feats, ix, angles)
        full, _ = m.decoder(ids, state, ctx, mask)
        step = DecoderStep(m.decoder, ctx)
        h, c = state[0][0], state[1][0]
        for t in range(ids.shape[1]):
            logits, h, c = step(ids[:, t], h, c, mask)
            assert torch.allclose(logits, full[:, t], atol=1e-5)


def test_greedy_beam_and_sampled_decoding():
    m = _speaker()
    x = _inputs()
    greedy = m.generate(*x, method="greedy")
    assert len(greedy) == 3 and all(0 < len(g) <= 11 for g in greedy)
    assert all(i >= 4 for g in greedy for i in g)  # no pad, bos, eos or unk inside
    assert m.generate(*x, method="beam", beam=1) == greedy
    beam = m.generate(*x, method="beam", beam=4)
    assert len(beam) == 3
    s1 = m.generate(*x, method="sample", top_p=0.8, generator=torch.Generator().manual_seed(5))
    s2 = m.generate(*x, method="sample", top_p=0.8, generator=torch.Generator().manual_seed(5))
    assert s1 == s2
    assert isinstance(m.decode_texts(greedy)[0], str)


def test_beam_finds_a_sequence_at_least_as_likely_as_greedy():
    m = _speaker(seed=3)
    x = _inputs(b=4, seed=7)

    def mean_logp(seqs):
        ids, lengths = pad_batch([[1, *s, 2] for s in seqs])
        with torch.no_grad():
            return -m.nll(*x, torch.tensor(ids), lengths)

    g, b = mean_logp(m.generate(*x, method="greedy")), mean_logp(m.generate(*x, method="beam", beam=5))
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
    x = _inputs()
    assert loaded.generate(*x) == m.generate(*x)
    assert torch.load(path, weights_only=True)["step"] == 7


def test_nucleus_sampling_never_draws_outside_the_nucleus():
    # softmax of (3, 2, 0, -1): 0.70, 0.26, 0.03, 0.01; the top 0.9 is the first two words.
    logits = torch.tensor([[3.0, 2.0, 0.0, -1.0]]).repeat(5000, 1)
    draws = _sample(logits, torch.Generator().manual_seed(0), top_p=0.9)
    assert set(draws.tolist()) == {0, 1}
    p = logits[0, :2].softmax(-1)
    assert (draws == 0).float().mean() == pytest.approx(float(p[0]), abs=0.02)


def test_nucleus_sampling_draws_as_sorting_the_whole_vocabulary_does():
    """The top-k shortcut draws the same words as the nucleus of a fully sorted row, for peaked
    rows (the nucleus within the top k) and flat ones (sorted whole) mixed in one batch."""
    from stages.speaker.model import NUCLEUS_K

    def reference(logits, gen, top_p):
        probs, order = logits.softmax(-1).sort(-1, descending=True)
        probs = probs.masked_fill(probs.cumsum(-1) - probs >= top_p, 0.0)
        cdf = probs.cumsum(-1)
        u = torch.rand(len(cdf), 1, generator=gen) * cdf[:, -1:]
        return order.gather(1, torch.searchsorted(cdf, u).clamp(max=cdf.shape[1] - 1)).squeeze(1)

    g = torch.Generator().manual_seed(3)
    logits = torch.randn(3000, 6 * NUCLEUS_K, generator=g) * torch.tensor([0.2, 1.0, 6.0]).repeat(1000)[:, None]
    flat = logits.softmax(-1).topk(NUCLEUS_K, -1).values.sum(-1) < 0.9
    assert 0 < flat.sum() < len(flat)  # both ways are taken
    for top_p in (0.5, 0.9):
        got = _sample(logits, torch.Generator().manual_seed(7), top_p=top_p)
        assert torch.equal(got, reference(logits, torch.Generator().manual_seed(7), top_p))


def test_block_repeats_bans_the_word_that_would_repeat_an_ngram():
    logits = torch.zeros(2, 10)
    history = torch.tensor([[5, 6, 7, 5, 6], [5, 6, 7, 8, 9]])
    _block_repeats(logits, history, 3)
    # Row 0 ends in (5, 6), which 7 followed: 7 is banned and nothing else.
    assert torch.isinf(logits[0, 7]) and torch.isfinite(logits[0]).sum() == 9
    # Row 1 ends in (8, 9), seen nowhere before: nothing is banned.
    assert torch.isfinite(logits[1]).all()


def test_repeat_blocking_stops_a_looping_decoder():
    tok = Tokenizer.build(["turn left and stop ."])
    words = [tok.index[w] for w in ("turn", "left", "and")]
    # A decoder as a table: the next word follows the last one written (turn, left, and, turn ...).

    def table_logits(history):
        logits = torch.full((len(history), len(tok)), -5.0)
        logits[:, EOS_ID] = 0.0
        for r, h in enumerate(history):
            last = h[-1] if h else None
            nxt = words[(words.index(last) + 1) % 3] if last in words else words[0]
            logits[r, nxt] = 5.0
        return logits

    for n in (0, 3):
        out = _greedy_with(table_logits, n, max_len=20)
        text = tok.decode(out)
        if n == 0:
            assert text.count("turn left and") >= 5  # the loop runs to max_len
        else:
            # A second "and" would repeat "turn left and": the decoder stops instead.
            assert text == "turn left and turn left"


def _greedy_with(table_logits, n, max_len):
    """Greedy decoding of one row with ``table_logits`` and optional blocking, as ``generate`` does."""
    out: list[int] = []
    for _ in range(max_len):
        logits = table_logits([out])
        if n:
            _block_repeats(logits, torch.tensor([out], dtype=torch.long).view(1, -1), n)
        w = int(logits.argmax(-1))
        if w == EOS_ID:
            break
        out.append(w)
    return out


def test_generate_blocks_repeats_on_a_trained_looping_speaker():
    """A speaker trained on nothing but a loop writes it to max_len greedily, and not when blocked."""
    tok = Tokenizer.build(["turn left and turn left and turn left and turn left and stop ."])
    torch.manual_seed(0)
    m = Speaker(SpeakerModelConfig(feat_dim=16, vocab_size=len(tok), word_dim=8, hidden=16, dropout=0.0, max_len=30), tok)
    x = _inputs(b=4, t=3)
    loop = "turn left and " * 9
    ids, lengths = pad_batch([tok.encode(loop)] * 4)
    ids = torch.tensor(ids)
    opt = torch.optim.Adam(m.parameters(), lr=0.02)
    for _ in range(60):  # the loss is under 0.2 after 20 steps
        loss = m.nll(*x, ids, lengths).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    m.eval()
    free = m.decode_texts(m.generate(*x, method="greedy"))
    blocked = m.decode_texts(m.generate(*x, method="greedy", no_repeat_ngram=3))
    assert all(t.count("turn left and") >= 5 for t in free), free
    for t in blocked:
        w = t.split()
        grams = [tuple(w[i : i + 3]) for i in range(len(w) - 2)]
        assert len(grams) == len(set(grams)), t
    beam = m.decode_texts(m.generate(*x, method="beam", beam=3, no_repeat_ngram=3))
    for t in beam:
        w = t.split()
        grams = [tuple(w[i : i + 3]) for i in range(len(w) - 2)]
        assert len(grams) == len(set(grams)), t


def test_pano_angles_are_relative_to_the_arriving_heading():
    # The agent arrives facing world heading 90 degrees (view 15 at relative heading 0).
    ix = torch.tensor([[15]])
    ang = torch.tensor([[[0.0, 1.0, 0.0, 1.0]]])
    pa = pano_angle_features(ix, ang)[0, 0]
    assert pa.shape == (36, 4)
    # View 12 + 3 is straight ahead, view 12 + 6 (180 degrees in the world) 90 degrees right.
    assert torch.allclose(pa[15], torch.tensor([0.0, 1.0, 0.0, 1.0]), atol=1e-6)
    assert torch.allclose(pa[18, :2], torch.tensor([1.0, 0.0]), atol=1e-6)
    assert pa[3, 2] == pytest.approx(-math.sin(math.radians(30)), abs=1e-6)  # views 0-11 look down
