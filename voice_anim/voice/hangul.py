"""A small rule-based Hangul G2P: Korean words -> approximate ARPAbet pronunciations.

pocketsphinx ships only an English acoustic model. Command-and-control recognizers for
low-resource languages often borrow another language's phone set: each Korean word gets
pronunciations in CMU/ARPAbet phones that approximate its Korean sound, and the English
model recognizes the Korean command grammar (``make_recognizer("pocketsphinx", "ko")``).

The rules work for any Hangul word (grammar phrases, garbage words, object names and clip
keywords joined at run time):

* syllables are decomposed into initial / medial / final jamo by Unicode arithmetic
  (``0xAC00 + (initial * 21 + medial) * 28 + final``);
* initials, medials and finals map to ARPAbet (tables below); the lenis stops ㄱ ㄷ ㅂ ㅈ are
  voiceless word-initially and voiced between voiced sounds;
* basic sound rules: liaison (a final before an initial ㅇ moves over: 걸어 -> 거러),
  ㅎ aspiration / deletion, nasalisation (목노 -> 몽노), ㄴ+ㄹ -> ㄹㄹ, tensing after an
  obstruent final (a lenis initial is voiceless there), 7-final neutralisation
  (ㅅ ㅈ ㅊ ㅌ ㅎ ㄷ -> T, ㅋ ㄲ -> K, ㅍ -> P);
* ㅎ between voiced sounds is weakened to nothing (천천히 -> 천처니, 전화 -> 저놔);
* a second variant uses the other choice where ARPAbet has two plausible phones
  (ㅓ AH/AO, ㄹ R/L, ㅡ UH/IH, ㅚ W EH/W EY, lenis voiced/voiceless, ㅎ kept between
  voiced sounds). With one variant per word many Korean commands go unrecognized
  (docs/tuning.md, G2P_VARIANTS).

Digits are read as Sino-Korean numbers (2 -> 이). Characters that are neither Hangul nor
digits make :func:`pronounce` return [] (the caller can try an English dictionary).
"""
from __future__ import annotations

import itertools

_S_BASE, _S_END = 0xAC00, 0xD7A3
_N_MEDIAL, _N_FINAL = 21, 28

INITIALS = "ㄱㄲㄴㄷㄸㄹㅁㅂㅃㅅㅆㅇㅈㅉㅊㅋㅌㅍㅎ"
MEDIALS = "ㅏㅐㅑㅒㅓㅔㅕㅖㅗㅘㅙㅚㅛㅜㅝㅞㅟㅠㅡㅢㅣ"
FINALS = ["", "ㄱ", "ㄲ", "ㄳ", "ㄴ", "ㄵ", "ㄶ", "ㄷ", "ㄹ", "ㄺ", "ㄻ", "ㄼ", "ㄽ", "ㄾ", "ㄿ",
          "ㅀ", "ㅁ", "ㅂ", "ㅄ", "ㅅ", "ㅆ", "ㅇ", "ㅈ", "ㅊ", "ㅋ", "ㅌ", "ㅍ", "ㅎ"]

