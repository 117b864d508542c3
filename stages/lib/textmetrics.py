"""How good and how varied instructions are: caption metrics from pycocoevalcap, and diversity.

Caption metrics are the COCO caption evaluation's own code (``pycocoevalcap``): BLEU-1..4,
ROUGE-L and CIDEr-D in Python, METEOR and SPICE through their Java programs when a ``java`` is
on the PATH (SPICE also needs the Stanford CoreNLP jars, which pycocoevalcap downloads on first
use; without a network they are absent and SPICE is reported as unavailable, with the reason).
Text is tokenised with ``stages.lib.text.split_words`` and punctuation dropped, which is what COCO's
PTB tokenizer does to these sentences, without starting Java for it.

Diversity is measured on the same words: duplicate rate (an instruction repeating an earlier
one), distinct-n (distinct n-grams over all n-grams of the corpus, Li et al. 2016), vocabulary
and length; and the Jensen-Shannon divergence between two corpora's n-gram distributions.
"""
from __future__ import annotations

import contextlib
import io
import math
import shutil
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

from stages.lib.text import split_words

OTHER = ("<other>",)
"""The bucket of n-grams a truncated reference table does not list."""


def tokens(text: str) -> list[str]:
    """Lower-cased words without punctuation marks: what every metric here counts."""
    return [w for w in split_words(text) if w[0].isalnum()]


# ---------------------------------------------------------------- diversity


def ngrams(words: Sequence[str], n: int) -> list[tuple[str, ...]]:
    return [tuple(words[i : i + n]) for i in range(len(words) - n + 1)]


def ngram_counts(texts: Sequence[str], n: int, toks: Sequence[Sequence[str]] | None = None) -> Counter:
    """Counts of the corpus's n-grams; ``toks`` are its texts' ``tokens`` when already split."""
    return Counter(g for ws in (toks if toks is not None else map(tokens, texts)) for g in ngrams(ws, n))


def duplicate_rate(texts: Sequence[str], toks: Sequence[Sequence[str]] | None = None) -> float:
    """Share of instructions whose words repeat an earlier instruction's exactly."""
    if not texts:
        return 0.0
    return 1.0 - len({" ".join(ws) for ws in (toks if toks is not None else map(tokens, texts))}) / len(texts)


def distinct_n(texts: Sequence[str], n: int, counts: Counter | None = None) -> float:
    """Distinct n-grams over all n-grams of the corpus (0 for a corpus without any)."""
    counts = ngram_counts(texts, n) if counts is None else counts
    total = sum(counts.values())
    return len(counts) / total if total else 0.0


def diversity(texts: Sequence[str]) -> dict[str, float]:
    """Duplicate rate, distinct-1/2, vocabulary and mean length (words) of a corpus."""
    toks = [tokens(t) for t in texts]  # once: QA scores 500K instructions
    unigrams = ngram_counts(texts, 1, toks)
    return {
        "instructions": len(texts),
        "duplicate_rate": duplicate_rate(texts, toks),
        "distinct_1": distinct_n(texts, 1, unigrams),
        "distinct_2": distinct_n(texts, 2, ngram_counts(texts, 2, toks)),
        "vocabulary": len(unigrams),
        "mean_words": sum(map(len, toks)) / len(texts) if texts else 0.0,
    }


def js_divergence(p: Counter | dict, q: Counter | dict, q_total: float | None = None) -> float:
    """Jensen-Shannon divergence (base 2, in [0, 1]) between two count tables.

    ``q`` may be a truncated table whose full total is ``q_total``: its missing mass and every
    key of ``p`` that ``q`` does not list then fall into one remainder bucket on both sides,
    which can only lower the divergence (it merges outcomes).
    """
    q = dict(q)
    listed = sum(q.values())
    if q_total is not None and q_total > listed:
        q[OTHER] = q_total - listed
        merged: Counter = Counter()
        for k, c in p.items():
            merged[k if k in q else OTHER] += c
        p = merged
    sp, sq = sum(p.values()), sum(q.values())
    if sp == 0 or sq == 0:
        raise ValueError("Jensen-Shannon divergence of an empty distribution")
    js = 0.0
    # A fixed order: a set's order follows the process's string hashing, and the sum's last bits
    # with it (the QA report differed between two runs of the same dataset).
    for k in sorted(set(p) | set(q), key=repr):
        a, b = p.get(k, 0) / sp, q.get(k, 0) / sq
        m = (a + b) / 2
        if a:
            js += 0.5 * a * math.log2(a / m)
        if b:
            js += 0.5 * b * math.log2(b / m)
    return max(0.0, js)


# ---------------------------------------------------------------- caption metrics


def _prepare(hypotheses: Sequence[str], references: Sequence[Sequence[str]]):
    if len(hypotheses) != len(references):
        raise ValueError(f"{len(hypotheses)} hypotheses but {len(references)} reference lists")
    if any(not refs for refs in references):
        raise ValueError("a hypothesis has no reference")
    res = {i: [" ".join(tokens(h))] for i, h in enumerate(hypotheses)}
    gts = {i: [" ".join(tokens(r)) for r in refs] for i, refs in enumerate(references)}
    return gts, res


