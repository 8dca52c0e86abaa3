"""The rule-based Hangul G2P (voice_anim/hangul.py): jamo decomposition, sound rules, ARPAbet."""
from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from voice_anim.voice import hangul
from voice_anim.voice.grammar import load_grammar

#: the en-us acoustic model's phone set (pocketsphinx wheel)
ARPABET = set("AA AE AH AO AW AY B CH D DH EH ER EY F G HH IH IY JH K L M N NG OW OY P R S SH "
              "T TH UH UW V W Y Z ZH".split())


def test_decompose():
    assert hangul.decompose("가") == ("ㄱ", "ㅏ", "")
    assert hangul.decompose("한") == ("ㅎ", "ㅏ", "ㄴ")
    assert hangul.decompose("뛰") == ("ㄸ", "ㅟ", "")
    assert hangul.decompose("닭") == ("ㄷ", "ㅏ", "ㄺ")
    assert hangul.decompose("힣") == ("ㅎ", "ㅣ", "ㅎ")
    with pytest.raises(ValueError):
        hangul.decompose("a")


def test_primary_pronunciations():
    first = {w: hangul.pronounce(w)[0] for w in ("멈춰", "점프", "취소", "장애물", "선택", "왼쪽")}
    assert first == {"멈춰": "M AH M CH W AH", "점프": "CH AH M P UH", "취소": "CH W IY S OW",
                     "장애물": "CH AA NG EH M UW L", "선택": "S AH N T EH K",
                     "왼쪽": "W EH N JH OW K"}


def test_we_vowel_variants():
    # ㅚ is [we] in Seoul Korean; English EH and EY both approximate its [e]
    assert hangul.pronounce("왼쪽") == ["W EH N JH OW K", "W EY N CH OW K"]


def test_liaison_moves_the_final_over():
    assert hangul.pronounce("걸어")[0] == "K AH R AH"         # 거러, not 걸 어
    assert hangul.pronounce("돌아")[0] == "T OW R AA"
    assert hangul.pronounce("읽어")[0] == "IY L G AH"          # cluster: ㄹ stays, ㄱ moves
    assert hangul.pronounce("좋아")[0] == "CH OW AA"           # ㅎ before ㅇ is silent
    assert hangul.pronounce("강아지")[0].startswith("K AA NG AA")   # ㅇ final stays NG


def test_sound_rules():
    assert hangul.pronounce("좋다")[0] == "CH OW T AA"          # ㅎ + ㄷ -> ㅌ
    assert hangul.pronounce("신라")[0] == "S IY L L AA"         # ㄴ + ㄹ -> ㄹㄹ
    assert hangul.pronounce("목노")[0] == "M OW NG N OW"        # nasalisation
    assert hangul.pronounce("학교")[0] == "HH AA K K Y OW"      # tensing: voiceless after K
    # lenis stops: voiceless word-initially, voiced between voiced sounds
    assert hangul.pronounce("가구")[0] == "K AA G UW"
    assert hangul.pronounce("빨리")[0] == "P AA L L IY"
    # ㅎ weakened between voiced sounds (the variant keeps it), kept word-initially
    assert hangul.pronounce("천천히") == ["CH AH N CH AH N IY", "CH AO N CH AO N HH IY"]
    assert hangul.pronounce("하나")[0] == "HH AA N AA"


def test_variants_and_digits():
    prons = hangul.pronounce("걸어")
    assert prons == ["K AH R AH", "G AO L AO"]
    assert len(hangul.pronounce("걸어", variants=1)) == 1
    assert hangul.pronounce("2") == hangul.pronounce("이")
    assert hangul.pronounce("cube") == [] and hangul.pronounce("") == []
    assert hangul.is_hangul("점프") and not hangul.is_hangul("jump")


def test_syllables():
    syl = hangul.syllables("ㄱㄴ", "ㅏㅓ", ("", "ㄴ"))
    assert syl == ["가", "간", "거", "건", "나", "난", "너", "넌"]


def test_every_grammar_word_is_pronounced():
    g = load_grammar("ko")
    for w in g.words() | set(g.garbage()):
        prons = hangul.pronounce(w)
        assert prons, w
        for p in prons:
            assert set(p.split()) <= ARPABET, (w, p)


@settings(max_examples=150, deadline=None)
@given(st.text(alphabet=st.characters(min_codepoint=0xAC00, max_codepoint=0xD7A3), min_size=1,
               max_size=5))
def test_any_hangul_word(word):
    prons = hangul.pronounce(word)
    assert 1 <= len(prons) <= 2
    for p in prons:
        phones = p.split()
        assert phones and set(phones) <= ARPABET
