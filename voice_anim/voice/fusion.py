"""Fusion: a grammar search proposes, Whisper confirms, vetoes or rescues (bpy-free).

Two recognizers with opposite strengths hear every utterance:

* the **grammar search** (pocketsphinx, restricted to the command phrases) always lands on some
  command, including for speech that is none ("turn on the light" -> turn right), but it is
  robust to voices Whisper has never heard (synthetic speech);
* **Whisper** (:mod:`.whisper_engine`), trained on real speech, writes what was said ("Turn on
  the light."), but writes synthetic or accented commands as other words ("Select Comic 2.").

A command fires only when the evidence is on its side. Two scores measure how much Whisper
supports a command phrase *c* given its own transcript *T*, each mapped to 0..1 so that 0.5 is
the calibrated boundary (docs/tuning.md, PHONE_SCALE / LR_SCALE):

* **sound agreement** ``1 - d / (2 * PHONE_SCALE)``, with *d* the phone distance between *T*
  and *c* (:mod:`.phonetic`): "Tom left" sounds like "turn left";
* **likelihood ratio** ``2 ** (lr / LR_SCALE)``, with *lr* = (log P(c | audio) - log P(T | audio))
  / words of *c*, both under Whisper (forced decoding): how much less likely Whisper finds the
  command than what it wrote; 1 when *T* is *c*.

The decision, with *g* the grammar search's command:

1. *T* parses strictly as a command (the grammar's own parser): that command, confidence 1.
2. *g* exists: confidence = the larger of the two scores for *g*'s phrase (one independent
   confirmation is enough for what the grammar search proposed).
3. otherwise, or when step 2 scores below 0.5: the phrase closest in phones to *T* (a
   "rescue", a command the grammar search did not propose) with confidence = the smaller of
   the two scores (it needs both).

The recognizer rejects a command whose confidence is below its threshold (the preferences'
*Confidence Threshold*, default 0.5): that threshold is the only knob, and it means "how much
Whisper must agree". The text shown is always Whisper's transcript, so a rejected utterance
says what was heard ("heard 'turn on the light': not a command").
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .grammar import Grammar
from .phonetic import PhoneticMatcher
from .pocketsphinx_engine import PocketsphinxEngine
from .recognizer import Engine
from .whisper_engine import WhisperTranscriber

#: phone distance at which sound agreement is 0.5. See docs/tuning.md, PHONE_SCALE.
PHONE_SCALE = 0.3
#: per-word log-likelihood ratio (nats) at which the likelihood score is 0.5. See
#: docs/tuning.md, LR_SCALE.
LR_SCALE = 3.0


@dataclass
class Evidence:
    """What each engine said about one utterance (kept on the engine as ``last``)."""

    grammar_phrase: str = ""          # the grammar search's phrase ("" when it parses as nothing)
    transcript: str = ""              # Whisper's transcript
    phrase: str = ""                  # the phrase decided on ("" = none)
    phone_distance: float = 1.0       # between the transcript and ``phrase``
    log_ratio: float = float("-inf")  # per word, ``phrase`` vs the transcript, under Whisper
    route: str = ""                   # "transcript" / "agree" / "rescue" / ""
    scores: dict = field(default_factory=dict)


def sound_score(distance: float) -> float:
    """Sound agreement 0..1 (0.5 at PHONE_SCALE)."""
    return float(np.clip(1.0 - distance / (2.0 * PHONE_SCALE), 0.0, 1.0))


def likelihood_score(log_ratio: float) -> float:
    """Likelihood-ratio agreement 0..1 (0.5 at -LR_SCALE nats per word, 1 at >= 0)."""
    return float(min(1.0, 2.0 ** (log_ratio / LR_SCALE))) if np.isfinite(log_ratio) else 0.0


class FusionEngine(Engine):
    """The grammar search (:class:`PocketsphinxEngine`'s two searches, without its rule set)
    fused with Whisper; implements the :class:`~.recognizer.Engine` hooks."""

    engine = "whisper"
    batch = True

    def __init__(self, grammar: Grammar, transcriber: WhisperTranscriber | None = None,
                 search: PocketsphinxEngine | None = None, matcher: PhoneticMatcher | None = None):
        self.grammar = grammar
        self.search = search or PocketsphinxEngine(grammar)
        self.whisper = transcriber or WhisperTranscriber()
        self.matcher = matcher or PhoneticMatcher(self.search.dict_path)
        self.names: list[str] = []
        self.clips: list[str] = []
        self.last = Evidence()
        self.threshold = 0.5    # the recognizer's; decides which scores are worth computing

    @property
    def missing_words(self) -> list[str]:
        return self.search.missing_words

    def rebuild(self) -> None:
        self.search.names, self.search.clips = self.names, self.clips
        self.search.rebuild()

    def begin(self) -> None:
        self.search.begin()

    def feed(self, pcm: bytes, full: bool = False) -> None:
        self.search.feed(pcm, full)

    def finish(self):
        self.search.voiced_frames = getattr(self, "voiced_frames", 0)
        said, _heard, _margin = self.search.search()
        audio = np.frombuffer(self.search.audio(), np.int16)
        self.search._audio = []
        g_command = self.grammar.parse(said, self.names, self.clips) if said else None
        # Whisper after the grammar search, not beside it: on 2 cores a worker thread made the
        # median latency worse (docs/tuning.md, Latency)
        encoded = self.whisper.encode(audio)
        transcript = self.whisper.transcribe(encoded=encoded)
        ev = self.decide(g_command, self.grammar.normalize(said) if g_command else "", transcript, encoded)
        self.last = ev
        command = self.grammar.parse(ev.phrase, self.names, self.clips) if ev.phrase else None
        conf = ev.scores.get("confidence", 0.0)
        reason = "" if command is not None else "not a command"
        return transcript.text, command, conf, reason

    def decide(self, g_command, g_phrase: str, transcript, encoded) -> Evidence:
        """The three steps of the module docstring."""
        ev = Evidence(grammar_phrase=g_phrase, transcript=transcript.text)
        w_command = self.grammar.parse(transcript.text, self.names, self.clips)
        if w_command is not None:
            ev.phrase, ev.phone_distance, ev.log_ratio, ev.route = \
                self.grammar.normalize(transcript.text), 0.0, 0.0, "transcript"
            ev.scores = {"confidence": 1.0}
            return ev
        phrases = self.grammar.phrases(self.names, self.clips)
        ranked = self.matcher.ranked(transcript.text, phrases) if transcript.text else []
        nearest = ranked[0][0] if ranked else ""
        dist = dict(ranked)
        sound = {p: sound_score(dist.get(p, 1.0)) for p in (g_phrase, nearest) if p}
        # Whisper's likelihood ratio (a forced decode, ~0.1 s) only where it can change the
        # decision: the grammar's phrase when its sound agreement is short of the threshold,
        # a rescue candidate whose sound agreement reaches it
        need = [p for p in dict.fromkeys((g_phrase, nearest)) if p and (
            sound[p] < self.threshold if p == g_phrase else sound[p] >= self.threshold)]
        ratio = self._log_ratios(encoded, need, transcript)
        best = (0.0, "", "")
        if g_phrase:
            best = (max(sound[g_phrase], likelihood_score(ratio.get(g_phrase, float("-inf")))), g_phrase, "agree")
        if nearest and nearest != g_phrase:
            conf = min(sound[nearest], likelihood_score(ratio.get(nearest, float("-inf"))))
            if conf > best[0]:
                best = (conf, nearest, "rescue")
        conf, phrase, route = best
        ev.scores = {"confidence": conf, **{f"lr {p}": round(r, 2) for p, r in ratio.items() if np.isfinite(r)},
                     **{f"d {p}": round(dist.get(p, 1.0), 2) for p in sound}}
        if phrase:
            ev.phrase, ev.phone_distance, ev.route = phrase, dist.get(phrase, 1.0), route
            ev.log_ratio = ratio.get(phrase, float("-inf"))
        return ev

    def _log_ratios(self, encoded, phrases: list[str], transcript) -> dict[str, float]:
        """Per-word log P(phrase | audio) - log P(transcript | audio) under Whisper."""
        if not phrases or not transcript.tokens:
            return {}                       # Whisper heard nothing: no support
        logps = self.whisper.phrase_logprobs(encoded, phrases, transcript.tokens)
        return {p: (lp - logps[-1]) / max(len(p.split()), 1) for p, lp in zip(phrases, logps, strict=False)}