#: medial -> (primary, alternative) ARPAbet
VOWELS = {
    "ㅏ": ("AA", "AA"), "ㅐ": ("EH", "EH"), "ㅑ": ("Y AA", "Y AA"), "ㅒ": ("Y EH", "Y EH"),
    "ㅓ": ("AH", "AO"), "ㅔ": ("EH", "EH"), "ㅕ": ("Y AH", "Y AO"), "ㅖ": ("Y EH", "Y EH"),
    "ㅗ": ("OW", "OW"), "ㅘ": ("W AA", "W AA"), "ㅙ": ("W EH", "W EH"), "ㅚ": ("W EH", "W EY"),
    "ㅛ": ("Y OW", "Y OW"), "ㅜ": ("UW", "UW"), "ㅝ": ("W AH", "W AO"), "ㅞ": ("W EH", "W EH"),
    "ㅟ": ("W IY", "W IY"), "ㅠ": ("Y UW", "Y UW"), "ㅡ": ("UH", "IH"), "ㅢ": ("UH IY", "IY"),
    "ㅣ": ("IY", "IY"),
}
#: initial consonant -> (word-initial or after a voiceless sound, between voiced sounds);
#: each a (primary, alternative) pair
INITIAL_PHONES = {
    "ㄱ": (("K", "G"), ("G", "K")), "ㄲ": (("K", "K"), ("K", "K")), "ㅋ": (("K", "K"), ("K", "K")),
    "ㄷ": (("T", "D"), ("D", "T")), "ㄸ": (("T", "T"), ("T", "T")), "ㅌ": (("T", "T"), ("T", "T")),
    "ㅂ": (("P", "B"), ("B", "P")), "ㅃ": (("P", "P"), ("P", "P")), "ㅍ": (("P", "P"), ("P", "P")),
    "ㅈ": (("CH", "JH"), ("JH", "CH")), "ㅉ": (("JH", "CH"), ("JH", "CH")),
    "ㅊ": (("CH", "CH"), ("CH", "CH")),
    "ㅅ": (("S", "S"), ("S", "S")), "ㅆ": (("S", "S"), ("S", "S")),
    "ㅎ": (("HH", "HH"), ("", "HH")), "ㅁ": (("M", "M"), ("M", "M")), "ㄴ": (("N", "N"), ("N", "N")),
    "ㄹ": (("R", "L"), ("R", "L")), "ㅇ": (("", ""), ("", "")),
}
#: final (after neutralisation) -> ARPAbet coda
FINAL_PHONES = {"ㄱ": "K", "ㄴ": "N", "ㄷ": "T", "ㄹ": "L", "ㅁ": "M", "ㅂ": "P", "ㅇ": "NG"}
#: a final's sound as a coda (7 representative finals); a cluster keeps its sounding member
_NEUTRAL = {"ㄱ": "ㄱ", "ㄲ": "ㄱ", "ㅋ": "ㄱ", "ㄳ": "ㄱ", "ㄺ": "ㄱ", "ㄴ": "ㄴ", "ㄵ": "ㄴ",
            "ㄶ": "ㄴ", "ㄷ": "ㄷ", "ㅅ": "ㄷ", "ㅆ": "ㄷ", "ㅈ": "ㄷ", "ㅊ": "ㄷ", "ㅌ": "ㄷ",
            "ㅎ": "ㄷ", "ㄹ": "ㄹ", "ㄼ": "ㄹ", "ㄽ": "ㄹ", "ㄾ": "ㄹ", "ㅀ": "ㄹ", "ㄻ": "ㅁ",
            "ㅁ": "ㅁ", "ㅂ": "ㅂ", "ㅍ": "ㅂ", "ㄿ": "ㅂ", "ㅄ": "ㅂ", "ㅇ": "ㅇ"}
#: liaison: a final before an initial ㅇ -> (what stays as the coda, what moves over)
_LIAISON = {"ㄳ": ("ㄱ", "ㅆ"), "ㄵ": ("ㄴ", "ㅈ"), "ㄶ": ("ㄴ", ""), "ㄺ": ("ㄹ", "ㄱ"),
            "ㄻ": ("ㄹ", "ㅁ"), "ㄼ": ("ㄹ", "ㅂ"), "ㄽ": ("ㄹ", "ㅆ"), "ㄾ": ("ㄹ", "ㅌ"),
            "ㄿ": ("ㄹ", "ㅍ"), "ㅀ": ("ㄹ", ""), "ㅄ": ("ㅂ", "ㅆ"), "ㅎ": ("", ""), "ㅇ": ("ㅇ", "")}
_ASPIRATE = {"ㄱ": "ㅋ", "ㄷ": "ㅌ", "ㅂ": "ㅍ", "ㅈ": "ㅊ"}
_TENSE = {"ㄱ": "ㄲ", "ㄷ": "ㄸ", "ㅂ": "ㅃ", "ㅅ": "ㅆ", "ㅈ": "ㅉ"}
_NASAL = {"ㄱ": "ㅇ", "ㄷ": "ㄴ", "ㅂ": "ㅁ"}
#: Sino-Korean digits (how "2" in "Cube.002" -> "cube 2" is read)
DIGITS = ["영", "일", "이", "삼", "사", "오", "육", "칠", "팔", "구"]


def is_hangul(text: str) -> bool:
    """True when ``text`` contains at least one precomposed Hangul syllable."""
    return any(_S_BASE <= ord(c) <= _S_END for c in text)


def decompose(syllable: str) -> tuple[str, str, str]:
    """One precomposed syllable -> (initial, medial, final jamo; final "" when none)."""
    code = ord(syllable) - _S_BASE
    if not 0 <= code <= _S_END - _S_BASE:
        raise ValueError(f"{syllable!r} is not a precomposed Hangul syllable")
    initial, rest = divmod(code, _N_MEDIAL * _N_FINAL)
    medial, final = divmod(rest, _N_FINAL)
    return INITIALS[initial], MEDIALS[medial], FINALS[final]


