"""The streaming recognizer: segmenter + engine + rejection rules, and whole-clip decoding.

:class:`SegmentedRecognizer` feeds each utterance the :class:`~.segmenter.Segmenter` finds to
an :class:`Engine` (pocketsphinx or vosk, in their own modules), decoded live or as a whole at
the pause that may end it, and applies the length and confidence rules common to both engines.
:func:`recognize_utterance` decodes a whole clip as one utterance (files, push-to-talk buffers).
"""
from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass
from typing import Iterable, Protocol

import numpy as np

from .grammar import Grammar
from .segmenter import FRAME, SAMPLE_RATE, Segmenter, dither

TAIL_PAD = 0.3          # s of silence appended before a batch (whole-utterance) decode


@dataclass
class Recognition:
    """One recognized (or rejected) utterance."""

    text: str                  # what the recognizer heard ("" when nothing usable)
    command: dict | None       # the grammar command; None when out of grammar / rejected
    confidence: float          # 0..1; commands below the recognizer threshold are rejected
    seconds: float             # processing time spent on this utterance
    start: float               # audio time of the utterance start (s from stream start)
    end: float                 # audio time of the utterance end (s)
    final: bool = True         # False for a partial hypothesis
    reason: str = ""           # why it was rejected ("garbage", "short", "low confidence"...)
    wall_time: float = 0.0     # time.monotonic() when the Listener queued it

    def as_dict(self) -> dict:
        """The CLI's JSON fields: text, command, confidence and seconds (rounded to 4 places)."""
        return {"text": self.text, "command": self.command,
                "confidence": round(float(self.confidence), 4), "seconds": round(self.seconds, 4)}


class Recognizer(Protocol):
    """What the Blender side and the CLI use; :class:`SegmentedRecognizer` implements it for
    both engines."""

    missing_words: list[str]

    def accept(self, pcm16: bytes) -> Recognition | None:
        """Feed 16 kHz mono int16 bytes; returns a finished utterance's result, if any."""

    def flush(self) -> Recognition | None:
        """End the current utterance now; returns its result, if any."""

    def reset(self) -> None:
        """Drop the current utterance and any pending results."""

    def warm_up(self) -> None:
        """Pay the engine's first-decode costs before the first utterance."""

    def set_names(self, names: list[str], clips: Iterable[str] = ()) -> None:
        """Scene object names and clip keywords that join the grammar's runtime slots."""


class Engine:
    """One decoding backend. Subclasses implement the four hooks; the recognizer segments.

    The recognizer sets ``names``, ``clips`` (runtime slots), ``voiced_frames`` (of the
    current utterance) and ``threshold`` (its own) on the engine before calling the hooks.
    """

    engine = ""
    batch = False          # True: decode the whole utterance at once (at a pause or its end)
    threshold = 0.5        # the recognizer's confidence threshold

    def begin(self) -> None:
        """Start an utterance."""

    def feed(self, pcm: bytes, full: bool = False) -> None:
        """Decode int16 bytes of the current utterance (``full``: all of it at once)."""

    def finish(self) -> tuple[str, dict | None, float, str]:
        """End the utterance -> (text, command or None, confidence, reject reason)."""
        raise NotImplementedError

    def rebuild(self) -> None:
        """Rebuild the searches after ``names`` / ``clips`` changed (between utterances)."""

    def warm_up(self) -> None:
        """Pay the engine's one-time first-decode costs now, before any speech (a listener
        calls this before its first read)."""


