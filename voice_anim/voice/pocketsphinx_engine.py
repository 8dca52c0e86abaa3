"""The pocketsphinx engine: a grammar search checked by a garbage-aware verification search.

English uses the en-us model inside the pocketsphinx wheel (no download); Korean uses the same
model, every Korean word written in English phones by :mod:`voice_anim.voice.hangul`. Each
utterance is decoded as a whole by two searches: a finite-state grammar of the command phrases
says which command it would be; a verification search, an n-gram over the command words plus
common "garbage" words, says what was said otherwise. :meth:`PocketsphinxEngine._decide_command`
accepts a command only when its words span the speech and the verification transcript supports
it; second opinions and, for Korean, a tempo check decide the doubtful cases (see the module
docstring of :mod:`voice_anim.voice.speech` for the whole rule set). How each constant was
chosen is in docs/tuning.md, under the constant's name.
"""
from __future__ import annotations

import difflib
import itertools
import math
import re
import shutil
import tempfile
import weakref
from pathlib import Path
from typing import Iterable

import numpy as np

from ..errors import DependencyMissing, SpeechError
from . import hangul
from .grammar import Grammar
from .phonetic import cmudict_pronunciations
from .recognizer import Engine
from .segmenter import SAMPLE_RATE


def _pocketsphinx():
    try:
        import pocketsphinx  # optional native engine, loaded only when a recognizer is built
    except ImportError as err:
        raise DependencyMissing("pocketsphinx is not installed: run `pip install pocketsphinx` "
                                "or pick the vosk engine in the Voice Anim preferences") from err
    return pocketsphinx


