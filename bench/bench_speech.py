"""Benchmark: voice command accuracy and false accepts per source, on speech no choice was made on.

    ./run python bench/bench_speech.py [--split report|tuning|all] [--lang en|ko|both]
                                       [--sources flite,festival,...] [--only LABEL,...]
                                       [--no-latency] [--quick] [--record] [--attention WORD]

The material is ``devtools/speech_corpus.py``: the grammar's phrases said by espeak-ng, flite
and festival voices (clean, 15 dB and 5 dB SNR of pink or babble noise), near-miss sentences
that share a word with a command ("turn on the light", "select the cube"), read sentences, the
real Speech Commands clips of ``../shared/voice`` (Speech Commands dataset, P. Warden, CC BY
4.0: "stop" must be recognized, every other word must trigger nothing), real read speech from
the pocketsphinx-testdata and alsa-utils Debian packages, and noise alone.

Every item belongs to the **tuning** or the **report** split, by its speaker (a synthesizer
voice configuration or a real person; the rule is in the corpus module). The default is the
report split, which no choice, rule or threshold may look at; ``--split tuning`` is the one to
tune on.

One table per language: a row per source (synthesizer x noise, near-misses per synthesizer,
each kind of real speech), a column per recognizer. Command rows show the accuracy (the right
command, nothing else), the others the false-accept rate (any command at all). The recognizers
are those of ``RECOGNIZERS``: every configuration ``speech.make_recognizer`` offers, and beside
each engine its naive baseline, the engine restricted to the phrase list and nothing else
(pocketsphinx JSGF over the phrases, vosk with the phrase list), on the same audio in the same
run. Adding a recognizer is one line there.

``--attention WORD`` adds, beside each recognizer, the same one requiring WORD before a command
(continuous mode's attention word): it hears every synthesized command said after the word
("blender, walk": ``speech_corpus.addressed``) and the negatives as they are, so the columns
show what the word does to accuracy and false accepts in the same run.

Latency: a few commands are joined with 1.2 s pauses and played in real time through
WavFileSource -> Listener; latency = time the Recognition is queued - time the speech ended
(speech end = last sample of the clean synthesized utterance).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from devtools import audio, record, speech_corpus
from voice_anim.voice import speech
from voice_anim.voice.grammar import load_grammar


# -- naive baselines --------------------------------------------------------------------------
class NaivePocketsphinx:
    """pocketsphinx JSGF over the phrase list; whatever it decodes is taken as the command."""

    def __init__(self, grammar, dict_path=None, keep=None):
        import pocketsphinx as ps
        base = Path(ps.get_model_path()) / "en-us"
        dict_path = dict_path or base / "cmudict-en-us.dict"
        self.dec = ps.Decoder(ps.Config(hmm=str(base / "en-us"), dict=str(dict_path),
                                        samprate=16000, loglevel="FATAL", lm=None))
        self.dec.add_jsgf_string("cmd", "#JSGF V1.0;\ngrammar cmd;\npublic <cmd> = "
                                 + " | ".join(grammar.phrases()) + ";\n")
        self.dec.activate_search("cmd")
        self.grammar = grammar
        self.keep = keep                  # an object whose files dict_path lives in

    def __call__(self, samples):
        self.dec.start_utt()
        self.dec.process_raw(np.asarray(samples, np.int16).tobytes(), False, True)
        self.dec.end_utt()
        h = self.dec.hyp()
        # naive: any hypothesis that names a command (keyword spotting of the stored keyword)
        return (self.grammar.parse(h.hypstr, loose=True), h.hypstr) if h else (None, "")


class NaiveVosk:
    """vosk KaldiRecognizer with only the phrase list."""

    def __init__(self, grammar, model_dir):
        import vosk
        self.rec = vosk.KaldiRecognizer(speech.load_vosk_model(model_dir), 16000,
                                        json.dumps(grammar.phrases(), ensure_ascii=False))
        self.grammar = grammar

    def __call__(self, samples):
        self.rec.AcceptWaveform(np.asarray(samples, np.int16).tobytes())
        text = json.loads(self.rec.FinalResult()).get("text", "")
        return (self.grammar.parse(text, loose=True) if text else None), text


# -- the recognizers measured: one line each -----------------------------------------------------
def ours(engine, **kwargs):
    """A ``speech.make_recognizer`` configuration."""
    return lambda lang, grammar, attention: speech.make_recognizer(engine, lang, attention=attention, **kwargs)


def naive_ps(lang, grammar, attention):
    if lang == "en":
        return NaivePocketsphinx(grammar)
    # its G2P dictionary of the Korean words
    ps_ours = speech.make_recognizer("pocketsphinx", lang, attention=attention)
    return NaivePocketsphinx(grammar, ps_ours.engine.workdir / "words.dict", keep=ps_ours)


def naive_vosk(lang, grammar, attention):
    model = speech.default_vosk_model(lang)
    if model is None:
        raise RuntimeError(f"no vosk model for {lang}")
    return NaiveVosk(grammar, model)


#: (label, language, factory(lang, grammar, attention word) -> SegmentedRecognizer or
#: callable(samples) -> (command, text)); ``grammar`` already requires the attention word
RECOGNIZERS = [
    ("whisper fusion", "en", ours("whisper")),
    ("pocketsphinx", "en", ours("pocketsphinx")),
    ("naive ps", "en", naive_ps),
    ("vosk", "ko", ours("vosk")),
    ("naive vosk", "ko", naive_vosk),
    ("ps-en", "ko", ours("pocketsphinx")),
    ("naive ps-en", "ko", naive_ps),
]


def build_recognizers(lang, grammar, only=None, attention=""):
    """[(label, recognizer, addressed)] for ``lang`` (``only``: these labels); one that cannot be
    built is reported and skipped. ``attention``: each one also requiring that word before a
    command, labelled "<label> +<word>" (addressed=True: it hears the commands said after it)."""
    out = []
    for word in ("", attention) if attention else ("",):
        g = grammar.with_attention(word)
        for label, rlang, factory in RECOGNIZERS:
            if rlang != lang or (only and label not in only):
                continue
            name = f"{label} +{word}" if word else label
            try:
                out.append((name, factory(lang, g, word), bool(word)))
            except Exception as exc:        # a missing model or wheel: say so, measure the rest
                print(f"[bench] {lang} {name}: skipped ({type(exc).__name__}: {exc})", file=sys.stderr)
    return out


def decode(rec, samples):
    """(command or None, heard text) from either kind of recognizer."""
    if isinstance(rec, speech.SegmentedRecognizer):
        r = speech.recognize_utterance(rec, samples)
        return r.command, r.text
    return rec(samples)


# -- evaluation -------------------------------------------------------------------------------
def evaluate(lang, split, quick, sources=None, only=None, progress=True, attention=""):
    """The corpus items and, per recognizer, a hit per item (the right command for a command
    item, any command at all, a false accept, for the others), the processing time and the
    errors (missed commands and false accepts with what was heard). A recognizer that requires
    the ``attention`` word hears each synthesized command said after it (the negatives as they
    are); its hit on a real recorded command is None (not measured)."""
    grammar = load_grammar(lang)
    items = speech_corpus.items(lang, split, sources=sources, quick=quick)
    recs = build_recognizers(lang, grammar, only, attention)
    stats = {label: {"hits": [], "proc": 0.0, "errors": []} for label, _, _ in recs}
    audio_s, t0 = 0.0, time.perf_counter()
    for i, it in enumerate(items):
        # each item's audio is made (mixed) once, for every recognizer
        plain = (it, it.samples)
        addressed = plain
        if attention and it.kind == "command":
            said = speech_corpus.addressed(it, attention)
            addressed = (said, said.samples) if said is not None else None
        audio_s += len(plain[1]) / speech_corpus.RATE
        for label, rec, needs_word in recs:
            st = stats[label]
            heard_as = addressed if needs_word else plain
            if heard_as is None:
                st["hits"].append(None)
                continue
            said, samples = heard_as
            t = time.perf_counter()
            got, heard = decode(rec, samples)
            st["proc"] += time.perf_counter() - t
            hit = got == said.expected if said.expected is not None else got is not None
            st["hits"].append(hit)
            if (said.expected is not None) != hit:         # missed command or false accept
                st["errors"].append((said, heard, got))
        if progress and (i + 1) % 100 == 0:
            print(f"[bench] {lang}: {i + 1}/{len(items)} items, {time.perf_counter() - t0:.0f} s",
                  file=sys.stderr)
    return items, recs, stats, audio_s


def _cell(hits):
    hits = [h for h in hits if h is not None]
    n, good = len(hits), sum(hits)
    return f"{100.0 * good / n:5.1f}% {good:>3}" if n else "-"


def _totals():
    """Summary rows: (label, predicate over items, 'acc' or 'FA')."""
    synth = {"espeak", "flite", "festival"}
    return [("ALL synthetic commands", lambda it: it.kind == "command" and it.source in synth, "acc"),
            ("ALL 15 dB pink", lambda it: it.snr_db == 15.0 and it.noise == "pink", "acc"),
            ("ALL 15 dB babble", lambda it: it.snr_db == 15.0 and it.noise == "babble", "acc"),
            ("ALL near-miss", lambda it: it.kind == "near-miss", "FA"),
            ("ALL real negatives", lambda it: it.expected is None and it.source not in synth | {"noise"}, "FA"),
            ("ALL negatives", lambda it: it.expected is None, "FA")]


def print_table(lang, split, items, recs, stats, audio_s):
    rows = sorted({it.row for it in items}, key=lambda r: (_row_order(r), r))
    positive = {it.row for it in items if it.expected is not None}
    labels = [label for label, _, _ in recs]
    synth = ("espeak", "flite", "festival")
    n_synth = len({it.speaker for it in items if it.source in synth})
    n_real = len({it.speaker for it in items if it.source not in synth + ("noise",)})
    print(f"\n== {lang}, {split} split: {len(items)} utterances, {n_synth} synthetic voices, "
          f"{n_real} real speakers ==")
    print("cells: % and count; 'acc' rows = right command, 'FA' rows = any command (false accept)")
    w = {label: max(13, len(label)) for label in labels}
    print(f"{'source':<28} {'':>3} {'n':>4} " + " ".join(f"{label:>{w[label]}}" for label in labels))
    lines = [(row, "acc" if row in positive else "FA", lambda it, row=row: it.row == row) for row in rows]
    lines += [(name, metric, pred) for name, pred, metric in _totals()]
    for name, metric, pred in lines:
        chosen = [i for i, it in enumerate(items) if pred(it)]
        if not chosen:
            continue
        cells = [f"{_cell([stats[label]['hits'][i] for i in chosen]):>{w[label]}}" for label in labels]
        print(f"{name:<28} {metric:>3} {len(chosen):>4} " + " ".join(cells))
    print(f"{'RTF (processing / audio)':<37} " + " ".join(
        f"{stats[label]['proc'] / max(audio_s, 1e-9):>{w[label]}.3f}" for label in labels))


def _row_order(row):
    for i, prefix in enumerate(("espeak", "flite", "festival", "near-miss", "sentences", "real stop", "real")):
        if row.startswith(prefix):
            return i
    return 99


def print_errors(stats, limit=14):
    for label, st in stats.items():
        if label.startswith("naive") or not st["errors"]:
            continue
        missed = [e for e in st["errors"] if e[0].expected is not None]
        fas = [e for e in st["errors"] if e[0].expected is None]
        for name, errs in (("missed", missed), ("false accepts", fas)):
            if errs:
                print(f"{label} {name} ({len(errs)}): " + "; ".join(
                    f"[{it.row}] {it.voice.split('(')[0]} {it.text!r}->{heard!r}" for it, heard, _ in errs[:limit]))


def latency(rec, lang, grammar, quick):
    """Median / max ms from end of speech to the queued Recognition, real-time WAV stream."""
    voices = (audio.EN_VOICES if lang == "en" else audio.KO_VOICES)[:6]
    phrases = speech_corpus.PHRASES[lang]
    n = 3 if quick else 6
    utts = [audio.synth(phrases[(i * 5) % len(phrases)], *voices[i % len(voices)], pad=(0.0, 0.0))
            for i in range(n)]
    path, spans = audio.concat([u.path for u in utts], gap=1.2)
    src = speech.WavFileSource(path, realtime=True, chunk_ms=20)
    listener = speech.Listener(rec, src)
    listener.start()
    listener.join(timeout=len(spans) * 4 + 10)
    listener.stop()
    lat, got = [], 0
    results = []
    while not listener.results.empty():
        results.append(listener.results.get())
    for (s, e), u in zip(spans, utts, strict=True):
        match = [r for r in results if r.start <= e + 0.3 and r.end >= s]
        if match:
            r = match[0]
            got += r.command == grammar.parse(u.text)
            lat.append((r.wall_time - (src.start_wall + e)) * 1000.0)
    return dict(median_ms=float(np.median(lat)) if lat else float("nan"),
                max_ms=float(np.max(lat)) if lat else float("nan"), correct=f"{got}/{len(spans)}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="every eighth item of each row: a smoke run")
    ap.add_argument("--lang", default="both", choices=("en", "ko", "both"))
    ap.add_argument("--split", default="report", choices=("report", "tuning", "all"),
                    help="report (default): never tuned on; tuning: the one to tune on")
    ap.add_argument("--sources", default="", help="comma-separated corpus sources (default: all), "
                    "e.g. flite,festival,speech_commands")
    ap.add_argument("--only", default="", help="comma-separated recognizer labels of RECOGNIZERS (default: all)")
    ap.add_argument("--no-latency", action="store_true", help="skip the real-time streaming latency test")
    ap.add_argument("--attention", default="", metavar="WORD",
                    help="also measure each recognizer requiring WORD before a command (continuous "
                         "mode's attention word): commands said after it, the negatives as they are")
    args = ap.parse_args(argv)
    if not audio.have_espeak():
        print("espeak-ng is not installed: cannot synthesize test speech", file=sys.stderr)
        return 2
    sources = [s for s in args.sources.split(",") if s] or None
    langs = ["en", "ko"] if args.lang == "both" else [args.lang]
    print(f"voice benchmark ({'quick' if args.quick else 'full'}, {args.split} split), {os.cpu_count()} CPUs; "
          "goals (report split): acc >= 97% per synthesizer clean and 15 dB, real stop recognized, "
          "FA <= 2% near-miss, <= 1% real speech; Korean acc >= 95%, FA <= 2%")
    for lang in langs:
        t0 = time.perf_counter()
        only = [s for s in args.only.split(",") if s] or None
        items, recs, stats, audio_s = evaluate(lang, args.split, args.quick, sources, only,
                                               attention=args.attention)
        print_table(lang, args.split, items, recs, stats, audio_s)
        print(f"({time.perf_counter() - t0:.0f} s for {len(items)} utterances x {len(recs)} recognizers)")
        if not args.no_latency:
            grammar = load_grammar(lang)
            for label, rec, needs_word in recs:
                if isinstance(rec, speech.SegmentedRecognizer) and not needs_word:
                    lat = latency(rec, lang, grammar, args.quick)
                    print(f"streaming latency ({label}, WavFileSource realtime -> Listener): median "
                          f"{lat['median_ms']:.0f} ms, max {lat['max_ms']:.0f} ms, correct {lat['correct']}")
        print_errors(stats)
    return 0


if __name__ == "__main__":
    sys.exit(record.run_main(main, "bench_speech", "./run python bench/bench_speech.py"))
