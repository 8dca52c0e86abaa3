"""Phonetic matching: the grammar phrase whose phones are closest to a transcript (bpy-free).

Whisper, trained on real speech, writes what synthetic or accented speech sounds like to it
("Select Carrick Tattoo" for "select character two"). Compared as phones instead of letters,
that transcript is still close to the phrase that was said, and far from everything else.
:class:`PhoneticMatcher` turns each word into ARPAbet phones (CMUdict, the one pocketsphinx's
wheel ships as ``cmudict-en-us.dict``; a small letter-to-sound rule set for words it lacks),
and measures a weighted Levenshtein distance between phone strings: substituting a vowel for
another vowel, or a consonant for one of the same manner (stop, fricative, nasal...), costs
less than an unrelated substitution, an insertion or a deletion. The distance is divided by the
longer phone string's length, so 0 = the same phones and ~1 = unrelated.
"""
from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path
from typing import Iterable

_VOWELS = frozenset("AA AE AH AO AW AY EH ER EY IH IY OW OY UH UW".split())
#: consonant classes (manner of articulation); a substitution inside one class is cheap
_CLASSES = [frozenset("P B T D K G".split()), frozenset("F V TH DH S Z SH ZH HH".split()),
            frozenset("CH JH".split()), frozenset("M N NG".split()), frozenset("L R W Y".split())]
SUB_VOWEL = 0.4      # vowel <-> vowel (reduced vowels, accents)
SUB_CLASS = 0.6      # consonant <-> consonant of the same manner
INDEL = 1.0

_DIGITS = {"0": "zero", "1": "one", "2": "two", "3": "three", "4": "four", "5": "five",
           "6": "six", "7": "seven", "8": "eight", "9": "nine"}

#: letter-to-sound fallback, longest grapheme first: rough, but a word CMUdict lacks is rare
#: in Whisper's output, and a rough spelling of it is still near its true phones
_LTS = [("tion", "SH AH N"), ("ough", "AO"), ("igh", "AY"), ("sch", "S K"), ("tch", "CH"),
        ("ph", "F"), ("sh", "SH"), ("ch", "CH"), ("th", "TH"), ("ng", "NG"), ("ck", "K"),
        ("qu", "K W"), ("ee", "IY"), ("ea", "IY"), ("oo", "UW"), ("ou", "AW"), ("ow", "OW"),
        ("ai", "EY"), ("ay", "EY"), ("oi", "OY"), ("oy", "OY"), ("au", "AO"), ("aw", "AO"),
        ("er", "ER"), ("ir", "ER"), ("ur", "ER"), ("ar", "AA R"), ("or", "AO R"),
        ("a", "AE"), ("b", "B"), ("c", "K"), ("d", "D"), ("e", "EH"), ("f", "F"), ("g", "G"),
        ("h", "HH"), ("i", "IH"), ("j", "JH"), ("k", "K"), ("l", "L"), ("m", "M"), ("n", "N"),
        ("o", "AA"), ("p", "P"), ("q", "K"), ("r", "R"), ("s", "S"), ("t", "T"), ("u", "AH"),
        ("v", "V"), ("w", "W"), ("x", "K S"), ("y", "Y"), ("z", "Z")]


def _strip_stress(phones: str) -> list[str]:
    return [re.sub(r"\d", "", p) for p in phones.split()]


@lru_cache(maxsize=4)
def cmudict_pronunciations(path: str) -> dict[str, list[str]]:
    """word -> every pronunciation in a CMUdict-format file (phone strings with stress marks,
    ``#`` comments dropped), read once per path."""
    table: dict[str, list[str]] = {}
    with open(path, encoding="utf-8") as f:
        for line in f:
            parts = line.split()
            if len(parts) < 2:
                continue
            word = re.sub(r"\(\d+\)$", "", parts[0])
            table.setdefault(word, []).append(" ".join(p for p in parts[1:] if not p.startswith("#")))
    return table


@lru_cache(maxsize=4)
def read_cmudict(path: str) -> dict[str, list[str]]:
    """word -> its first pronunciation's phones (stress marks dropped), read once per path."""
    return {word: _strip_stress(prons[0]) for word, prons in cmudict_pronunciations(path).items()}


