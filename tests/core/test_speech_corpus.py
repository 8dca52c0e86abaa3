"""The speech evaluation corpus (devtools/speech_corpus.py): the split by speaker is fixed and
clean, items are well-formed 16 kHz speech whose expected command is the grammar's, and noise is
mixed at the SNR it claims. flite, festival and espeak-ng are required (./run installs them), so
nothing here skips."""
from __future__ import annotations

import numpy as np
import pytest

from devtools import speech_corpus as sc
from voice_anim.voice.grammar import load_grammar

LANGS = ("en", "ko")


@pytest.fixture(scope="module", params=LANGS)
def corpus(request):
    return request.param, sc.items(request.param, "all")


def test_split_is_a_fixed_function_of_the_speaker():
    table = sc.split_table()
    sc.split_table.cache_clear()
    assert sc.split_table() == table
    assert set(table.values()) == set(sc.SPLITS)
    speakers = sorted(table)
    # dealing depends on the ids only, not on their order
    assert sc.deal(speakers) == sc.deal(reversed(speakers))
    assert sc.split_of("someone-new") == sc.split_of("someone-new")
    for voices in sc.SEEN_ESPEAK.values():         # measured before the corpus existed
        assert {sc.split_of(v.speaker) for v in voices} == {"tuning"}


def test_no_speaker_in_both_splits(corpus):
    lang, items = corpus
    splits: dict[str, set] = {}
    for it in items:
        splits.setdefault(it.speaker, set()).add(it.split)
        assert it.split == sc.split_of(it.speaker)
    assert all(len(s) == 1 for s in splits.values())
    # one person behind several synthesizers' voices is one speaker
    if lang == "en":
        by_name = {v.name: v.speaker for v in sc.FLITE + sc.FESTIVAL}
        assert by_name["slt"] == by_name["cmu_us_slt_arctic_hts"]
        assert by_name["kal"] == by_name["kal16"] == by_name["kal_diphone"]


def test_every_source_is_in_both_splits(corpus):
    lang, items = corpus
    sources = {"espeak", "speech_commands"} | ({"flite", "festival"} if lang == "en" else set())
    for source in sources:
        assert {it.split for it in items if it.source == source} == set(sc.SPLITS), source
    report = sc.items(lang, "report")
    assert report and all(it.split == "report" for it in report)
    assert {it.kind for it in report} >= {"command", "near-miss", "sentence", "word", "noise"}


def test_texts_and_expected_commands(corpus):
    lang, items = corpus
    grammar = load_grammar(lang)
    words = grammar.words()
    for it in items:
        if it.kind == "command":
            assert it.expected is not None and grammar.parse(it.text) == it.expected, it
        else:
            assert it.expected is None
            if it.text:
                assert grammar.parse(it.text) is None, it.text
    for text in sc.NEAR_MISS[lang]:                 # a near-miss shares a word with a command
        tokens = grammar.normalize(text).split()
        if lang == "en":
            assert set(tokens) & words or text in sc.SOUND_ALIKE, text
        else:                                       # Korean: a word, or its start before a particle
            assert any(t == w or (len(w) >= 2 and t.startswith(w)) for t in tokens for w in words), text
    assert len(sc.NEAR_MISS["en"]) >= 40
    if lang == "en":
        stops = [it for it in items if it.row == "real stop"]
        assert len(stops) == len(sc.audio.speech_command_clips("stop")) > 0
        assert all(it.expected == {"action": "stop"} for it in stops)


