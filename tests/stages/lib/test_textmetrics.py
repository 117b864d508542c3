"""Caption and diversity metrics against values worked out by hand."""
import math
import shutil
from collections import Counter

import pytest

from stages.lib import textmetrics as tm

HYP = "The cat sat on the mat."
REF = "the cat is on the mat"


def test_tokens_drop_punctuation_and_case():
    assert tm.tokens("Walk past the Bed, then stop.") == ["walk", "past", "the", "bed", "then", "stop"]


def test_bleu_known_values():
    # p1 = 5/6, p2 = 3/5 (the cat, on the, the mat), p3 = 1/4 (on the mat), p4 = 0; equal lengths.
    b1, b2, b3, b4 = tm.bleu([HYP], [[REF]])
    assert b1 == pytest.approx(5 / 6, abs=1e-6)
    assert b2 == pytest.approx(math.sqrt(5 / 6 * 3 / 5), abs=1e-6)
    assert b3 == pytest.approx((5 / 6 * 3 / 5 * 1 / 4) ** (1 / 3), abs=1e-6)
    assert b4 < 1e-3
    assert tm.bleu([REF], [[REF, HYP]])[3] == pytest.approx(1.0)


def test_bleu_brevity_penalty():
    # Half the reference's length, every n-gram matching: BLEU = exp(1 - 8/4).
    assert tm.bleu(["a b c d"], [["a b c d e f g h"]])[3] == pytest.approx(math.exp(1 - 2), abs=1e-6)


def test_rouge_l_known_value():
    # LCS "the cat on the mat": 5 of 6 words each way, so P = R = F = 5/6.
    assert tm.rouge_l([HYP], [[REF]]) == pytest.approx(5 / 6, abs=1e-6)


def test_cider_identical_and_disjoint():
    refs = [["walk past the bed"], ["turn left at the sink"], ["stop by the door now"]]
    hyps = [r[0] for r in refs]
    # Every n-gram of an item is its own: idf log(3) > 0, cosine 1 for n = 1..4, times 10.
    assert tm.cider(hyps, refs) == pytest.approx(10.0, abs=1e-6)
    assert tm.cider(["x y z w", "q r s t", "u v o p"], refs) == 0.0


def test_caption_scores_without_java_lists_what_did_not_run():
    out = tm.caption_scores([HYP], [[REF]], java=False)
    assert set(out["unavailable"]) == {"meteor", "spice"}
    assert out["bleu1"] == pytest.approx(5 / 6, abs=1e-6)


@pytest.mark.skipif(shutil.which("java") is None, reason="METEOR needs a java on the PATH (absent here)")
def test_meteor_runs_through_java():
    out = tm.caption_scores(["walk past the bed and stop", "turn left"], [["walk past the bed and stop"], ["go right now"]])
    assert 0.4 < out["meteor"] < 0.6  # one perfect match, one with a single unmatched word each side


def test_pooled_bleu_of_pool_members_is_one():
    pool = ["walk past the bed and stop", "turn left at the sink and wait"]
    assert tm.pooled_bleu4(pool, pool) == pytest.approx(1.0)
    assert tm.pooled_bleu4(["zebra quartz violin tundra"], pool) < 1e-3


def test_diversity_known_values():
    texts = ["a b a", "A  b, a.", "b c"]
    d = tm.diversity(texts)
    assert d["duplicate_rate"] == pytest.approx(1 / 3)
    assert d["vocabulary"] == 3
    assert d["distinct_1"] == pytest.approx(3 / 8)
    # bigrams: ab ba | ab ba | bc -> 3 distinct of 5
    assert d["distinct_2"] == pytest.approx(3 / 5)


def test_js_divergence_known_values():
    assert tm.js_divergence({"a": 2, "b": 2}, {"a": 5, "b": 5}) == pytest.approx(0.0)
    assert tm.js_divergence({"a": 1}, {"b": 1}) == pytest.approx(1.0)
    # p = (1, 0), q = (1/2, 1/2), m = (3/4, 1/4)
    want = 0.5 * math.log2(1 / 0.75) + 0.5 * (0.5 * math.log2(0.5 / 0.75) + 0.5 * math.log2(0.5 / 0.25))
    assert tm.js_divergence({"a": 1}, {"a": 1, "b": 1}) == pytest.approx(want)


def test_js_divergence_with_a_truncated_reference():
    # q lists only "a" of its total 2; p's "z" (unlisted) and q's missing mass share a bucket.
    assert tm.js_divergence(Counter({"a": 1, "z": 1}), {"a": 1}, q_total=2) == pytest.approx(0.0)


def test_js_divergence_has_the_same_bits_under_any_string_hashing():
    import os
    import subprocess
    import sys
    from pathlib import Path

    code = ("from collections import Counter; from stages.lib import textmetrics as tm; "
            "p = Counter(f'w{i % 97} x{i % 13}'.split()[i % 2] for i in range(5000)); "
            "q = Counter(f'w{i % 89} y{i % 7}'.split()[i % 2] for i in range(4000)); "
            "print(repr(tm.js_divergence(p, q)))")
    repo = Path(__file__).resolve().parents[3]
    outs = {subprocess.run([sys.executable, "-c", code], cwd=repo, capture_output=True, text=True, check=True,
                           env={**os.environ, "PYTHONHASHSEED": seed}).stdout for seed in ("1", "2", "3")}
    assert len(outs) == 1, outs
