"""Words: the tokenizer and vocabulary the CLIP-like encoder and the speaker share, and BLEU.

Text is lower-cased and split into words and punctuation marks, the way R2R speakers
tokenise. A vocabulary is a plain list of words (index = id) so that it fits in a checkpoint
loaded with ``torch.load(weights_only=True)``.
"""
from __future__ import annotations

import math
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


def _ngrams(words: Sequence[str], n: int) -> Counter:
    return Counter(tuple(words[i : i + n]) for i in range(len(words) - n + 1))


def corpus_bleu(hypotheses: Sequence[str], references: Sequence[Sequence[str]], max_n: int = 4) -> float:
    """Corpus BLEU-``max_n`` (Papineni et al. 2002) of ``hypotheses`` against several references each.

    Clipped n-gram precisions summed over the corpus, their geometric mean, and the brevity
    penalty against the reference closest in length; no smoothing (0 when an order has no match).
    """
    if len(hypotheses) != len(references):
        raise ValueError(f"{len(hypotheses)} hypotheses but {len(references)} reference lists")
    matched = [0] * max_n
    total = [0] * max_n
    hyp_len = ref_len = 0
    for hyp, refs in zip(hypotheses, references):
        h = split_words(hyp)
        rs = [split_words(r) for r in refs]
        if not rs:
            raise ValueError("a hypothesis has no reference")
        hyp_len += len(h)
        ref_len += min((abs(len(r) - len(h)), len(r)) for r in rs)[1]
        for n in range(1, max_n + 1):
            hc = _ngrams(h, n)
            best: Counter = Counter()
            for r in rs:
                best |= _ngrams(r, n)
            matched[n - 1] += sum(min(c, best[g]) for g, c in hc.items())
            total[n - 1] += max(len(h) - n + 1, 0)
    return bleu_from_counts(matched, total, hyp_len, ref_len)


def bleu_from_counts(matched: Sequence[int], total: Sequence[int], hyp_len: int, ref_len: int) -> float:
    """BLEU from clipped n-gram matches and totals per order and the corpus lengths."""
    if min(matched) == 0:
        return 0.0
    log_p = sum(math.log(m / t) for m, t in zip(matched, total)) / len(matched)
    bp = 1.0 if hyp_len > ref_len else math.exp(1 - ref_len / max(hyp_len, 1))
    return bp * math.exp(log_p)
