import math

import pytest

from stages.text import EOS_ID, Tokenizer, corpus_bleu, join_words, split_words


def test_split_and_join_round_trip():
    words = split_words("Walk past the Bed, then turn left.")
    assert words == ["walk", "past", "the", "bed", ",", "then", "turn", "left", "."]
    assert join_words(words) == "walk past the bed, then turn left."


def test_tokenizer_encode_decode_and_unknown_words():
    tok = Tokenizer.build(["go left .", "go right .", "go left"])
    assert tok.words[4] == "go"  # most frequent first
    ids = tok.encode("Go up left.")
    assert ids[0] == 1 and ids[-1] == EOS_ID
    assert tok.decode(ids) == "go <unk> left."
    assert tok.encode("go left left left", max_len=4)[-1] == EOS_ID
    assert len(tok.encode("go left left left", max_len=4)) == 4


def test_tokenizer_rejects_bad_vocab():
    with pytest.raises(ValueError):
        Tokenizer(["a", "b"])
    with pytest.raises(ValueError):
        Tokenizer(["<pad>", "<bos>", "<eos>", "<unk>", "a", "a"])


def test_bleu_perfect_and_known_value():
    refs = [["the cat sat on the mat"]]
    assert corpus_bleu(["the cat sat on the mat"], refs) == pytest.approx(1.0)
    # One word substituted mid-sentence: no 4-gram matches, so BLEU-4 is 0 (unsmoothed).
    assert corpus_bleu(["the cat ate on the mat"], refs) == 0.0
    # 7 words, one inserted: p1 = 6/7, p2 = 4/6, p3 = 3/5, p4 = 2/4; no brevity penalty.
    got = corpus_bleu(["the cat sat on the red mat"], refs)
    want = math.exp((math.log(6 / 7) + math.log(4 / 6) + math.log(3 / 5) + math.log(2 / 4)) / 4)
    assert got == pytest.approx(want)


def test_bleu_brevity_penalty_and_clipping():
    refs = [["a b c d e f g h"]]
    short = corpus_bleu(["a b c d"], refs)
    assert short == pytest.approx(math.exp(1 - 8 / 4))
    # Repeating a word is clipped to its count in the reference.
    assert corpus_bleu(["a a a a a a a a"], refs) == 0.0
