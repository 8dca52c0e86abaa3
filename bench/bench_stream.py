"""Benchmark: continuous listening under background noise, as a microphone streams it.

    ./run python bench/bench_stream.py [--split report|tuning] [--lang en|ko] [--only LABEL,...]
                                       [--every N] [--record]

``bench/bench_speech.py`` decodes each utterance as a clip (push-to-talk, files). In continuous
mode the segmenter must also find where each command ends while the background goes on; a
room of people talking (babble) never falls back to the noise floor. Here every synthesized
voice of the split says the grammar's phrases one after another, 2 s apart, as one stream,
under each background (none, pink noise 15 dB below the commands, babble 15 and 25 dB below),
and the recognizer hears it in 20 ms chunks (``SegmentedRecognizer.accept``), as the listener
thread does.

Cells: commands right (a recognition overlapping the command with its command) and false
commands (any other command: in the gaps, or the wrong one). Beside each recognizer, the same
one with the candidate segmenter (``CANDIDATE_FLOOR_DOWN``), in the same run.
``--every N``: every N-th voice (a shorter run).
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from bench.bench_speech import RECOGNIZERS
from devtools import record, speech_corpus
from voice_anim.voice import speech
from voice_anim.voice.grammar import load_grammar

GAP_S = 2.0
CHUNK = 320                                  # 20 ms at 16 kHz
BACKGROUNDS = [("quiet", None, None), ("pink 15 dB", "pink", 15.0),
               ("babble 15 dB", "babble", 15.0), ("babble 25 dB", "babble", 25.0)]
#: the candidate segmenter's floor rate: a floor that settles inside background talk
#: (docs/tuning.md, FLOOR_DOWN; not shipped: it misses a word that starts a clip)
CANDIDATE_FLOOR_DOWN = 0.05


def stream_of(voice, lang: str, grammar, background: tuple) -> tuple[np.ndarray, list]:
    """(int16 stream, [(start, end sample, expected command)]) of ``voice`` saying every phrase."""
    _, kind, snr = background
    gap = int(GAP_S * speech_corpus.RATE)
    parts, spans, pos = [np.zeros(gap)], [], gap
    for i, text in enumerate(speech_corpus.PHRASES[lang]):
        x, (a, b) = speech_corpus._clean(speech_corpus._make_synth(voice, text, i))
        parts += [x, np.zeros(gap)]
        spans.append((pos + a, pos + b, grammar.parse(text)))
        pos += len(x) + gap
    s = np.concatenate(parts)
    if kind is not None:
        p_speech = float(np.mean([np.mean(s[a:b] ** 2) for a, b, _ in spans]))
        seed = speech_corpus._seed(voice.label, kind, snr)
        s = s + speech_corpus.noise_signal(len(s), kind, seed) * np.sqrt(p_speech / 10 ** (snr / 10))
    return speech_corpus._to_int16(s), spans


def listen(rec, samples: np.ndarray) -> list:
    """Every final recognition of ``samples`` fed in 20 ms chunks, then flushed."""
    rec.reset()
    out = []
    for i in range(0, len(samples), CHUNK):
        r = rec.accept(samples[i:i + CHUNK].tobytes())
        if r is not None and r.final:
            out.append(r)
    r = rec.flush()
    return out + ([r] if r is not None else [])


def score(results: list, spans: list) -> tuple[int, int]:
    """(commands right, false commands)."""
    rate = speech_corpus.RATE
    right, used = 0, set()
    for a, b, expected in spans:
        hit = [i for i, r in enumerate(results)
               if r.command == expected and r.start * rate <= b and r.end * rate >= a]
        if hit:
            right += 1
            used.add(hit[0])
    false = sum(1 for i, r in enumerate(results) if r.command is not None and i not in used)
    return right, false


def _cell(right: int, false: int, total: int) -> str:
    return f"{100.0 * right / total:9.1f}% {right:>3} / {false:>2}"


def recognizers(lang: str, only=None) -> list:
    """[(label, recognizer)]: each streaming recognizer of ``lang``, and beside it the same one
    with the candidate segmenter."""
    grammar = load_grammar(lang)
    out = []
    for label, rlang, factory in RECOGNIZERS:
        if rlang != lang or (only and label not in only):
            continue
        for name, floor_down in ((label, None), (f"{label}, floor {CANDIDATE_FLOOR_DOWN:g}", CANDIDATE_FLOOR_DOWN)):
            try:
                rec = factory(lang, grammar, "")
            except Exception as exc:            # a missing model or wheel: measure the rest
                print(f"[bench] {name}: skipped ({type(exc).__name__}: {exc})", file=sys.stderr)
                break
            if not isinstance(rec, speech.SegmentedRecognizer):
                break
            if floor_down is not None:
                rec.segmenter.floor_down = floor_down
            out.append((name, rec))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--split", default="report", choices=("report", "tuning"))
    ap.add_argument("--lang", default="en", choices=("en", "ko"))
    ap.add_argument("--only", default="", help="comma-separated recognizer labels (bench_speech's RECOGNIZERS)")
    ap.add_argument("--every", type=int, default=1, help="every N-th voice of the split")
    args = ap.parse_args(argv)
    grammar = load_grammar(args.lang)
    voices = [v for v in speech_corpus.voices(args.lang)
              if speech_corpus.split_of(v.speaker) == args.split][::args.every]
    recs = recognizers(args.lang, [s for s in args.only.split(",") if s] or None)
    n = len(speech_corpus.PHRASES[args.lang])
    print(f"continuous listening, {args.lang}, {args.split} split: {len(voices)} voices x {n} "
          f"commands per background, {GAP_S:g} s apart; cells: commands right / false commands")
    cells = {(label, bg[0]): [0, 0] for label, _ in recs for bg in BACKGROUNDS}
    t0 = time.perf_counter()
    for vi, voice in enumerate(voices):
        for bg in BACKGROUNDS:
            samples, spans = stream_of(voice, args.lang, grammar, bg)
            for label, rec in recs:
                right, false = score(listen(rec, samples), spans)
                cells[label, bg[0]][0] += right
                cells[label, bg[0]][1] += false
        print(f"[bench] {vi + 1}/{len(voices)} voices, {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    total = len(voices) * n
    width = max(len(label) for label, _ in recs) + 2
    print(f"{'recognizer':<{width}}" + "".join(f"{bg[0]:>20}" for bg in BACKGROUNDS))
    for label, _ in recs:
        row = "".join(_cell(*cells[label, bg[0]], total) for bg in BACKGROUNDS)
        print(f"{label:<{width}}{row}")
    print(f"({total} commands per background; {time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(record.run_main(main, "bench_stream", "./run python bench/bench_stream.py"))
