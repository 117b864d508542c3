"""Words: the tokenizer and vocabulary the CLIP-like encoder and the speaker share.

Caption and diversity metrics are in ``stages.lib.textmetrics``.

Text is lower-cased and split into words and punctuation marks, the way R2R speakers
tokenise. A vocabulary is a plain list of words (index = id) so that it fits in a checkpoint
loaded with ``torch.load(weights_only=True)``.
"""
from __future__ import annotations

import re
from collections import Counter
from collections.abc import Iterable, Sequence

PAD, BOS, EOS, UNK = "<pad>", "<bos>", "<eos>", "<unk>"
SPECIALS = (PAD, BOS, EOS, UNK)
PAD_ID, BOS_ID, EOS_ID, UNK_ID = range(4)

_WORD = re.compile(r"[a-z0-9]+(?:'[a-z]+)?|[^\sa-z0-9]")


def split_words(text: str) -> list[str]:
    """Lower-cased words and punctuation marks: "Go left." -> ["go", "left", "."]."""
    return _WORD.findall(text.lower())


def join_words(words: Sequence[str]) -> str:
    """The inverse of ``split_words`` up to spacing: no space before closing punctuation."""
    out = ""
    for w in words:
        if out and w not in _CLOSING:
            out += " "
        out += w
    return out


_CLOSING = frozenset(".,;:!?)]}")


class Tokenizer:
    """Word-level tokenizer over a fixed vocabulary; ids 0-3 are pad, bos, eos and unk."""

    def __init__(self, words: Sequence[str]):
        if tuple(words[: len(SPECIALS)]) != SPECIALS:
            raise ValueError(f"a vocabulary must start with {SPECIALS}")
        self.words = list(words)
        self.index = {w: i for i, w in enumerate(self.words)}
        if len(self.index) != len(self.words):
            raise ValueError("a vocabulary lists a word twice")

    @classmethod
    def build(cls, texts: Iterable[str], min_count: int = 1, max_size: int | None = None) -> "Tokenizer":
        """The vocabulary of ``texts``: most frequent first, ties broken alphabetically."""
        counts = Counter(w for t in texts for w in split_words(t))
        ranked = sorted((w for w, c in counts.items() if c >= min_count), key=lambda w: (-counts[w], w))
        if max_size is not None:
            ranked = ranked[: max(0, max_size - len(SPECIALS))]
        return cls([*SPECIALS, *ranked])

    def __len__(self) -> int:
        return len(self.words)

    def encode(self, text: str, max_len: int | None = None) -> list[int]:
        """``[bos, w1, ..., wn, eos]``; words beyond ``max_len - 2`` are dropped (eos is kept)."""
        ids = [self.index.get(w, UNK_ID) for w in split_words(text)]
        if max_len is not None:
            ids = ids[: max_len - 2]
        return [BOS_ID, *ids, EOS_ID]

    def decode(self, ids: Iterable[int]) -> str:
        """Text of ``ids`` up to the first eos; pad and bos are skipped."""
        words = []
        for i in ids:
            i = int(i)
            if i == EOS_ID:
                break
            if i in (PAD_ID, BOS_ID):
                continue
            words.append(self.words[i] if 0 <= i < len(self.words) else UNK)
        return join_words(words)


def pad_batch(seqs: Sequence[Sequence[int]]) -> tuple[list[list[int]], list[int]]:
    """Right-padded copies of ``seqs`` (with PAD_ID) and their lengths."""
    lengths = [len(s) for s in seqs]
    width = max(lengths, default=0)
    return [list(s) + [PAD_ID] * (width - len(s)) for s in seqs], lengths