class PocketsphinxEngine(Engine):
    """Grammar FSG search + garbage-word n-gram verification search (see module docstring)."""

    engine = "pocketsphinx"
    batch = True
    _STOP = frozenset({"the", "a", "an", "to", "at", "in"})
    #: grammar search settings: 8 Gaussians per senone instead of 4 (exacter acoustic scores)
    #: and a lighter language weight / word insertion penalty, so the grammar path follows the
    #: acoustics rather than the phrase prior. See docs/tuning.md, GRAMMAR_OPTIONS.
    GRAMMAR_OPTIONS = {"topn": 8, "lw": 5.0, "wip": 0.2}
    #: verification search: language weight 8 (pocketsphinx's default 6.5) leans it toward the
    #: command words of its n-gram, so a true command is heard as itself and out-of-grammar
    #: speech as garbage words. See docs/tuning.md, VERIFY_OPTIONS.
    VERIFY_OPTIONS: dict = {"lw": 8.0}
    #: verification support a command needs, by its number of content words (1, 2, 3+): long
    #: commands are rarely produced by chance, so they need less; a 3+-word command is also
    #: accepted when its grammar path scores VERIFY_MARGIN (log-1.0001 units per frame) above
    #: the verification path: no garbage-word reading fits the speech.
    #: See docs/tuning.md, SUPPORT_NEEDED / VERIFY_MARGIN.
    SUPPORT_NEEDED = {1: 0.33, 2: 0.25, 3: 0.2}
    VERIFY_MARGIN = 10.0
    #: per language (content words, margin) of that rule instead of (3, VERIFY_MARGIN); a
    #: command shorter than 3 words also needs the verification N-best's first entry to share
    #: one of its words. Korean 2-word commands: their verification search often hears the
    #: second word as garbage ("오른쪽 돌아" -> "모두 둘 올려", N-best "오른쪽 올려"); the shared
    #: word keeps sentences that only sound alike out ("오른손 들어" is not turn right).
    #: See docs/tuning.md, MARGIN_RULE_LANG.
    MARGIN_RULE_LANG: dict = {"ko": (2, 10.0)}
    #: second opinions, run only when the first verification search does not support the
    #: grammar's command: the same verification search with 6 Gaussians per senone
    #: (VERIFY_OPTIONS + this), and the first entry of the verification search's N-best list
    #: (A* over its lattice, which often differs from its 1-best path: "faster" where the
    #: 1-best says "stop"). See docs/tuning.md, VERIFY2_OPTIONS.
    VERIFY2_OPTIONS: dict = {"topn": 6}
    #: coverage needed when a verification search heard exactly the command phrase: the
    #: segmenter counts noise around the command as voiced, so an exact hearing may cover less
    #: of the voiced frames than min_coverage. See docs/tuning.md, MIN_COVERAGE_EXACT.
    MIN_COVERAGE_EXACT = 0.6
    #: per-language coverage every command needs (exact hearing or not): Korean's verification
    #: search hears through English phones, so an exact hearing is weaker evidence.
    #: See docs/tuning.md, MIN_COVERAGE_LANG.
    MIN_COVERAGE_LANG: dict = {"ko": 0.9}
    #: per language: speed-perturbation factors of the tempo check (() = off). A command
    #: whose words span the speech but which the verification search does not support is
    #: still accepted when its grammar path scores more than TEMPO_MIN_MARGIN against the
    #: verification path and the grammar search gives the same command on the audio
    #: resampled to each of these speeds: speech outside the grammar that was forced onto a
    #: command rarely lands on the same one at 0.9x and 1.1x. Korean only: its verification
    #: search hears through English phones and misses true commands the English one supports.
    #: See docs/tuning.md, TEMPO_CHECK_LANG / TEMPO_MIN_MARGIN.
    TEMPO_CHECK_LANG: dict = {"ko": (0.9, 1.1)}
    TEMPO_MIN_MARGIN = -2.0
    #: per language: margin (see _margin) every accepted command needs unless it passes the
    #: tempo check; Korean's English phones let English words through ("dog" heard as 점프)
    #: with the grammar path scoring below the verification path.
    #: See docs/tuning.md, MIN_MARGIN_LANG.
    MIN_MARGIN_LANG: dict = {"ko": 0.0}

    def __init__(self, grammar: Grammar, model_dir: str | None = None,
                 garbage_mass: float = 0.15, min_coverage: float = 0.8,
                 grammar_options: dict | None = None):
        ps = _pocketsphinx()
        self.grammar_options = dict(self.GRAMMAR_OPTIONS if grammar_options is None else grammar_options)
        self.garbage_mass = garbage_mass
        self.min_coverage = min_coverage
        self.ps = ps
        self.grammar = grammar
        self.names: list[str] = []
        self.clips: list[str] = []
        base = Path(model_dir) if model_dir else Path(ps.get_model_path()) / "en-us"
        hmm = base / "en-us" if (base / "en-us").is_dir() else base
        dict_path = next((p for p in (base / "cmudict-en-us.dict", hmm / "cmudict-en-us.dict")
                          if p.is_file()), None)
        if not (hmm / "mdef").is_file() or dict_path is None:
            raise SpeechError(f"pocketsphinx model folder {base} has no acoustic model (mdef) or "
                              f"cmudict-en-us.dict; choose the folder of an en-us model")
        self.hmm, self.dict_path = str(hmm), str(dict_path)
        self.pron = dict(cmudict_pronunciations(self.dict_path))   # a copy: the cached table stays as read
        for word, extra in grammar.pronunciations.items():
            # non-US variants (British "faster" F AA S T AH...); cmudict is American English
            self.pron[word] = self.pron.get(word, []) + [p for p in extra if p not in self.pron.get(word, [])]
        # dictionary + verification LM files for the decoders; removed with the engine
        self.workdir = Path(tempfile.mkdtemp(prefix="voice_anim_ps_"))
        weakref.finalize(self, shutil.rmtree, str(self.workdir), True)
        self.missing_words: list[str] = []
        self.grammar_dec = None
        self.verify_dec = None
        self.verify2_dec = None
        #: decode the verification search beside the grammar search (the rule set below needs
        #: it); False: only on request, through verify_transcript (the fusion engine)
        self.verify = True
        self.tempo_dec = None
        self._audio: list[bytes] = []
        self._second: list[str] | None = None
        self._tempo: list | None = None       # tempo-check commands of this utterance
        self.rebuild()

    def _config(self, **kw):
        return self.ps.Config(hmm=self.hmm, samprate=SAMPLE_RATE, loglevel="FATAL", **kw)

    def _g2p(self, words: Iterable[str]) -> None:
        """Pronunciations for words cmudict lacks: Hangul words (and, in a Korean grammar,
        digits) through the rule-based G2P of :mod:`voice_anim.voice.hangul`, in English phones."""
        for w in words:
            if w in self.pron:
                continue
            if hangul.is_hangul(w) or (self.grammar.lang == "ko" and w.isdigit()):
                prons = hangul.pronounce(w, self.G2P_VARIANTS)
                if prons:
                    self.pron[w] = prons

    #: Hangul G2P pronunciations per word: the primary phones and the variant with the other
    #: choice of each ambiguous phone (see voice_anim.voice.hangul). See docs/tuning.md,
    #: G2P_VARIANTS.
    G2P_VARIANTS = 2
    #: Korean: single syllables (hangul.syllables(**this): 14 initials x 7 vowels x these
    #: codas) join the garbage words, a syllable-level filler for speech the word list does
    #: not cover ({} = off). See docs/tuning.md, SYLLABLE_GARBAGE.
    SYLLABLE_GARBAGE: dict = {"finals": ("", "ㄴ", "ㄹ", "ㅇ")}

    def rebuild(self) -> None:
        names, clips = self.names, self.clips
        words = self.grammar.words(names, clips)
        self._g2p(words | set(self.grammar.garbage(names, clips)))
        self.missing_words = sorted(w for w in words if w not in self.pron)
        phrases = [p for p in self.grammar.phrases(names, clips)
                   if not any(w in self.missing_words for w in p.split())]
        garbage = [w for w in self.grammar.garbage(names, clips) if w in self.pron]
        if self.grammar.lang == "ko" and self.SYLLABLE_GARBAGE:
            extra = [s for s in hangul.syllables(**self.SYLLABLE_GARBAGE)
                     if s not in words and s not in garbage]
            self._g2p(extra)
            garbage += extra
        self.command_words = {w for p in phrases for w in p.split()}
        self.garbage_words = set(garbage)
        # a small dictionary: fast to load, and only these words can come out
        dict_file = self.workdir / "words.dict"
        with open(dict_file, "w", encoding="utf-8") as f:
            for w in sorted(self.command_words | self.garbage_words):
                for i, pron in enumerate(self.pron[w]):
                    f.write(f"{w if i == 0 else f'{w}({i + 1})'} {pron}\n")
        lm_file = self.workdir / "verify.arpa"
        lm_file.write_text(_arpa(phrases, garbage, self.garbage_mass), encoding="utf-8")
        jsgf = "#JSGF V1.0;\ngrammar commands;\npublic <command> = " + " | ".join(phrases) + ";\n"
        # fresh decoders: changing the dictionary of a live pocketsphinx decoder can crash it,
        # and building these takes a fraction of a second
        self.grammar_dec = self._grammar_decoder(dict_file, jsgf)
        self.verify_dec = self.ps.Decoder(self._config(dict=str(dict_file), lm=str(lm_file),
                                                       fwdflat=False, bestpath=False,
                                                       **self.VERIFY_OPTIONS))
        self.verify2_dec = self.ps.Decoder(self._config(dict=str(dict_file), lm=str(lm_file),
                                                        fwdflat=False, bestpath=False,
                                                        **{**self.VERIFY_OPTIONS,
                                                           **self.VERIFY2_OPTIONS}))
        self.tempo_dec = (self._grammar_decoder(dict_file, jsgf)
                          if self.TEMPO_CHECK_LANG.get(self.grammar.lang) else None)

    def _grammar_decoder(self, dict_file: Path, jsgf: str):
        """A decoder of the command grammar (the grammar search, and the tempo check's)."""
        dec = self.ps.Decoder(self._config(dict=str(dict_file), jsgf=None, lm=None,
                                           **self.grammar_options))
        dec.add_jsgf_string("commands", jsgf)
        dec.activate_search("commands")
        return dec

    @staticmethod
    def _decode_whole(dec, pcm: bytes):
        """Hypothesis of ``dec`` on ``pcm`` decoded as one whole utterance (None: nothing)."""
        dec.start_utt()
        dec.process_raw(pcm, False, True)
        dec.end_utt()
        return dec.hyp()

    # Both searches decode the whole utterance at once (which is what makes short commands
    # accurate): at the pause that may end it (speculatively, see Segmenter),
    # or at its end. Files and streams decode the same audio.
    def begin(self) -> None:
        self.grammar_dec.start_utt()
        if self.verify:
            self.verify_dec.start_utt()
        self._audio: list[bytes] = []

    def feed(self, pcm: bytes, full: bool = False) -> None:
        self.grammar_dec.process_raw(pcm, False, full)
        if self.verify:
            self.verify_dec.process_raw(pcm, False, full)
        self._audio.append(pcm)    # for the second verification search, run only when needed

    def _second_opinions(self) -> tuple[str, str, bool]:
        """(1-best of the 6-Gaussian verification search, the verification N-best's first
        entry, whether the grammar search's N-best first entry is the same command), decoded
        lazily: most commands never need them."""
        if self._second is None:
            nbest, agree = "", False
            try:
                top = next(iter(self.verify_dec.nbest()), None)
                nbest = top.hypstr if top is not None else ""
                gtop = next(iter(self.grammar_dec.nbest()), None) if nbest else None
                agree = gtop is not None and self.grammar.parse(
                    gtop.hypstr, self.names, self.clips) == self.grammar.parse(nbest, self.names, self.clips)
            except Exception:  # noqa: BLE001 - no lattice (empty utterance)
                pass
            h = self._decode_whole(self.verify2_dec, b"".join(self._audio))
            self._second = (h.hypstr if h else "", nbest, agree)
        return self._second

    @staticmethod
    def _margin(h1, h2, n_frames: int) -> float | None:
        """Grammar minus verification path score per frame (log-1.0001 units)."""
        if h1 is None or h2 is None or n_frames <= 0:
            return None
        # Hypothesis.score is the exponentiated path score; both searches normalise their
        # scores by the same per-frame best senone, so the difference is comparable
        g, v = max(h1.score, 1e-300), max(h2.score, 1e-300)
        return (math.log(g) - math.log(v)) / math.log(1.0001) / n_frames

    def search(self) -> tuple[str, str, float | None]:
        """End the utterance's two searches -> (grammar transcript, verification transcript,
        margin: grammar minus verification path score per frame). :mod:`.fusion` uses only
        this; :meth:`finish` adds the rule set of the no-download engine."""
        self.grammar_dec.end_utt()
        if self.verify:
            self.verify_dec.end_utt()
        self._second = None
        self._tempo = None
        h1, h2 = self.grammar_dec.hyp(), self.verify_dec.hyp() if self.verify else None
        self.word_frames = sum(sg.end_frame - sg.start_frame + 1 for sg in self.grammar_dec.seg()
                               if re.sub(r"\(\d+\)$", "", sg.word) in self.command_words) if h1 else 0
        said = h1.hypstr if h1 else ""
        heard = h2.hypstr if h2 else ""
        margin = self._margin(h1, h2, self.grammar_dec.n_frames())
        self.last = {"said": said, "heard": heard, "margin": margin}   # for diagnostics
        return said, heard, margin

    #: entries of the grammar search's N-best list looked through by complete_phrase. See
    #: docs/tuning.md, NBEST_COMPLETE.
    NBEST_COMPLETE = 100

    def complete_phrase(self, said: str) -> str:
        """The grammar search's best *complete* phrase: ``said`` (its best path, from
        :meth:`search`) when that parses as a command, else the first entry of its N-best list
        that does (in noise the best path often ends inside a phrase: "go to ..."), else ""."""
        if said and self.grammar.parse(said, self.names, self.clips):
            return said
        for h in itertools.islice(self.grammar_dec.nbest() or (), self.NBEST_COMPLETE):
            if h is None:                # an entry pocketsphinx could not build
                continue
            phrase = " ".join(w for w in re.sub(r"\(\d+\)", "", h.hypstr).split() if not w.startswith(("<", "[")))
            if phrase and self.grammar.parse(phrase, self.names, self.clips):
                return phrase
        return ""

    def verify_transcript(self, pcm: bytes) -> str:
        """The verification search's transcript of a whole utterance, decoded now."""
        h = self._decode_whole(self.verify_dec, pcm)
        return re.sub(r"\(\d+\)", "", h.hypstr) if h else ""

    def audio(self) -> bytes:
        """The current utterance's int16 audio, as decoded (dithered, tail pad included)."""
        return b"".join(self._audio)

    def finish(self):
        said, heard, margin = self.search()
        try:
            return self._decide(said, heard, margin)
        finally:
            self._audio = []

    def _decide(self, said: str, heard: str, margin: float | None):
        grammar_command = self.grammar.parse(said, self.names, self.clips) if said else None
        text, command, conf, reason = self._decide_command(said, heard, margin)
        if command is None or conf < 0.5:
            return text, command, conf, reason
        floor = self.MIN_MARGIN_LANG.get(self.grammar.lang)
        if floor is not None and (margin is None or margin < floor) and not self._tempo_agrees(command):
            return text, command, 0.0, "the grammar path scores below the garbage path"
        # with a tempo check, the verification search overruling the grammar search with
        # another command ("뛰어" -> heard "취소") needs the grammar search to hear that
        # command at both speeds. See docs/tuning.md, TEMPO_CHECK_LANG (heard another command).
        if command != grammar_command and self.TEMPO_CHECK_LANG.get(self.grammar.lang) and \
                not self._tempo_agrees(command):
            return text, command, 0.0, "the verification search heard another command"
        return text, command, conf, reason

    def _decide_command(self, said: str, heard: str, margin: float | None):
        command = self.grammar.parse(said, self.names, self.clips) if said else None
        if command is None:
            # the grammar search ended inside a longer phrase ("follow ..." for "run"); when the
            # verification search heard exactly one whole command, that is the better answer
            heard_command = self.grammar.parse(heard, self.names, self.clips) if heard else None
            if heard_command is not None and said:
                return heard, heard_command, 0.6, ""
            return heard or said, None, 0.0, "out of grammar"
        # coverage: the command's words must span the speech; a command found inside a
        # sentence leaves most voiced frames to silence/filler paths
        coverage = min(1.0, self.word_frames / max(getattr(self, "voiced_frames", 0), 1))
        exact_coverage = self.MIN_COVERAGE_LANG.get(self.grammar.lang, self.MIN_COVERAGE_EXACT)
        min_coverage = max(self.min_coverage, exact_coverage)
        if coverage < exact_coverage:
            return said, command, 0.0, "command covers too little of the speech"
        support = self._confidence(command, said, heard)
        if support < 1.0 and (support < 0.5 or coverage < self.min_coverage):
            # second opinions: another verification search; the verification N-best's top
            # when the grammar search's N-best top is the same command and the grammar path
            # scores above the verification path (a 0.1 s "no" came out as "kick" in all but
            # the verification 1-best, which scored higher with "the")
            alt, nbest, agree = self._second_opinions()
            self.last.update(heard2=alt, nbest=nbest)
            support = max(support, self._confidence(command, said, alt))
            if support < 1.0 and coverage >= self.min_coverage and agree and \
                    margin is not None and margin > 0.0 and \
                    self.grammar.parse(nbest, self.names, self.clips) == command:
                support = 1.0
        if coverage < (exact_coverage if support >= 1.0 else min_coverage):
            return said, command, 0.0, "command covers too little of the speech"
        if support >= 0.5:
            return said, command, support, ""
        # partial support: long commands are rarely produced by chance, so they need less
        n_content = len([w for w in said.split() if w not in self._STOP])
        m_words, m_margin = self.MARGIN_RULE_LANG.get(self.grammar.lang, (3, self.VERIFY_MARGIN))
        if support >= self.SUPPORT_NEEDED[min(max(n_content, 1), 3)] or \
                n_content >= m_words and margin is not None and margin >= m_margin and \
                (n_content >= 3 or self._nbest_shares_word(said)):
            return said, command, 0.5 + support / 2, ""
        # all three verification hypotheses heard exactly one other whole command ("run" that
        # the grammar search took for "slower"), and its words span the speech as the grammar
        # command's would have to: the grammar search is the odd one out
        if coverage >= self.min_coverage and self._verify_coverage() >= self.min_coverage:
            heard_command = self.grammar.parse(heard, self.names, self.clips) if heard else None
            if heard_command is not None and all(
                    h and self.grammar.parse(h, self.names, self.clips) == heard_command
                    for h in self._second_opinions()[:2]):
                return heard, heard_command, 0.6, ""
        if margin is not None and margin > self.TEMPO_MIN_MARGIN and self._tempo_agrees(command):
            return said, command, 0.5 + support / 2, ""
        return said, command, support, "garbage"

    def _tempo_agrees(self, command: dict) -> bool:
        """Whether the grammar search hears ``command`` again in the utterance played at each
        TEMPO_CHECK_LANG speed (resampled: tempo and pitch change together, as in speed
        perturbation); False when the language has no tempo check."""
        heard = self._tempo_commands()
        return bool(heard) and all(c == command for c in heard)

    def _tempo_commands(self) -> list:
        """The grammar search's command at each TEMPO_CHECK_LANG speed ([] without a tempo
        check), decoded once per utterance and only when asked for."""
        if self.tempo_dec is None or not self._audio:    # no tempo check, or no utterance
            return []
        if self._tempo is None:
            x = np.frombuffer(b"".join(self._audio), np.int16).astype(np.float64)
            self._tempo = []
            for f in self.TEMPO_CHECK_LANG[self.grammar.lang]:
                warped = np.interp(np.arange(int(len(x) / f)) * f, np.arange(len(x)), x)
                h = self._decode_whole(self.tempo_dec, warped.astype(np.int16).tobytes())
                self._tempo.append(self.grammar.parse(h.hypstr, self.names, self.clips) if h else None)
        return self._tempo

    def _nbest_shares_word(self, said: str) -> bool:
        """Whether the verification N-best's first entry has a content word of ``said``."""
        nbest = {re.sub(r"\(\d+\)$", "", w) for w in self._second_opinions()[1].split()}
        return any(w in nbest for w in said.split() if w not in self._STOP)

    def _verify_coverage(self) -> float:
        """Share of the voiced frames the verification 1-best's command words span."""
        frames = sum(sg.end_frame - sg.start_frame + 1 for sg in (self.verify_dec.seg() or [])
                     if re.sub(r"\(\d+\)$", "", sg.word) in self.command_words)
        return min(1.0, frames / max(getattr(self, "voiced_frames", 0), 1))

    def _confidence(self, command: dict, said: str, heard: str) -> float:
        """How well the verification transcript supports the grammar's command, 0..1.

        1.0: it is the same phrase; the share of its words the phrase covers when it contains
        the same command among other (garbage) words; otherwise half the share of the
        command's content words it contains (so < 0.5: rejected at the default threshold).
        """
        if self.grammar.parse(heard, self.names, self.clips) == command:
            return 1.0
        for cover in (0.99, 0.75, 0.6, 0.5):
            if self.grammar.parse(heard, self.names, self.clips, loose=True,
                                  min_coverage=cover) == command:
                return cover
        return 0.49 * self._phone_similarity(said, heard)

    def _phones(self, text: str) -> list[str]:
        out: list[str] = []
        for w in text.split():
            prons = self.pron.get(re.sub(r"\(\d+\)$", "", w))
            if prons:
                out += prons[0].split()
        return out

    def _phone_similarity(self, said: str, heard: str) -> float:
        """difflib ratio of the two transcripts' phone strings ("slower" ~ "slow the")."""
        a, b = self._phones(said), self._phones(heard)
        if not a or not b:
            return 0.0
        return difflib.SequenceMatcher(None, a, b, autojunk=False).ratio()