def default_dict_path() -> str | None:
    """pocketsphinx's bundled ``cmudict-en-us.dict``, when pocketsphinx is installed."""
    try:
        import pocketsphinx  # optional: only its dictionary file is used here
    except ImportError:
        return None
    path = Path(pocketsphinx.get_model_path()) / "en-us" / "cmudict-en-us.dict"
    return str(path) if path.is_file() else None


def letter_to_sound(word: str) -> list[str]:
    """Rough ARPAbet for a word CMUdict lacks (rules in ``_LTS``; doubled letters once)."""
    w = re.sub(r"(.)\1", r"\1", re.sub(r"[^a-z]", "", word.lower()))
    if w.endswith("e") and len(w) > 3:
        w = w[:-1]                       # silent final e
    out, i = [], 0
    while i < len(w):
        for graph, phones in _LTS:
            if w.startswith(graph, i):
                out += phones.split()
                i += len(graph)
                break
        else:
            i += 1
    return out


def _sub_cost(a: str, b: str) -> float:
    if a == b:
        return 0.0
    if a in _VOWELS and b in _VOWELS:
        return SUB_VOWEL
    if any(a in c and b in c for c in _CLASSES):
        return SUB_CLASS
    return 1.0


def phone_distance(a: list[str], b: list[str]) -> float:
    """Weighted Levenshtein distance of two phone strings / the longer one's length (0..1)."""
    if not a or not b:
        return 1.0 if (a or b) else 0.0
    prev = [j * INDEL for j in range(len(b) + 1)]
    for i, pa in enumerate(a, 1):
        cur = [i * INDEL] + [0.0] * len(b)
        for j, pb in enumerate(b, 1):
            cur[j] = min(prev[j] + INDEL, cur[j - 1] + INDEL, prev[j - 1] + _sub_cost(pa, pb))
        prev = cur
    return prev[-1] / max(len(a), len(b))


class PhoneticMatcher:
    """Closest grammar phrase to a transcript by phone distance.

    ``pron``: word -> phones (default: pocketsphinx's CMUdict); ``extra``: more words (e.g.
    the grammar's own pronunciations or a G2P's), consulted first.
    """

    def __init__(self, dict_path: str | None = None, extra: dict[str, list[str]] | None = None):
        path = dict_path or default_dict_path()
        self.pron: dict[str, list[str]] = dict(read_cmudict(path)) if path else {}
        for word, phones in (extra or {}).items():
            self.pron[word] = list(phones)
        self._phrase_cache: dict[str, list[str]] = {}

    def word_phones(self, word: str) -> list[str]:
        """Phones of one lower-case word (digits are read as number words)."""
        word = _DIGITS.get(word, word)
        if word in self.pron:
            return self.pron[word]
        if "-" in word:
            return [p for part in word.split("-") for p in self.word_phones(part)]
        return letter_to_sound(word)

    def phones(self, text: str) -> list[str]:
        """Phones of a text: lower-cased, punctuation removed (hyphens split words)."""
        words = re.findall(r"[a-z0-9']+", text.lower().replace("-", " "))
        return [p for w in words for p in self.word_phones(w.strip("'"))]

    def _phrase_phones(self, phrase: str) -> list[str]:
        if phrase not in self._phrase_cache:
            self._phrase_cache[phrase] = self.phones(phrase)
        return self._phrase_cache[phrase]

    def ranked(self, text: str, phrases: Iterable[str]) -> list[tuple[str, float]]:
        """Every phrase with its distance to ``text``, closest first."""
        heard = self.phones(text)
        scored = [(p, phone_distance(heard, self._phrase_phones(p))) for p in phrases]
        return sorted(scored, key=lambda item: (item[1], item[0]))

    def match(self, text: str, phrases: Iterable[str]) -> tuple[str, float]:
        """(closest phrase, its normalized distance); ("", 1.0) when there is nothing to match."""
        ranked = self.ranked(text, phrases)
        return ranked[0] if ranked and self.phones(text) else ("", 1.0)