class SegmentedRecognizer:
    """Recognizer = segmenter + engine + rejection rules; implements :class:`Recognizer`."""

    def __init__(self, engine: Engine, grammar: Grammar, threshold: float = 0.5,
                 min_speech: float = 0.08, max_speech: float = 6.0,
                 segmenter: Segmenter | None = None):
        self.engine = engine
        self.grammar = grammar
        self.threshold = threshold
        self.min_speech, self.max_speech = min_speech, max_speech
        self.segmenter = segmenter or Segmenter(max_frames=int(max_speech * 100) + 40)
        self.names: list[str] = []
        self.clips: list[str] = []
        self._rng = np.random.default_rng(1234)
        self._pending: deque[Recognition] = deque()
        self._names_dirty = False
        self._proc = 0.0
        self._utt_open = False
        self._buffer: list[np.ndarray] = []
        self._spec: tuple[int, tuple] | None = None   # (pause frame, batch decode result)

    # -- Recognizer API ----------------------------------------------------------------------
    @property
    def missing_words(self) -> list[str]:
        """Grammar words the engine's model cannot recognize (their phrases are left out)."""
        return list(getattr(self.engine, "missing_words", []))

    @property
    def in_speech(self) -> bool:
        """Whether the segmenter is inside an utterance."""
        return self.segmenter.in_speech

    def warm_up(self) -> None:
        """Pay the engine's first-decode costs now (see :meth:`Engine.warm_up`)."""
        self.engine.warm_up()

    def set_names(self, names: Iterable[str], clips: Iterable[str] = ()) -> None:
        """Scene object names and library clip keywords join the grammar (between utterances)."""
        names, clips = list(names), list(clips)
        if names == self.names and clips == self.clips:
            return
        self.names, self.clips = names, clips
        self.engine.names, self.engine.clips = names, clips
        if self._utt_open:
            self._names_dirty = True
        else:
            self.engine.rebuild()

    def reset(self) -> None:
        """Drop the current utterance and pending results; the dither restarts (reproducible)."""
        self._buffer = []
        self._rng = np.random.default_rng(1234)   # same dither per utterance: reproducible
        self._spec = None
        if self._utt_open and not self.engine.batch:
            try:
                self.engine.finish()
            except Exception:  # noqa: BLE001 - abandoning the utterance anyway
                pass
        self._utt_open = False
        self.segmenter.reset()
        self._pending.clear()
        if self._names_dirty:
            self.engine.rebuild()
            self._names_dirty = False

    def accept(self, pcm16: bytes) -> Recognition | None:
        """Feed 16 kHz mono int16 bytes; returns the oldest finished utterance's result."""
        samples = np.frombuffer(pcm16, np.int16)
        for kind, value in self.segmenter.process(samples):
            t0 = time.perf_counter()
            if kind == "start":
                self._buffer = []
                self._spec = None
                if not self.engine.batch:
                    self.engine.begin()
                self._utt_open = True
                self._proc = 0.0
            elif kind == "audio" and self._utt_open:
                self._feed(value)
            elif kind == "pause" and self._utt_open and self.engine.batch:
                self._speculate(int(value))
            elif kind == "end" and self._utt_open:
                self._pending.append(self._finish(int(value)))
            self._proc += time.perf_counter() - t0
        return self._pending.popleft() if self._pending else None

    def _feed(self, samples: np.ndarray) -> None:
        pcm = dither(samples, self._rng)
        if self.engine.batch:
            self._buffer.append(pcm)
        else:
            self.engine.feed(pcm.tobytes())

    def flush(self) -> Recognition | None:
        """End the current utterance now (end of file, push-to-talk released)."""
        if self._utt_open:
            t0 = time.perf_counter()
            rest = self.segmenter._rest
            if len(rest):
                self._feed(rest)
            self._proc += time.perf_counter() - t0
            self._pending.append(self._finish(self.segmenter.frames_total, use_spec=False))
            self.segmenter.in_speech = False
            self.segmenter.run = 0
        return self._pending.popleft() if self._pending else None

    # -- internals -----------------------------------------------------------------------
    #: speculative decodes only for utterances up to this long (s): longer ones are no command
    #: (the longest phrases take ~2 s), and decoding a long sentence at every pause costs CPU
    SPECULATE_MAX = 3.0

    def _decode_batch(self) -> tuple:
        """Decode the buffered utterance as a whole (batch engines), plus trailing silence.

        Whole-utterance decoding is much more accurate on short commands than feeding
        pocketsphinx frame by frame (its CMN sees the whole utterance, though it still starts
        from the previous utterance's estimate). TAIL_PAD s of dithered silence
        follow the audio: without it the FSG search often ends inside a longer phrase
        ("select ...") instead of the word said ("slower"). The pad is the same every time.
        """
        self.engine.voiced_frames = self.segmenter.voiced_frames
        self.engine.threshold = self.threshold
        pad = dither(np.zeros(int(TAIL_PAD * SAMPLE_RATE), np.int16), np.random.default_rng(99))
        audio = np.concatenate(self._buffer + [pad])
        self.engine.begin()
        self.engine.feed(audio.tobytes(), full=True)
        return self.engine.finish()

    def _speculate(self, frame: int) -> None:
        """At a pause: decode now, so the result is ready when the hangover ends."""
        self._spec = None
        seg = self.segmenter
        if seg.utt_frames > self.SPECULATE_MAX * 100:
            return
        self._spec = (frame, self._decode_batch())

    def _finish(self, end_frame: int, use_spec: bool = True) -> Recognition:
        t0 = time.perf_counter()
        seg = self.segmenter
        start = seg.utt_start * FRAME / SAMPLE_RATE
        end = end_frame * FRAME / SAMPLE_RATE
        voiced = seg.voiced_frames / 100.0
        self.engine.voiced_frames = seg.voiced_frames
        self.engine.threshold = self.threshold
        if self.engine.batch:
            spec, self._spec = self._spec, None
            if spec is not None and use_spec and seg.ended_quiet and \
                    spec[0] == end_frame - (seg.hangover - (seg.pause or 0)):
                # decoded at the pause that began this hangover: nothing was said since
                text, command, conf, reason = spec[1]
            else:
                text, command, conf, reason = self._decode_batch()
            self._buffer = []
        else:
            text, command, conf, reason = self.engine.finish()
        self._utt_open = False
        if self._names_dirty:
            self.engine.rebuild()
            self._names_dirty = False
        if command is not None:
            if voiced < self.min_speech:
                command, reason = None, "too short"
            elif voiced > self.max_speech:
                command, reason = None, "too long"
            elif conf < self.threshold:
                command, reason = None, reason or "low confidence"
        self._proc += time.perf_counter() - t0
        return Recognition(text=text, command=command, confidence=float(conf),
                           seconds=self._proc, start=start, end=end, reason=reason)



