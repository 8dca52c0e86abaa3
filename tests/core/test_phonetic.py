"""Phonetic matching of transcripts against grammar phrases (CMUdict from the pocketsphinx
wheel, letter-to-sound for the rest)."""
from __future__ import annotations

import pytest

from voice_anim.voice.grammar import load_grammar
from voice_anim.voice.phonetic import PhoneticMatcher, letter_to_sound, phone_distance

pytest.importorskip("pocketsphinx")


@pytest.fixture(scope="module")
def matcher():
    return PhoneticMatcher()


@pytest.fixture(scope="module")
def phrases():
    return load_grammar("en").phrases()


@pytest.mark.parametrize("heard, phrase", [
    ("Select Carrick Tattoo", "select character two"),
    ("select carrot tattoo", "select character two"),
    ("Tom left.", "turn left"),
    ("Ah, no character 3.", "follow character three"),
    ("Remove the obstical.", "remove the obstacle"),
    ("Stop!", "stop"),
])
def test_synthetic_mishearings_match_the_phrase_said(matcher, phrases, heard, phrase):
    best, distance = matcher.match(heard, phrases)
    assert best == phrase and distance < 0.5


def test_unrelated_speech_is_far_from_every_phrase(matcher, phrases):
    for text in ("Turn on the light.", "How are you doing today?", "I left my phone in the car"):
        _, distance = matcher.match(text, phrases)
        assert distance > 0.3, text


def test_phone_distance_properties(matcher):
    a, b = matcher.phones("walk"), matcher.phones("wave")
    assert phone_distance(a, a) == 0.0
    assert phone_distance(a, b) == phone_distance(b, a)
    assert 0.0 < phone_distance(a, b) <= 1.0
    assert phone_distance([], []) == 0.0 and phone_distance(a, []) == 1.0
    # a vowel for a vowel costs less than a vowel for a consonant
    assert phone_distance(["K", "IH", "K"], ["K", "AE", "K"]) < phone_distance(["K", "IH", "K"], ["K", "S", "K"])


def test_digits_and_unknown_words(matcher):
    assert matcher.phones("2") == matcher.phones("two")
    assert letter_to_sound("blorpt") == ["B", "L", "AO", "R", "P", "T"]
    assert matcher.phones("zzyzx-blorpt")          # never empty for a spelled word
    assert matcher.match("", ["walk"]) == ("", 1.0)
