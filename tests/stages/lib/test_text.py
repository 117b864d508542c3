import pytest

from stages.lib.text import EOS_ID, Tokenizer, join_words, split_words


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