def _quiet(fn, *args):
    """pycocoevalcap prints its intermediate counts; keep them out of the logs."""
    with contextlib.redirect_stdout(io.StringIO()):
        return fn(*args)


def bleu(hypotheses: Sequence[str], references: Sequence[Sequence[str]]) -> list[float]:
    """Corpus BLEU-1..4 (pycocoevalcap: brevity penalty against the closest reference length)."""
    from pycocoevalcap.bleu.bleu import Bleu

    gts, res = _prepare(hypotheses, references)
    score, _ = _quiet(Bleu(4).compute_score, gts, res)
    return [float(s) for s in score]


def cider(hypotheses: Sequence[str], references: Sequence[Sequence[str]]) -> float:
    """CIDEr-D (pycocoevalcap's ``Cider``): document frequencies from these references."""
    from pycocoevalcap.cider.cider import Cider

    gts, res = _prepare(hypotheses, references)
    score, _ = _quiet(Cider().compute_score, gts, res)
    return float(score)


def rouge_l(hypotheses: Sequence[str], references: Sequence[Sequence[str]]) -> float:
    from pycocoevalcap.rouge.rouge import Rouge

    gts, res = _prepare(hypotheses, references)
    score, _ = _quiet(Rouge().compute_score, gts, res)
    return float(score)


def spice_unavailable() -> str | None:
    """Why SPICE cannot run here (None when it can): it needs Java and CoreNLP's jars."""
    if shutil.which("java") is None:
        return "no java on the PATH"
    import pycocoevalcap.spice as spice_pkg

    lib = Path(spice_pkg.__file__).parent / "lib"
    if not any(lib.glob("stanford-corenlp-*-models.jar")):
        return "the Stanford CoreNLP jars are not in pycocoevalcap/spice/lib (pycocoevalcap downloads them on first use)"
    return None


def caption_scores(hypotheses: Sequence[str], references: Sequence[Sequence[str]],
                   java: bool | None = None) -> dict:
    """BLEU-1..4, ROUGE-L, CIDEr-D, and METEOR and SPICE where they can run.

    ``java`` None runs the Java metrics when a ``java`` is on the PATH; False never does.
    Metrics that did not run are listed under ``unavailable`` with the reason.
    """
    return score_systems({"_": hypotheses}, references, java)["_"]


def score_systems(systems: dict[str, Sequence[str]], references: Sequence[Sequence[str]],
                  java: bool | None = None) -> dict[str, dict]:
    """``caption_scores`` of several systems on the same references, with one METEOR process
    (its Java start-up and paraphrase table take tens of seconds)."""
    has_java = shutil.which("java") is not None if java is None else java
    meteor = None
    if has_java:
        from pycocoevalcap.meteor.meteor import Meteor

        meteor = Meteor()
    out = {}
    try:
        for name, hypotheses in systems.items():
            gts, res = _prepare(hypotheses, references)
            b = bleu(hypotheses, references)
            scores: dict = {f"bleu{n}": b[n - 1] for n in range(1, 5)}
            scores["rouge_l"] = rouge_l(hypotheses, references)
            scores["cider"] = cider(hypotheses, references)
            unavailable = {}
            if meteor is not None:
                scores["meteor"] = float(_quiet(meteor.compute_score, gts, res)[0])
                why = spice_unavailable()
                if why is None:
                    from pycocoevalcap.spice.spice import Spice

                    scores["spice"] = float(_quiet(Spice().compute_score, gts, res)[0])
                else:
                    unavailable["spice"] = why
            else:
                reason = "no java on the PATH" if java is None else "Java metrics switched off"
                unavailable.update(meteor=reason, spice=reason)
            scores["unavailable"] = unavailable
            scores["hypotheses"] = len(hypotheses)
            out[name] = scores
    finally:
        if meteor is not None:  # pycocoevalcap leaves its Java process to the garbage collector
            meteor.meteor_p.kill()
            meteor.meteor_p.wait()
    return out


def pooled_bleu4(hypotheses: Sequence[str], pool: Sequence[str]) -> float:
    """Corpus BLEU-4 of each hypothesis against the whole ``pool`` as its references.

    How much of the hypotheses' phrasing is the pool's, not whether they fit their paths. The
    pool's n-gram table is built once by pycocoevalcap's ``cook_refs`` and shared by every
    hypothesis (the scorer would otherwise copy it per hypothesis), with the pool's distinct
    lengths only: the closest reference length is the same, found among tens, not thousands.
    """
    from pycocoevalcap.bleu.bleu_scorer import BleuScorer, cook_refs, cook_test

    if not hypotheses or not pool:
        return 0.0
    lengths, maxcounts = cook_refs([" ".join(tokens(r)) for r in pool], n=4)
    cooked = (sorted(set(lengths)), maxcounts)
    scorer = BleuScorer(n=4)
    for h in hypotheses:
        scorer.crefs.append(cooked)
        scorer.ctest.append(cook_test(" ".join(tokens(h)), cooked, n=4))  # the scorer picks the closest length
    score, _ = _quiet(scorer.compute_score, "closest")
    return float(score[3])
