"""Derive the seed language and the reference figures from Room-to-Room's instructions, once.

    .venv/bin/python scripts/derive_r2r_language.py [--r2r ../shared/data/r2r]

Writes two small tables that the default run reads instead of R2R itself (R2R is not on a
user's machine):

- ``data/language/r2r_phrases.json``: clause patterns of the training instructions with their
  counts, by the kind of event they describe ("walk past the {obj} on your {dir}": pass), the
  connectives between clauses, clauses per instruction, and the R2R frequency of each synonym of
  a room, object and door in ``stages/world/lexicon.py`` and of the colour and material words said
  before an object (and how often an object gets one). A pattern is kept only when it is made
  of slots and ``FRAME_WORDS`` alone and occurs in at least ``MIN_COUNT`` different
  instructions: no R2R sentence is shipped, only short generic phrases and counts.
- ``data/language/r2r_reference.json``: what generated instructions are compared with in the
  QA report: diversity figures of R2R train at several corpus sizes (means over random
  subsets), unigram counts and the bigrams seen at least twice (the rest as one remainder),
  lengths, and the caption metrics of one R2R annotator against the other two on val_unseen
  (the human ceiling) and of the most common training instruction (the floor).

Provenance of both is in ``data/language/PROVENANCE.md``.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import re
import sys
from collections import Counter
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from stages.lib import textmetrics as tm  # noqa: E402
from stages.lib.text import split_words  # noqa: E402
from stages.world import lexicon as lx  # noqa: E402

MIN_COUNT = 5
"""Instructions a pattern must occur in to be kept (a phrase, not anyone's sentence)."""
MIN_PATTERN_WORDS, MAX_PATTERN_WORDS = 2, 12
SIZES = (100, 300, 1000, 3000, 10000)
SUBSETS = 5
OUT = REPO / "data" / "language"

# Objects: every landmark of the catalogue, by its synonyms or else its catalogue words.
SLOT_KINDS = (("door", lx.DOOR_SYNONYMS), ("room", lx.ROOM_SYNONYMS), ("obj", lx.object_table()))
# One alternation over every phrase, longest first, so "dining table" is an object and not a
# "dining" room, and "front door" is a door.
_PHRASES = sorted({(w, kind) for kind, table in SLOT_KINDS for ws in table.values() for w in ws},
                  key=lambda p: (-len(p[0]), [k for k, _ in SLOT_KINDS].index(p[1])))
_KIND_OF: dict[str, str] = {}
for _w, _k in _PHRASES:
    _KIND_OF.setdefault(_w, _k)
SLOT_RE = re.compile(r"\b(" + "|".join(re.escape(w) for w, _ in _PHRASES) + r")s?\b")
# A colour or material word just before an object's name ("the white couch"): dropped from the
# pattern and counted, since the realiser says it only where it is true of the object.
ADJ_RE = re.compile(r"\b(" + "|".join(re.escape(w) for w in sorted(lx.ADJECTIVES)) + r") (?=("
                    + "|".join(re.escape(w) for w, k in _PHRASES if k == "obj") + r")s?\b)")
# A size word just before a room's name ("the large bedroom"): dropped and counted likewise.
SIZE_RE = re.compile(r"\b(" + "|".join(w for ws in lx.SIZE_SYNONYMS.values() for w in ws) + r") (?=("
                     + "|".join(re.escape(w) for w, k in _PHRASES if k == "room") + r")s?\b)")
STEPS_RE = re.compile(r"\b(two|three|four|five|six|[2-6]) steps\b")
DIR_RE = re.compile(r"\b(left|right)\b")
SEPARATORS = frozenset({".", ",", ";", "!", "?", "and", "then"})


def abstract(text: str) -> tuple[str, Counter]:
    """The instruction with every slot phrase replaced by its slot, and the phrases it named."""
    s = " ".join(split_words(text))
    named: Counter = Counter()

    def slot(m: re.Match) -> str:
        word = m.group(1)
        named[(_KIND_OF[word], word)] += 1
        return "{" + _KIND_OF[word] + "}"

    def adjective(m: re.Match) -> str:
        named[("adj", m.group(1))] += 1
        return ""

    def size(m: re.Match) -> str:
        named[("size", m.group(1))] += 1
        return ""

    s = ADJ_RE.sub(adjective, s)
    s = SIZE_RE.sub(size, s)
    s = SLOT_RE.sub(slot, s)
    s = STEPS_RE.sub("{steps} steps", s)
    s = DIR_RE.sub("{dir}", s)
    return s, named


def clauses(abstracted: str) -> tuple[list[list[str]], list[str]]:
    """Clauses (token lists) and the separators between them ("," "and" ", then" ".")."""
    out, seps, cur, sep = [], [], [], []
    for tok in abstracted.split():
        if tok in SEPARATORS:
            sep.append(tok)
            continue
        if sep:
            if cur:
                out.append(cur)
                seps.append(" ".join(sep))
            cur, sep = [], []
        cur.append(tok)
    if cur:
        out.append(cur)
    return out, seps[: max(0, len(out) - 1)]


def roles_of(tokens: list[str]) -> dict[str, str] | None:
    """Slot -> role of a clause's slots; None when a slot has no cue or a kind appears twice."""
    roles: dict[str, str] = {}
    for i, tok in enumerate(tokens):
        if not (tok.startswith("{") and tok.endswith("}")):
            continue
        kind = tok[1:-1]
        if kind in roles:
            return None
        role = "count" if kind == "steps" else lx.slot_role(kind, tokens[:i])
        if role is None:
            return None
        roles[kind] = role
    return roles


SUBORDINATORS = frozenset({"once", "when", "after", "before", "until", "then"})
""""once in, turn left": a clause that starts from where an earlier one left the follower is
true only after that one; kept only when it names the place (a room, object or door)."""


def event_kind(tokens: list[str], roles: dict[str, str]) -> str | None:
    """Which kind of event a clause describes (``lexicon.EVENT_ROLES``), or None."""
    words = set(tokens)
    if words & SUBORDINATORS and not set(roles) - {"dir", "steps"}:
        return None
    if words & lx.STOP_VERBS:
        kind = "stop"
    elif roles.get("dir") == "turn":
        kind = "turn"
    elif "around" in words and words & {"turn", "turning"} and not roles:
        kind = "around"
    elif roles.get("obj") == "pass":
        kind = "pass"
    elif roles.get("door") == "through":
        kind = "door"
    elif roles.get("room") == "onto":
        kind = "outside"
    elif roles.get("room") == "exit":
        kind = "exit"
    elif roles.get("room") == "enter":
        kind = "enter"
    elif roles.get("room") == "along" and len(roles) == 1:
        kind = "along"
    elif roles.get("obj") == "approach":
        kind = "approach"
    elif words & {"straight", "forward", "forwards", "ahead"}:
        kind = "straight"
    else:
        return None
    allowed = lx.EVENT_ROLES[kind]
    if any(role not in allowed.get(slot, ()) for slot, role in roles.items()):
        return None
    return kind


def mine(instructions: list[str]) -> dict:
    seen: dict[str, set[int]] = {}
    joins: Counter = Counter()
    per_instruction: Counter = Counter()
    named: Counter = Counter()
    first_words: Counter = Counter()
    for n, text in enumerate(instructions):
        abstracted, words = abstract(text)
        named.update(words)
        parts, seps = clauses(abstracted)
        per_instruction[len(parts)] += 1
        joins.update(seps)
        for toks in parts:
            first_words[toks[0]] += 1
            if MIN_PATTERN_WORDS <= len(toks) <= MAX_PATTERN_WORDS and all(t in lx.FRAME_WORDS or t.startswith("{") for t in toks):
                seen.setdefault(" ".join(toks), set()).add(n)
    patterns: dict[str, list] = {k: [] for k in lx.EVENT_ROLES}
    for text, where in seen.items():
        # "{room} room" is a room word the lexicon lacks ("the exercise room"), not a pattern;
        # a bare "outside" ("wait outside") is true only outdoors (lexicon.OUTDOOR_PATTERNS say it),
        # a bare "inside" ("stop just inside") only by a doorway; "the room with the {obj}" names a
        # room by what is in it, not an object passed
        if (len(where) < MIN_COUNT or "{room} room" in text or "room with" in text
                or re.search(r"\b(inside|outside)\b(?! the \{)", text)):
            continue
        toks = text.split()
        roles = roles_of(toks)
        kind = event_kind(toks, roles) if roles is not None else None
        if kind is not None:
            patterns[kind].append({"text": text, "count": len(where), "roles": roles})
    for k in patterns:
        patterns[k].sort(key=lambda p: (-p["count"], p["text"]))

    def synonyms(kind: str, table: dict[str, tuple[str, ...]]) -> dict[str, list]:
        # Every synonym keeps a count of at least one, so that each can be drawn.
        return {key: [[w, max(1, named[(kind, w)])] for w in ws] for key, ws in table.items()}

    def adjectives(table: dict[str, tuple[str, ...]]) -> dict[str, list]:
        return {key: [[w, max(1, named[("adj", w)])] for w in ws] for key, ws in table.items()}

    said = sum(c for (kind, _), c in named.items() if kind == "adj")
    objects = sum(c for (kind, _), c in named.items() if kind == "obj")
    sized = sum(c for (kind, _), c in named.items() if kind == "size")
    rooms = sum(c for (kind, _), c in named.items() if kind == "room")
    return {
        "min_count": MIN_COUNT,
        "instructions": len(instructions),
        "patterns": patterns,
        # ". ." and "and and" are slips, not connectives.
        "joins": sorted(([j, c] for j, c in joins.items() if c >= MIN_COUNT and len(set(j.split())) == len(j.split())),
                        key=lambda x: (-x[1], x[0])),
        "clauses_per_instruction": sorted([k, c] for k, c in per_instruction.items()),
        "synonyms": {"room": synonyms("room", lx.ROOM_SYNONYMS), "obj": synonyms("obj", lx.object_table()),
                     "door": synonyms("door", lx.DOOR_SYNONYMS)},
        # How often an object's name has a colour or material word, and each word's count.
        "adjectives": {"rate": said / objects if objects else 0.0, "colour": adjectives(lx.COLOUR_SYNONYMS),
                       "material": adjectives(lx.MATERIAL_SYNONYMS)},
        # How often a room's name has a size word ("the large bedroom"), and each word's count.
        "room_sizes": {"rate": sized / rooms if rooms else 0.0,
                       "size": {key: [[w, max(1, named[("size", w)])] for w in ws] for key, ws in lx.SIZE_SYNONYMS.items()}},
        "clause_first_words": [[w, c] for w, c in first_words.most_common(40) if not w.startswith("{")],
    }


def reference(train: list[str], val_unseen: list[list[str]], seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    sizes = {}
    for n in SIZES:
        runs = [tm.diversity([train[i] for i in rng.choice(len(train), n, replace=False)]) for _ in range(SUBSETS)]
        sizes[str(n)] = {k: float(np.mean([r[k] for r in runs])) for k in runs[0]}
    sizes[str(len(train))] = tm.diversity(train)
    unigrams = tm.ngram_counts(train, 1)
    bigrams = tm.ngram_counts(train, 2)
    kept = {g: c for g, c in bigrams.items() if c >= 2}
    # One annotator against the other two, for each of the three: R2R's own agreement.
    hyps, refs = [], []
    for ins in val_unseen:
        for k in range(len(ins)):
            hyps.append(ins[k])
            refs.append(ins[:k] + ins[k + 1:])
    common = Counter(train).most_common(1)[0][0]
    return {
        "sizes": sizes,
        "mean_words": float(np.mean([len(t.split()) for t in train])),
        "unigrams": {g[0]: c for g, c in sorted(unigrams.items(), key=lambda kv: (-kv[1], kv[0]))},
        "bigrams": {" ".join(g): c for g, c in sorted(kept.items(), key=lambda kv: (-kv[1], kv[0]))},
        "bigram_total": int(sum(bigrams.values())),
        "human_val_unseen": tm.caption_scores(hyps, refs),
        "most_common_train_instruction_val_unseen": tm.caption_scores([common] * len(val_unseen), val_unseen),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--r2r", type=Path, default=REPO.parent / "shared" / "data" / "r2r")
    args = ap.parse_args()
    files = {s: args.r2r / f"R2R_{s}.json" for s in ("train", "val_unseen")}
    data = {s: json.loads(f.read_text()) for s, f in files.items()}
    train = [t for e in data["train"] for t in e["instructions"]]
    val = [list(e["instructions"]) for e in data["val_unseen"]]
    source = {s: {"file": f"R2R_{s}.json", "sha256": hashlib.sha256(f.read_bytes()).hexdigest()} for s, f in files.items()}
    OUT.mkdir(parents=True, exist_ok=True)
    phrases = {"source": source["train"], **mine(train)}
    (OUT / "r2r_phrases.json").write_text(json.dumps(phrases, indent=1) + "\n")
    ref = {"source": source, **reference(train, val)}
    (OUT / "r2r_reference.json").write_text(json.dumps(ref, separators=(",", ":")) + "\n")
    kept = sum(len(v) for v in phrases["patterns"].values())
    print(f"{kept} patterns from {len(train)} instructions; reference at sizes {list(ref['sizes'])}")


if __name__ == "__main__":
    main()
