"""Grammar files and the command parser (no audio, no bpy)."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from devtools.paths import ROOT
from voice_anim.errors import SpeechError
from voice_anim.voice.grammar import GRAMMARS_DIR, available_languages, load_grammar, spoken_form

EN_REQUIRED = {
    "walk": {"action": "walk"},
    "run": {"action": "run"},
    "stop": {"action": "stop"},
    "turn left": {"action": "turn", "direction": "left"},
    "turn right": {"action": "turn", "direction": "right"},
    "turn around": {"action": "turn", "direction": "around"},
    "go to the target": {"action": "go_to", "target": "target"},
    "add an obstacle": {"action": "add_obstacle"},
    "remove obstacle": {"action": "remove_obstacle"},
    "select character one": {"action": "select", "character": 1},
    "select character two": {"action": "select", "character": 2},
    "select character three": {"action": "select", "character": 3},
    "select all": {"action": "select", "character": "all"},
    "follow character one": {"action": "follow", "character": 1},
    "faster": {"action": "faster"},
    "slower": {"action": "slower"},
    "jump": {"action": "play", "clip": "jump"},
    "kick": {"action": "play", "clip": "kick"},
    "dance": {"action": "play", "clip": "dance"},
    "wave": {"action": "play", "clip": "wave"},
    "undo": {"action": "undo"},
}
KO_REQUIRED = {
    "걸어": {"action": "walk"},
    "뛰어": {"action": "run"},
    "멈춰": {"action": "stop"},
    "왼쪽 돌아": {"action": "turn", "direction": "left"},
    "오른쪽 돌아": {"action": "turn", "direction": "right"},
    "목표로 가": {"action": "go_to", "target": "target"},
    "장애물 추가": {"action": "add_obstacle"},
    "캐릭터 둘 선택": {"action": "select", "character": 2},
    "점프": {"action": "play", "clip": "jump"},
    "발차기": {"action": "play", "clip": "kick"},
    "빨리": {"action": "faster"},
    "천천히": {"action": "slower"},
    "취소": {"action": "undo"},
    "실행 취소": {"action": "undo"},     # Blender's Korean label of Undo
}
ACTIONS = {"walk", "run", "stop", "faster", "slower", "undo", "add_obstacle", "remove_obstacle",
           "turn", "go_to", "follow", "select", "play"}


@pytest.fixture(scope="module")
def en():
    return load_grammar("en")


@pytest.fixture(scope="module")
def ko():
    return load_grammar("ko")


def test_languages_and_location():
    assert GRAMMARS_DIR == ROOT / "grammars"
    assert {"en", "ko"} <= set(available_languages())


@pytest.mark.parametrize("text,command", EN_REQUIRED.items())
def test_english_required_phrases(en, text, command):
    assert en.parse(text) == command
    assert text in en.phrases()


@pytest.mark.parametrize("text,command", KO_REQUIRED.items())
def test_korean_required_phrases(ko, text, command):
    assert ko.parse(text) == command
    assert text in ko.phrases()


def test_korean_numbers(ko):
    for word, n in (("하나", 1), ("둘", 2), ("셋", 3), ("일", 1), ("이", 2), ("삼", 3)):
        assert ko.parse(f"캐릭터 {word} 선택") == {"action": "select", "character": n}
        assert ko.parse(f"캐릭터 {word} 따라가") == {"action": "follow", "character": n}


def test_english_slots_and_shapes(en):
    assert en.parse("follow character three") == {"action": "follow", "character": 3}
    assert en.parse("Select character 2.") == {"action": "select", "character": 2}
    assert en.parse("add an obstacle at the cursor") == {"action": "add_obstacle", "at": "cursor"}
    assert en.parse("add an obstacle in front") == {"action": "add_obstacle", "at": "front"}
    for phrase in en.phrases():
        cmd = en.parse(phrase)
        assert cmd["action"] in ACTIONS
        if cmd["action"] in ("follow", "select") and cmd["character"] != "all":
            assert isinstance(cmd["character"], int) and cmd["character"] >= 1
        if cmd["action"] == "turn":
            assert cmd["direction"] in ("left", "right", "around")


def test_runtime_names_and_clips(en):
    names = ["Cube", "TreeBig.002", "Target.001"]
    clips = ["jumping_jacks", "Salsa"]
    assert en.parse("go to the cube", names=names) == {"action": "go_to", "target": "Cube"}
    assert en.parse("go to tree big two", names=names) == {"action": "go_to", "target": "TreeBig.002"}
    assert en.parse("go to the cube") is None          # unknown without the scene's names
    assert en.parse("go to the target", names=names) == {"action": "go_to", "target": "target"}
    assert en.parse("play jumping jacks", clips=clips) == {"action": "play", "clip": "jumping_jacks"}
    assert en.parse("salsa", clips=clips) == {"action": "play", "clip": "Salsa"}
    phrases = en.phrases(names, clips)
    assert "go to the cube" in phrases and "play salsa" in phrases
    assert {"cube", "jumping", "jacks"} <= en.words(names, clips)


def test_spoken_form():
    assert spoken_form("TreeBig.002") == "tree big two"
    assert spoken_form("Cube.000") == "cube"
    assert spoken_form("Player2") == "player two"
    assert spoken_form("my_target-12") == "my target one two"
    assert spoken_form("...") == ""


def test_out_of_grammar_is_rejected(en, ko):
    for text in ("walk the dog", "I think we should run", "stop it now please", "turn the music down",
                 "go to", "select character", "hello", "", "   ", "[unk] walk"):
        assert en.parse(text) is None, text
    for text in ("오늘 날씨가 좋네요", "안녕하세요", "걸어 가자 친구야"):
        assert ko.parse(text) is None, text


def test_loose_parse_for_typed_text(en):
    assert en.parse("could you turn left", loose=True) == {"action": "turn", "direction": "left"}
    assert en.parse("hey, please go to the target now!", loose=True) == {"action": "go_to", "target": "target"}
    assert en.parse("walk or run", loose=True) is None          # ambiguous
    assert en.parse("the weather is nice", loose=True) is None
    assert en.parse("well turn left", loose=True, min_coverage=0.9) is None


def test_garbage_words_exclude_grammar_words(en, ko):
    for g in (en, ko):
        garbage = set(g.garbage())
        assert garbage and not garbage & g.words()
    assert "slow" not in en.garbage()  # would steal "slower"


def test_errors_name_the_file(tmp_path):
    with pytest.raises(SpeechError, match="no grammar for language 'xx'"):
        load_grammar("xx")
    (tmp_path / "bad.json").write_text("{not json", encoding="utf-8")
    with pytest.raises(SpeechError, match="bad.json"):
        load_grammar("bad", tmp_path)
    (tmp_path / "slot.json").write_text(json.dumps(
        {"commands": [{"command": {"action": "walk"}, "phrases": ["walk {speed}"]}]}), encoding="utf-8")
    with pytest.raises(SpeechError, match="undefined slot"):
        load_grammar("slot", tmp_path)


def test_core_imports_without_bpy():
    code = ("import sys; sys.modules['bpy'] = None\n"
            "import voice_anim.voice.grammar, voice_anim.voice.speech, voice_anim.cli.recognize\n"
            "print('ok')")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


_case = st.sampled_from([str.lower, str.upper, str.title])


@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_parse_survives_case_punctuation_and_fillers(en, data):
    phrase = data.draw(st.sampled_from(en.phrases()))
    expected = en.parse(phrase)
    words = phrase.split()
    decorated = []
    for w in words:
        if data.draw(st.booleans()):
            decorated.append(data.draw(st.sampled_from(["please", "now", "okay"])))
        decorated.append(data.draw(_case)(w))
    text = " ".join(decorated) + data.draw(st.sampled_from(["", "!", ".", "?", " please"]))
    assert en.parse(text) == expected


def test_attention_word_prefixes_every_phrase():
    g = load_grammar("en")
    a = g.with_attention("Blender")
    assert g.with_attention("") is g
    assert all(p.startswith("blender ") for p in a.phrases(["Cube"], ["cheer"]))
    assert a.parse("Blender, walk.") == {"action": "walk"}
    assert a.parse("blender go to the cube", ["Cube"]) == {"action": "go_to", "target": "Cube"}
    assert a.parse("walk") is None and a.parse("blender") is None
    assert "blender" not in a.garbage()
    with pytest.raises(SpeechError, match="filler"):
        g.with_attention("please")