def recognize_samples(recognizer: SegmentedRecognizer, samples: np.ndarray,
                      chunk: int = 1600) -> list[Recognition]:
    """Every utterance in ``samples`` (the recognizer is reset first and flushed at the end)."""
    recognizer.reset()
    out = []
    for i in range(0, len(samples), chunk):
        r = recognizer.accept(samples[i:i + chunk].tobytes())
        if r is not None:
            out.append(r)
    # trailing silence lets the segmenter close an utterance that ends at the file's end
    tail = recognizer.accept(np.zeros(FRAME * (recognizer.segmenter.hangover + 2), np.int16).tobytes())
    if tail is not None:
        out.append(tail)
    while (r := recognizer.flush()) is not None:
        out.append(r)
    return out


def _speech_span(recognizer: SegmentedRecognizer, samples: np.ndarray):
    """Segment a clip: (utterance start frames, end frames, voiced frames, trailing frames a
    stream would not decode)."""
    rs = recognizer.segmenter
    seg = Segmenter(hangover=rs.hangover, pause=rs.pause)
    starts, ends, voiced = [], [], 0
    for i in range(0, len(samples), 1600):
        for kind, value in seg.process(samples[i:i + 1600]):
            if kind == "start":
                starts.append(int(value))
            elif kind == "end":
                ends.append(int(value))
                voiced += seg.voiced_frames
    cut = 0
    if seg.in_speech:
        ends.append(seg.frames_total)
        voiced += seg.voiced_frames
    elif seg.pause and recognizer.engine.batch:
        # a stream decodes at the pause that starts the final hangover (speculation): the
        # same audio, so files and streams give the same answers
        cut = seg.hangover - seg.pause
    return starts, ends, voiced, cut


def recognize_utterance(recognizer: SegmentedRecognizer, samples: np.ndarray) -> Recognition:
    """Decode a whole clip as ONE utterance (files, push-to-talk buffers).

    The segmenter only finds the speech span (first onset to last offset), so a sentence with
    pauses is judged as a whole instead of as separate command-sized pieces.
    """
    t0 = time.perf_counter()
    samples = np.asarray(samples, np.int16)
    starts, ends, voiced, cut = _speech_span(recognizer, samples)
    if not starts:
        return Recognition(text="", command=None, confidence=0.0,
                           seconds=time.perf_counter() - t0, start=0.0, end=0.0, reason="no speech")
    a, b = starts[0] * FRAME, min(len(samples), (ends[-1] - cut) * FRAME)
    rec = recognizer
    rec.reset()
    rec._utt_open = True
    rec._buffer = [dither(samples[a:b], rec._rng)]   # files: every search in batch mode
    if not rec.engine.batch:
        rec.engine.begin()
        rec.engine.feed(rec._buffer.pop().tobytes())
    rec.segmenter.utt_start = starts[0]
    rec.segmenter.voiced_frames = voiced
    rec._proc = 0.0
    result = rec._finish(ends[-1] - cut)
    rec.reset()
    result.seconds = time.perf_counter() - t0
    return result


def best_recognition(results: list[Recognition]) -> Recognition:
    """One result per file: the first command, else the longest rejected utterance."""
    for r in results:
        if r.command is not None:
            return r
    if results:
        return max(results, key=lambda r: r.end - r.start)
    return Recognition(text="", command=None, confidence=0.0, seconds=0.0, start=0.0, end=0.0,
                       reason="no speech")