def _arpa(phrases: list[str], garbage: list[str], garbage_mass: float = 0.3) -> str:
    """Bigram ARPA text: command phrases as word chains plus garbage words as free unigrams."""
    cmd_words = sorted({w for p in phrases for w in p.split()})
    follow: dict[str, set[str]] = {}
    for p in phrases:
        ws = ["<s>"] + p.split() + ["</s>"]
        for a, b in itertools.pairwise(ws):
            follow.setdefault(a, set()).add(b)
    uni = {w: (1.0 - garbage_mass) / max(len(cmd_words), 1) for w in cmd_words}
    for w in garbage:
        uni[w] = garbage_mass / max(len(garbage), 1)
    bigrams = [(a, b, 0.9 / len(bs)) for a, bs in follow.items() for b in sorted(bs)]
    lines = ["\\data\\", f"ngram 1={len(uni) + 2}", f"ngram 2={len(bigrams)}", "", "\\1-grams:",
             "-99 <s> -1.0", f"{math.log10(0.2):.4f} </s> 0"]
    lines += [f"{math.log10(p * 0.8):.4f} {w} {-0.5 if w in follow else 0.0:.4f}" for w, p in uni.items()]
    lines += ["", "\\2-grams:"]
    lines += [f"{math.log10(p):.4f} {a} {b}" for a, b, p in bigrams]
    lines += ["", "\\end\\", ""]
    return "\n".join(lines)