def _surface(word: str) -> list[list[str]] | None:
    """Jamo of ``word`` after the sound rules: [[initial, medial, coda], ...], or None."""
    text = "".join(DIGITS[int(c)] if c.isdigit() and c.isascii() else c for c in word)
    if not text or not all(_S_BASE <= ord(c) <= _S_END for c in text):
        return None
    syl = [list(decompose(c)) for c in text]
    for a, b in itertools.pairwise(syl):
        fin, nxt = a[2], b[0]
        if not fin:
            continue
        if nxt == "ㅇ":                                  # liaison
            if fin in _LIAISON:
                a[2], b[0] = _LIAISON[fin]
                b[0] = b[0] or "ㅇ"
            else:
                a[2], b[0] = "", fin
            continue
        if fin in ("ㅎ", "ㄶ", "ㅀ") and nxt in _ASPIRATE:  # 좋다 -> 조타
            a[2], b[0] = {"ㅎ": "", "ㄶ": "ㄴ", "ㅀ": "ㄹ"}[fin], _ASPIRATE[nxt]
            continue
        if nxt == "ㅎ" and _NEUTRAL.get(fin) in _ASPIRATE:  # 축하 -> 추카
            a[2], b[0] = "", _ASPIRATE[_NEUTRAL[fin]]
            continue
        coda = _NEUTRAL.get(fin, fin)
        if coda in _NASAL and nxt in ("ㄴ", "ㅁ"):         # 목노 -> 몽노
            coda = _NASAL[coda]
        elif coda in _NASAL and nxt == "ㄹ":               # 국립 -> 궁닙
            coda, b[0] = _NASAL[coda], "ㄴ"
        elif coda in ("ㅁ", "ㅇ") and nxt == "ㄹ":          # 음력 -> 음녁
            b[0] = "ㄴ"
        elif coda == "ㄴ" and nxt == "ㄹ":                 # 신라 -> 실라
            coda = "ㄹ"
        elif coda == "ㄹ" and nxt == "ㄴ":                 # 설날 -> 설랄
            b[0] = "ㄹ"
        elif coda in _NASAL and nxt in _TENSE:             # tensing: 목표 / 학교 -> 학꾜
            b[0] = _TENSE[nxt]
        a[2] = coda
    for s in syl:
        s[2] = _NEUTRAL.get(s[2], s[2]) if s[2] else ""
    return syl


def _phones(syl: list[list[str]], vowel_alt: int, cons_alt: int) -> str:
    out: list[str] = []
    voiced_before = False                 # the previous sound was a vowel, nasal or liquid
    for i, (ini, med, coda) in enumerate(syl):
        if ini == "ㄹ" and i > 0 and syl[i - 1][2] == "ㄹ":
            ph = "L"                       # ㄹㄹ is a lateral [ll]
        else:
            ph = INITIAL_PHONES[ini][1 if voiced_before else 0][cons_alt]
        if ph:
            out.append(ph)
        out += VOWELS[med][vowel_alt].split()
        if coda:
            out.append(FINAL_PHONES[coda])
        voiced_before = coda in ("", "ㄴ", "ㄹ", "ㅁ", "ㅇ")
    return " ".join(out)


def pronounce(word: str, variants: int = 2) -> list[str]:
    """Up to ``variants`` ARPAbet pronunciations of a Hangul word (first = primary), [] when
    the word has characters the G2P cannot read (Latin letters, symbols)."""
    syl = _surface(word)
    if syl is None:
        return []
    out: list[str] = []
    for vowel_alt, cons_alt in _VARIANTS[:max(1, variants)]:
        p = _phones(syl, vowel_alt, cons_alt)
        if p and p not in out:
            out.append(p)
    return out


#: (vowel choice, consonant choice) of each variant: primary, all others, then mixed
_VARIANTS = [(0, 0), (1, 1), (0, 1), (1, 0)]



def syllables(initials: str = "ㄱㄴㄷㄹㅁㅂㅅㅇㅈㅊㅋㅌㅍㅎ", medials: str = "ㅏㅓㅗㅜㅡㅣㅐ",
              finals: tuple[str, ...] = ("",)) -> list[str]:
    """Every syllable of these jamo (a syllable-level filler vocabulary for garbage models)."""
    out = []
    for i in initials:
        for m in medials:
            for f in finals:
                out.append(chr(_S_BASE + (INITIALS.index(i) * _N_MEDIAL + MEDIALS.index(m)) * _N_FINAL
                               + FINALS.index(f)))
    return out