def test_a_command_said_after_the_attention_word_keeps_its_voice_noise_and_meaning():
    grammar = load_grammar("en").with_attention("blender")
    items = sc.items("en", "tuning", sources=["espeak", "speech_commands"])
    noisy = next(it for it in items if it.kind == "command" and it.snr_db == 15.0)
    said = sc.addressed(noisy, "blender")
    assert said.text == f"blender {noisy.text}" and grammar.parse(said.text) == noisy.expected
    assert (said.voice, said.speaker, said.split, said.snr_db, said.noise, said.seed, said.row) == \
        (noisy.voice, noisy.speaker, noisy.split, noisy.snr_db, noisy.noise, noisy.seed, noisy.row)
    assert said._make[:-1] == noisy._make[:-1] and said._make[-1] == f"blender, {noisy._make[-1]}"
    # a real recording cannot be re-said, and a negative is not a command to address
    real = next(it for it in items if it.row == "real stop")
    negative = next(it for it in items if it.kind == "near-miss")
    assert sc.addressed(real, "blender") is None and sc.addressed(negative, "blender") is None


@pytest.mark.parametrize("source", ["espeak", "flite", "festival", "speech_commands",
                                    "pocketsphinx-testdata", "noise"])
def test_items_are_16k_int16_speech(source):
    items = sc.items("en", "all", sources={source})
    assert items, source
    for it in items[:2]:
        x = it.samples
        assert x.dtype == np.int16 and x.ndim == 1
        assert 0.5 * sc.RATE < len(x) < 15 * sc.RATE
        assert np.abs(x).max() > 500, it           # not silent
        if it.snr_db is None and it.kind != "noise" and it.source in ("espeak", "flite", "festival"):
            pad = int(sc.PAD[0] * sc.RATE)          # silence before the synthesized speech
            assert not x[: pad // 2].any()
        assert np.array_equal(x, it.samples)      # made the same way every time


def test_korean_items_are_speech():
    it = sc.items("ko", "report", sources={"espeak"}, kinds={"command"})[0]
    x = it.samples
    assert x.dtype == np.int16 and len(x) > sc.RATE * 0.8 and np.abs(x).max() > 500


@pytest.mark.parametrize("kind", ["pink", "babble", "white"])
@pytest.mark.parametrize("snr", [15.0, 5.0])
def test_noise_is_mixed_at_the_stated_snr(kind, snr):
    clean_item = sc.items("en", "report", sources={"flite"}, kinds={"command"})[0]
    clean, span = sc._clean(clean_item._make)
    mixed, noise = sc.mix(clean, snr, kind, seed=7, span=span)
    p_speech = (clean[span[0]:span[1]] ** 2).mean()
    assert 10 * np.log10(p_speech / (noise ** 2).mean()) == pytest.approx(snr, abs=0.01)
    # and as stored: int16 rounding keeps it within 0.5 dB
    x = sc._to_int16(mixed).astype(np.float64)
    measured = 10 * np.log10(p_speech / ((x - clean) ** 2).mean())
    assert abs(measured - snr) < 0.5


def test_noisy_items_carry_their_snr():
    noisy = [it for it in sc.items("en", "report", sources={"espeak"}, kinds={"command"})
             if it.snr_db is not None][:4]
    assert {it.noise for it in noisy} <= {"pink", "babble"}
    for it in noisy:
        clean, span = sc._clean(it._make)
        noise = it.samples.astype(np.float64) - clean
        measured = 10 * np.log10((clean[span[0]:span[1]] ** 2).mean() / (noise ** 2).mean())
        assert abs(measured - it.snr_db) < 0.5, it


def test_cache_is_keyed_and_reused(tmp_path, monkeypatch):
    monkeypatch.setenv("VOICE_ANIM_CORPUS_CACHE", str(tmp_path))
    make = sc._make_synth(sc.FLITE[0], "turn left", 1)
    first = sc._synth_cached(make)
    files = list(tmp_path.rglob("*.wav"))
    assert len(files) == 1 and sc.synth_version("flite") != ""
    assert np.array_equal(sc._synth_cached(make), first)
    other = sc._make_synth(sc.FLITE[0], "turn left", 2)      # another speaking rate: another entry
    assert not np.array_equal(sc._synth_cached(other), first)
    assert len(list(tmp_path.rglob("*.wav"))) == 2
