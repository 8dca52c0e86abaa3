"""Fusion: a grammar search proposes, Whisper confirms, vetoes or rescues (bpy-free).

Two recognizers with opposite strengths hear each utterance:

* the **grammar search** (pocketsphinx, restricted to the command phrases) always lands on some
  command, including for speech that is none ("turn on the light" -> turn right), but it is
  robust to voices Whisper has never heard (synthetic speech);
* **Whisper** (:mod:`.whisper_engine`), trained on real speech, writes what was said ("Turn on
  the light."), but writes synthetic or accented commands as other words ("Select Comic 2.").

A command fires only when the evidence is on its side. For each candidate phrase *c* the
engine measures five things, each a principled score rather than a tuned rule:

* **phone distance** *d* between Whisper's transcript *T* and *c* (:mod:`.phonetic`): "Tom
  left" sounds like "turn left";
* **Whisper's likelihood ratio against its free decode** *lr* = (log P(c | audio) -
  log P(T | audio)) / words of *c*, both under Whisper (forced decoding): how much less likely
  Whisper finds the command than what it wrote; 0 when *T* is *c*;
* **the grammar search's vote**: whether *c* is the phrase the grammar search chose (*g*, its
  best complete phrase: :meth:`PocketsphinxEngine.complete_phrase`);
* **the verification search's agreement** *v*: the phone distance between *c* and what
  pocketsphinx's free search heard on the same audio (an n-gram of the command words among
  ~500 common English words), 1 when it heard nothing;
* **Whisper's confidence in its transcript** *t*: the mean log-probability of its tokens (a
  veto by a transcript Whisper is unsure of weighs less).

They are combined by one logistic model, P(c is what was said) = sigmoid(w . features + b),
whose few weights (``WEIGHTS``) were fitted on the tuning split of the evaluation corpus by
``devtools/fusion_fit.py`` (docs/tuning.md, "Fusion weights"). The decision:

1. *T* parses strictly as a command (the grammar's own parser): that command, confidence 1
   (Whisper runs first, so the grammar search is then not decoded at all).
2. otherwise the candidates are *g* and the phrase nearest in phones to *T* (a "rescue": a
   command the grammar search did not propose); the more probable one is the answer, with
   that probability as its confidence.

The recognizer rejects a command whose confidence is below its threshold (the preferences'
*Confidence Threshold*, default 0.5): that threshold is the only knob, and it means "the
model's probability that the command is what was said" (fitted with false accepts weighed
four times, so that 0.5 is the boundary at which one false command costs four missed ones).
The text shown is always Whisper's transcript, so a rejected utterance says what was heard
("heard 'turn on the light': not a command").
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .grammar import Grammar
from .phonetic import PhoneticMatcher
from .pocketsphinx_engine import PocketsphinxEngine
from .recognizer import Engine
from .whisper_engine import WhisperTranscriber

#: logistic weights of a candidate's evidence, and the bias; fitted on the tuning split by
#: devtools/fusion_fit.py. See docs/tuning.md, Fusion weights.
WEIGHTS = {"distance": -5.445, "log_ratio": 0.493, "grammar": 0.989, "verify_distance": -3.754,
           "transcript": -1.002}
BIAS = 3.474
#: the likelihood ratio is clipped here (per word, nats): beyond it one more nat says nothing
#: new, and Whisper hearing nothing counts as the floor
LR_FLOOR = -15.0
#: Whisper's mean token log-probability is clipped here (below it, a transcript is a guess)
TRANSCRIPT_FLOOR = -5.0


@dataclass
class Evidence:
    """What each engine said about one utterance (kept on the engine as ``last``)."""

    grammar_phrase: str = ""          # the grammar search's phrase ("": none, or not needed)
    transcript: str = ""              # Whisper's transcript
    verify_transcript: str = ""       # the verification search's
    phrase: str = ""                  # the phrase decided on ("" = none)
    route: str = ""                   # "transcript" / "agree" / "rescue" / ""
    confidence: float = 0.0           # ``phrase``'s
    candidates: dict = field(default_factory=dict)   # phrase -> candidate_features
    probabilities: dict = field(default_factory=dict)   # phrase -> its confidence


def candidate_features(distance: float, log_ratio: float, from_grammar: bool,
                       verify_distance: float, transcript_logprob: float) -> dict[str, float]:
    """The evidence for one candidate phrase, as the model reads it (see the module docstring)."""
    lr = max(log_ratio, LR_FLOOR) if np.isfinite(log_ratio) else LR_FLOOR
    t = float(np.clip(transcript_logprob, TRANSCRIPT_FLOOR, 0.0))
    return {"distance": float(distance), "log_ratio": float(lr), "grammar": float(from_grammar),
            "verify_distance": float(verify_distance), "transcript": t}


def probability(features: dict[str, float], weights: dict[str, float] | None = None,
                bias: float | None = None) -> float:
    """P(the candidate is what was said) under the logistic model."""
    weights = WEIGHTS if weights is None else weights
    z = (BIAS if bias is None else bias) + sum(w * features[k] for k, w in weights.items())
    return float(1.0 / (1.0 + np.exp(-z)))


class FusionEngine(Engine):
    """The grammar search (:class:`PocketsphinxEngine`'s grammar search, without its rule set)
    fused with Whisper; implements the :class:`~.recognizer.Engine` hooks."""

    engine = "whisper"
    batch = True

    def __init__(self, grammar: Grammar, transcriber: WhisperTranscriber | None = None,
                 search: PocketsphinxEngine | None = None, matcher: PhoneticMatcher | None = None):
        self.grammar = grammar
        self.search = search or PocketsphinxEngine(grammar)
        self.search.verify = False      # decoded in decide(), only when it can matter
        self.whisper = transcriber or WhisperTranscriber()
        self.matcher = matcher or PhoneticMatcher(self.search.dict_path)
        self.names: list[str] = []
        self.clips: list[str] = []
        self.last = Evidence()
        self._pcm: list[bytes] = []    # the utterance, decoded as a whole in finish()
        self.lazy_verify = True   # False: always run it (devtools/fusion_fit.py measures every feature)

    @property
    def missing_words(self) -> list[str]:
        return self.search.missing_words

    def rebuild(self) -> None:
        self.search.names, self.search.clips = self.names, self.clips
        self.search.rebuild()

    def warm_up(self) -> None:
        self.whisper.warm_up()

    def begin(self) -> None:
        self._pcm = []

    def feed(self, pcm: bytes, full: bool = False) -> None:
        self._pcm.append(pcm)

    def finish(self):
        pcm, self._pcm = b"".join(self._pcm), []
        # Whisper first: when its transcript parses as a command the grammar search is not
        # needed (most clean commands), and one search less is latency (docs/tuning.md, Latency)
        encoded = self.whisper.encode(np.frombuffer(pcm, np.int16))
        transcript = self.whisper.transcribe(encoded=encoded)
        ev = self.decide(transcript, encoded, lambda: self._grammar_phrase(pcm),
                         lambda: self.search.verify_transcript(pcm))
        self.last = ev
        command = self.grammar.parse(ev.phrase, self.names, self.clips) if ev.phrase else None
        reason = "" if command is not None else "not a command"
        return transcript.text, command, ev.confidence, reason

    def _grammar_phrase(self, pcm: bytes) -> str:
        """The grammar search's complete phrase for the utterance ("" when none parses)."""
        self.search.voiced_frames = getattr(self, "voiced_frames", 0)
        self.search.begin()
        self.search.feed(pcm, full=True)
        said = self.search.complete_phrase(self.search.search()[0])
        self.search._audio = []
        return self.grammar.normalize(said) if said else ""

    def decide(self, transcript, encoded, propose=lambda: "", hear=lambda: "") -> Evidence:
        """The two steps of the module docstring. ``propose()``: the grammar search's phrase,
        asked for only when the transcript is no command; ``hear()``: the verification search's
        transcript, asked for only when it can change the decision (``lazy_verify``)."""
        ev = Evidence(transcript=transcript.text)
        if self.grammar.parse(transcript.text, self.names, self.clips) is not None:
            ev.phrase, ev.route, ev.confidence = self.grammar.normalize(transcript.text), "transcript", 1.0
            return ev
        g_phrase = ev.grammar_phrase = propose()
        phrases = self.grammar.phrases(self.names, self.clips)
        ranked = self.matcher.ranked(transcript.text, phrases) if transcript.text else []
        dist = dict(ranked)
        candidates = [p for p in dict.fromkeys((g_phrase, ranked[0][0] if ranked else "")) if p]
        ratio = self._log_ratios(encoded, candidates, transcript)
        unheard = {p: candidate_features(dist.get(p, 1.0), ratio.get(p, float("-inf")), p == g_phrase,
                                         1.0, transcript.avg_logprob) for p in candidates}
        asked = not self.lazy_verify or self._verify_matters(unheard)
        if asked:
            ev.verify_transcript = hear()
        verify = dict(self.matcher.ranked(ev.verify_transcript, candidates)) if ev.verify_transcript.strip() else {}
        for p in candidates:
            ev.candidates[p] = {**unheard[p], "verify_distance": verify.get(p, 1.0)}
            # not asked: the decision is the same whatever it would hear; the confidence is
            # the least it could be
            ev.probabilities[p] = probability(ev.candidates[p]) if asked else min(self._verify_range(unheard[p]))
        if candidates:
            ev.phrase = max(candidates, key=ev.probabilities.get)    # the first on a tie
            ev.confidence = ev.probabilities[ev.phrase]
            ev.route = "agree" if ev.phrase == g_phrase else "rescue"
        return ev

    @staticmethod
    def _verify_range(features: dict) -> tuple[float, float]:
        """A candidate's probability with the verification search agreeing fully and not at all."""
        return probability({**features, "verify_distance": 0.0}), probability({**features, "verify_distance": 1.0})

    def _verify_matters(self, unheard: dict) -> bool:
        """Whether the verification search could change the decision: False when, whatever it
        hears, no candidate reaches the threshold, or the same one alone always does."""
        ranges = {p: self._verify_range(f) for p, f in unheard.items()}
        can_pass = [p for p, r in ranges.items() if max(r) >= self.threshold]
        if not can_pass:
            return False
        return not (len(can_pass) == 1 and min(ranges[can_pass[0]]) >= self.threshold)

    def _log_ratios(self, encoded, phrases: list[str], transcript) -> dict[str, float]:
        """Per-word log P(phrase | audio) - log P(transcript | audio) under Whisper."""
        if not phrases or not transcript.tokens:
            return {}                       # Whisper heard nothing: no support
        logps = self.whisper.phrase_logprobs(encoded, phrases, transcript.tokens)
        return {p: (lp - logps[-1]) / max(len(p.split()), 1) for p, lp in zip(phrases, logps, strict=False)}
