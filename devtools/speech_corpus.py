"""The speech evaluation corpus: several synthesizers, noise, near-miss sentences, real speech,
and a tuning / report split by speaker that nothing measured can move.

    from devtools import speech_corpus
    for item in speech_corpus.items("en", split="tuning"):          # or split="report"
        item.samples        # int16 16 kHz mono, synthesized (and noise-mixed) on first use
        item.expected       # the grammar command, or None for speech that must trigger nothing

Sources (``Item.source``):

* ``espeak``, ``flite``, ``festival``: the grammar's phrases said by each voice, clean, with
  noise at 15 dB SNR (every phrase) and at 5 dB (every other phrase); near-miss sentences (share
  a word with a command, are none: "turn on the light", "select the cube"); read sentences.
  flite's and festival's voices are built from recordings of real speakers (CMU ARCTIC slt, awb,
  rms; Kevin Lenzo's kal; ked); espeak-ng is formant synthesis with several voices, speeds and
  pitches. Korean has espeak-ng only (no other Korean synthesizer is packaged here).
* ``speech_commands``: the real one-second clips of ``../shared/voice`` (Speech Commands
  dataset, P. Warden, CC BY 4.0): "stop" is a command; the words that are parts of commands
  (left, right, go, one, ...) and all other words must trigger nothing.
* ``pocketsphinx-testdata`` (Debian package, BSD-2: read LibriVox sentences, card names, "go
  forward ten meters") and ``alsa`` (alsa-utils' speaker-test voice, GPL-2: "front left", "rear
  right", ...): real speech that must trigger nothing. The TIDIGITS files of
  pocketsphinx-testdata are not used (LDC licence).
* ``noise``: noise only (pink, white, babble), must trigger nothing.

**The split** (:func:`split_table`) is decided by the speaker alone. A speaker is a synthesizer
voice configuration, or the real person behind a voice: flite's ``slt`` and festival's
``us-slt-hts`` are both ARCTIC slt, flite's ``kal``/``kal16`` and festival's ``kal_diphone`` are
all Kevin Lenzo, so one person is never in both splits. Each group of speakers (each language's
new espeak-ng voices; the flite/festival people; the Speech Commands speakers who say "stop";
the other Speech Commands speakers; the other real speakers) is dealt in the order of
``sha1(SPLIT_SALT + speaker)``: 1st, 3rd, ... to report, the others to tuning. espeak-ng voices
that the project measured or tuned on before this corpus existed (``SEEN_ESPEAK``) are always
tuning, and so are the Speech Commands speakers that a choice looked at before the split existed
(:func:`looked_at`): a speaker only ever moves from report to tuning. Only the tuning split may
be looked at for any choice; docs/tuning.md, "The evaluation
corpus", says the same.

Noise (:func:`mix`): the noise is scaled so that its power over the whole item is ``snr_db``
below the speech's power over the speech span. Kinds: pink (1/f), babble (five overlapping
streams of other read speech) and white; noisy items alternate pink and babble by seed.

Synthesized clean speech is cached under ``~/.cache/voice_anim/speech_corpus/``
(``VOICE_ANIM_CORPUS_CACHE`` overrides it), keyed by synthesizer, its version, the voice and its
parameters and the text; noise is mixed on load (cheap and seeded), so generation is paid once.
Every item is 16 kHz mono int16 with 0.4 s of silence before the speech and 0.6 s after.
"""
from __future__ import annotations

import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from devtools import audio

RATE = 16000
PAD = (0.4, 0.6)
SPLITS = ("tuning", "report")
#: changing the salt re-deals every speaker: never change it after measuring anything
SPLIT_SALT = "voice_anim-speech-split-1"
#: bump when the way items are made changes (invalidates the cache)
CORPUS_FORMAT = 1
SNRS = (None, 15.0, 5.0)
QUICK_EVERY = 8
SC_PREFIX = "speech_commands:"
OTHER_REAL_SPEAKERS = ("librivox:austen-reader", "pocketsphinx:cards-speaker",
                       "pocketsphinx:goforward-speaker", "alsa:speaker-test")
PS_TESTDATA = Path("/usr/share/pocketsphinx/test/data")
ALSA_SOUNDS = Path("/usr/share/sounds/alsa")


# -- voices ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Voice:
    """One synthesizer voice configuration; ``speaker`` decides its split."""

    synth: str                 # "espeak" | "flite" | "festival"
    name: str                  # the synthesizer's voice name
    speaker: str               # the person (or espeak configuration) behind it
    params: tuple = ()         # synthesizer parameters, e.g. (("speed", 150), ("pitch", 40))

    @property
    def label(self) -> str:
        extra = ",".join(f"{k}={v}" for k, v in self.params)
        return f"{self.synth}:{self.name}" + (f"({extra})" if extra else "")


def _espeak(name: str, speed: int, pitch: int = 50) -> Voice:
    return Voice("espeak", name, f"espeak:{name}:s{speed}:p{pitch}", (("speed", speed), ("pitch", pitch)))


#: espeak-ng voices measured or tuned on before this corpus (bench/bench_speech.py's old voices
#: and its "unseen" ones): always in the tuning split
SEEN_ESPEAK = {"en": [_espeak(v, s) for v, s in audio.EN_VOICES],
               "ko": [_espeak(v, s) for v, s in audio.KO_VOICES + [("ko+m5", 150), ("ko+f5", 170)]]}
NEW_ESPEAK = {
    "en": [_espeak("en-gb-x-rp+m2", 150, 40), _espeak("en-gb-x-gbclan+f1", 165, 60),
           _espeak("en-gb-x-gbcwmd+m4", 145, 50), _espeak("en-us+klatt2", 160, 45),
           _espeak("en+f5", 180, 70), _espeak("en-us+m1", 135, 35), _espeak("en-029+f2", 175, 55),
           _espeak("en-gb-scotland+m6", 155, 30), _espeak("en-us-nyc+m5", 170, 50),
           _espeak("en-gb+Andy", 160, 50)],
    "ko": [_espeak("ko+m1", 150, 40), _espeak("ko+f1", 160, 65), _espeak("ko+m2", 175, 50),
           _espeak("ko+klatt", 150, 50), _espeak("ko+m4", 135, 55), _espeak("ko+m6", 160, 45),
           _espeak("ko+klatt3", 145, 50), _espeak("ko+Annie", 170, 60), _espeak("ko+Andy", 155, 50),
           _espeak("ko+michael", 165, 40)],
}
FLITE = [Voice("flite", "awb", "arctic-awb"), Voice("flite", "rms", "arctic-rms"),
         Voice("flite", "slt", "arctic-slt"), Voice("flite", "kal16", "kal"), Voice("flite", "kal", "kal")]
FESTIVAL = [Voice("festival", "cmu_us_slt_arctic_hts", "arctic-slt"),
            Voice("festival", "kal_diphone", "kal"), Voice("festival", "ked_diphone", "ked")]
#: speaking-rate variants for flite / festival voices, rotated over the phrases (1.0 = default)
STRETCHES = (1.0, 1.2, 0.85)


def voices(lang: str) -> list[Voice]:
    """Every synthesizer voice of ``lang``, both splits."""
    out = list(SEEN_ESPEAK.get(lang, [])) + list(NEW_ESPEAK.get(lang, []))
    return out + (FLITE + FESTIVAL if lang == "en" else [])


def _rank(speaker: str) -> bytes:
    return hashlib.sha1((SPLIT_SALT + speaker).encode()).digest()


def deal(speakers: Iterable[str]) -> dict[str, str]:
    """Deal one group of speakers to the splits: ordered by ``sha1(SPLIT_SALT + id)``, the 1st,
    3rd, 5th ... go to report, the others to tuning (so a group is split evenly)."""
    ordered = sorted(set(speakers), key=_rank)
    return {s: SPLITS[(i + 1) % 2] for i, s in enumerate(ordered)}


@functools.lru_cache(maxsize=1)
def split_table() -> dict[str, str]:
    """speaker -> split, for every speaker of the corpus, dealt group by group: each language's
    new espeak-ng voices; the real speakers behind flite and festival; the Speech Commands
    speakers who say "stop"; the other Speech Commands speakers; the other real speakers.
    The espeak-ng voices measured before (``SEEN_ESPEAK``) are tuning."""
    table = {v.speaker: "tuning" for vs in SEEN_ESPEAK.values() for v in vs}
    for vs in NEW_ESPEAK.values():
        table.update(deal(v.speaker for v in vs))
    table.update(deal(v.speaker for v in FLITE + FESTIVAL))
    sc = {w: {SC_PREFIX + speech_commands_speaker(p) for p in audio.speech_command_clips(w)}
          for w in (sorted(p.name for p in audio.SPEECH_COMMANDS.iterdir())
                    if audio.SPEECH_COMMANDS.is_dir() else [])}
    stop = sc.get("stop", set())
    table.update(deal(stop))
    table.update(deal(set().union(*sc.values()) - stop if sc else ()))
    table.update(deal(OTHER_REAL_SPEAKERS))
    # speakers an earlier choice looked at move to tuning (never the other way round)
    table.update({s: "tuning" for s in table if looked_at(s)})
    return table


def looked_at(speaker: str) -> bool:
    """A speaker that a choice looked at before the split existed: the Speech Commands speakers
    whose id is an even hex number were the fusion engine's development set (docs/tuning.md,
    "Whisper fusion engine")."""
    if not speaker.startswith(SC_PREFIX):
        return False
    sid = speaker[len(SC_PREFIX):]
    try:
        return int(sid, 16) % 2 == 0
    except ValueError:
        return False


def split_of(speaker: str) -> str:
    """'tuning' or 'report' (see :func:`split_table`); a speaker not in the corpus is dealt alone
    by the first byte of its hash."""
    known = split_table().get(speaker)
    return known or SPLITS[_rank(speaker)[0] % 2]


# -- texts -------------------------------------------------------------------------------------
PHRASES = {
    "en": ["walk", "run", "stop", "turn left", "turn right", "turn around", "go to the target",
           "add an obstacle", "remove obstacle", "select character one", "select character two",
           "select character three", "select all", "follow character one", "faster", "slower",
           "jump", "kick", "dance", "wave", "undo", "start running", "play wave", "remove the obstacle"],
    "ko": ["걸어", "뛰어", "멈춰", "왼쪽 돌아", "오른쪽 돌아", "목표로 가", "장애물 추가",
           "캐릭터 둘 선택", "점프", "발차기", "빨리", "천천히", "취소", "정지", "모두 선택", "캐릭터 하나 따라가"],
}
#: everyday sentences that share a word with a command and are none (``SOUND_ALIKE``: none
#: shared, but they sound like one)
NEAR_MISS = {
    "en": ["turn up the volume", "turn on the light", "turn off the oven", "turn the page",
           "select the camera", "select the cube", "select a different file", "play it again",
           "play the animation", "play some music", "walk me through it", "walk the dog",
           "run the render", "run the tests again", "go home", "go to sleep", "go to the kitchen",
           "open the timeline", "how are you", "stop by my office later", "don't stop now",
           "add a new keyframe", "add some salt", "remove the background", "remove the old files",
           "follow the instructions", "follow me", "the character looks great", "the target audience",
           "on the left side", "right now", "all right", "everyone is here", "jump to the end",
           "kick off the meeting", "wave goodbye", "a faster computer", "slower than usual",
           "the obstacle course", "one more time", "two of them", "go ahead", "undo the knot",
           "a dance class", "turn down the heat", "select two files", "let's go to the target range",
           "run a quick check", "we ran out of milk", "character three is missing"],
    "ko": ["왼쪽 창문 좀 열어 줘", "오른쪽에 뭐가 있어요", "목표로 가는 길이 멀어요", "장애물 경주 보러 가자",
           "캐릭터가 귀엽네요", "점프 수트를 샀어요", "천천히 먹어요", "빨리 오세요", "약속이 취소됐어요",
           "선택은 네가 해", "모두 모여 주세요", "춤 배우고 싶어요", "손 씻고 와", "걸어서 학교에 가요",
           "뛰어난 학생이에요", "멈춰 있는 시계", "돌아가신 할머니", "뒤로 가기 버튼", "따라가 보면 알아요",
           "추가 요금이 있어요", "삭제된 파일", "속도가 너무 느려요", "하나 둘 셋 넷", "전체 회의가 있어요"],
}
SOUND_ALIKE = {"how are you", "we ran out of milk"}
SENTENCES = {"en": audio.EN_OUT_OF_GRAMMAR, "ko": audio.KO_OUT_OF_GRAMMAR}
#: Speech Commands words that are parts of commands: negatives said alone
PART_WORDS = ["follow", "left", "right", "one", "two", "three", "go", "forward", "backward"]
#: text of the babble streams (no command words)
BABBLE_TEXT = ["the weather is nice today and we could go for a picnic later",
               "I think the meeting was moved to thursday afternoon",
               "she bought some bread and cheese at the market",
               "the train was late again this morning",
               "could you tell me where the library is",
               "we watched a long movie about the ocean"]


# -- items -------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Item:
    """One utterance of the corpus (compared and hashed by identity)."""

    source: str                # "espeak" | "flite" | "festival" | "speech_commands" | ...
    voice: str                 # voice label (synthesizer:voice(params)) or real clip id
    speaker: str               # the split key
    split: str                 # "tuning" | "report"
    lang: str
    kind: str                  # "command" | "near-miss" | "sentence" | "word" | "noise"
    text: str                  # what was said ("" for noise)
    expected: dict | None      # the command it means; None: must trigger nothing
    snr_db: float | None = None
    noise: str | None = None   # "pink" | "babble" | "white" (noise mixed in), None = as made
    seed: int = 0
    row: str = ""              # the benchmark's table row
    _make: tuple = field(default=(), repr=False, compare=False)   # how to make the clean signal

    @property
    def samples(self) -> np.ndarray:
        """16 kHz mono int16: made (or read from the cache) now, noise mixed in."""
        clean, span = _clean(self._make)
        if self.snr_db is None and self.noise is None:
            return _to_int16(clean)
        if self.snr_db is None:                      # noise only
            return _to_int16(noise_signal(len(clean), self.noise, self.seed) * 600.0)
        return _to_int16(mix(clean, self.snr_db, self.noise, self.seed, span)[0])


def _to_int16(x: np.ndarray) -> np.ndarray:
    return np.clip(np.round(x), -32768, 32767).astype(np.int16)


def items(lang: str, split: str = "tuning", sources: Iterable[str] | None = None,
          kinds: Iterable[str] | None = None, quick: bool = False) -> list[Item]:
    """The corpus items of ``lang`` in ``split`` ("tuning", "report" or "all"), optionally only
    some ``sources`` / ``kinds``. ``quick``: every ``QUICK_EVERY``-th item of each table row (a smoke run).
    Nothing is synthesized until ``Item.samples`` is read (see :func:`prepare`)."""
    if split not in SPLITS + ("all",):
        raise ValueError(f"split must be one of tuning, report, all; got {split!r}")
    from voice_anim.voice.grammar import load_grammar
    grammar = load_grammar(lang)
    out = list(_synth_items(lang, grammar)) + list(_real_items(lang)) + list(_noise_items(lang))
    want_sources, want_kinds = set(sources or ()), set(kinds or ())
    out = [it for it in out if (split == "all" or it.split == split)
           and (not want_sources or it.source in want_sources) and (not want_kinds or it.kind in want_kinds)]
    if quick:
        seen: dict[str, int] = {}
        kept = []
        for it in out:
            seen[it.row] = seen.get(it.row, -1) + 1
            if seen[it.row] % QUICK_EVERY == 0:
                kept.append(it)
        out = kept
    return out


def addressed(it: Item, word: str) -> Item | None:
    """The same synthesized command said after the attention word ("blender, walk"): same
    voice, noise and seed, same expected command. None for an item that is not a synthesized
    command (a real recording cannot be re-said)."""
    if it.kind != "command" or not it._make or it._make[0] != "synth":
        return None
    return replace(it, text=f"{word} {it.text}", _make=it._make[:-1] + (f"{word}, {it._make[-1]}",))


def prepare(its: Iterable[Item], progress=None) -> None:
    """Synthesize (cache) every item's clean speech now; ``progress(i, n)`` is called as it goes."""
    its = list(its)
    for i, it in enumerate(its):
        _clean(it._make)
        if progress:
            progress(i + 1, len(its))


def _snr_label(snr: float | None) -> str:
    return "clean" if snr is None else f"{snr:g} dB"


def _synth_items(lang: str, grammar) -> Iterator[Item]:
    by_synth: dict[tuple[str, str], list[Voice]] = {}
    for v in voices(lang):
        by_synth.setdefault((v.synth, split_of(v.speaker)), []).append(v)
    for (synth, split), vs in sorted(by_synth.items()):
        for vi, v in enumerate(vs):
            for pi, text in enumerate(PHRASES[lang]):
                make = _make_synth(v, text, pi)
                for snr in SNRS:
                    if snr == 5.0 and (pi + vi) % 2:
                        continue
                    seed = _seed(v.label, text, snr)
                    yield Item(synth, v.label, v.speaker, split, lang, "command", text,
                               grammar.parse(text), snr, None if snr is None else ("pink", "babble")[seed % 2],
                               seed, f"{synth} {_snr_label(snr)}", make)
        # near-misses and read sentences: each said once per synthesizer and split, voices rotated
        for kind, texts, row in (("near-miss", NEAR_MISS[lang], f"near-miss {synth}"),
                                 ("sentence", SENTENCES[lang], f"sentences {synth}")):
            for ti, text in enumerate(texts):
                v = vs[ti % len(vs)]
                yield Item(synth, v.label, v.speaker, split, lang, kind, text, None, row=row,
                           _make=_make_synth(v, text, ti))


def _make_synth(v: Voice, text: str, index: int) -> tuple:
    """The recipe of one synthesized clean utterance (also its cache key)."""
    params = dict(v.params)
    if v.synth != "espeak":
        params["stretch"] = STRETCHES[index % len(STRETCHES)]
    return ("synth", v.synth, v.name, tuple(sorted(params.items())), text)


def _seed(*parts) -> int:
    return int.from_bytes(hashlib.sha1(repr(parts).encode()).digest()[:4], "little")


def speech_commands_speaker(path: str | os.PathLike) -> str:
    """The speaker id of a Speech Commands clip: the file name before ``_nohash_``."""
    return Path(path).name.split("_nohash_")[0]


def _real_items(lang: str) -> Iterator[Item]:
    words = sorted(p.name for p in audio.SPEECH_COMMANDS.iterdir()) if audio.SPEECH_COMMANDS.is_dir() else []
    for word in words:
        if word == "stop" and lang == "en":
            kind, row, expected = "command", "real stop", {"action": "stop"}
        elif word in PART_WORDS:
            kind, row, expected = "word", "real part-words", None
        else:
            kind, row, expected = "word", "real other words", None
        for path in audio.speech_command_clips(word):
            spk = SC_PREFIX + speech_commands_speaker(path)
            yield Item("speech_commands", f"{word}/{Path(path).name}", spk, split_of(spk), lang, kind,
                       word, expected, row=row, _make=("file", path))
    yield from _testdata_items(lang)


def _testdata_items(lang: str) -> Iterator[Item]:
    """Real speech of Debian packages (pocketsphinx-testdata, alsa-utils): must trigger nothing."""
    clips = []
    lib = PS_TESTDATA / "librivox"
    if (lib / "transcription").is_file():
        for line in (lib / "transcription").read_text().splitlines():
            text, _, fid = line.replace("<s>", "").replace("</s>", "").rpartition("(")
            clips.append(("librivox:austen-reader", lib / f"{fid.strip(') ')}.wav", text.strip()))
    cards = PS_TESTDATA / "cards"
    if (cards / "cards.transcription").is_file():
        for line in (cards / "cards.transcription").read_text().splitlines():
            text, _, fid = line.replace("<s>", "").replace("</s>", "").rpartition("(")
            clips.append(("pocketsphinx:cards-speaker", cards / f"{fid.strip(') ')}.wav", text.strip()))
    if (PS_TESTDATA / "goforward.raw").is_file():
        clips.append(("pocketsphinx:goforward-speaker", PS_TESTDATA / "goforward.raw", "go forward ten meters"))
    for path in sorted(ALSA_SOUNDS.glob("*.wav")) if ALSA_SOUNDS.is_dir() else []:
        if path.stem != "Noise":
            clips.append(("alsa:speaker-test", path, path.stem.replace("_", " ").lower()))
    for speaker, path, text in clips:
        source = "alsa" if speaker.startswith("alsa") else "pocketsphinx-testdata"
        row = "real near-miss (alsa)" if source == "alsa" else "real read sentences"
        yield Item(source, path.name, speaker, split_of(speaker), lang, "sentence", text, None,
                   row=row, _make=("file", str(path)))


def _noise_items(lang: str) -> Iterator[Item]:
    for split in SPLITS:
        for i, kind in enumerate(("pink", "babble", "white", "pink", "babble", "white")):
            seed = _seed(lang, split, i)
            yield Item("noise", f"noise:{kind}", f"noise:{split}", split, lang, "noise", "", None,
                       None, kind, seed, "noise only", ("silence", 1.0 + 0.5 * (i % 3)))


# -- making signals ------------------------------------------------------------------------------
def cache_dir() -> Path:
    base = os.environ.get("VOICE_ANIM_CORPUS_CACHE")
    path = Path(base) if base else Path.home() / ".cache" / "voice_anim" / "speech_corpus"
    path.mkdir(parents=True, exist_ok=True)
    return path


@functools.lru_cache(maxsize=None)
def synth_version(synth: str) -> str:
    """The installed synthesizer's version line (part of the cache key)."""
    exe, arg = {"espeak": ("espeak-ng", "--version"), "flite": ("flite", "--version"),
                "festival": ("festival", "--version")}[synth]
    if shutil.which(exe) is None:
        raise RuntimeError(f"{exe} is not installed (./run setup installs {_PACKAGE[synth]})")
    out = subprocess.run([exe, arg], capture_output=True, text=True, check=False)
    return " ".join((out.stdout + out.stderr).split())[:200]


_PACKAGE = {"espeak": "espeak-ng", "flite": "flite",
            "festival": "festival festvox-us-slt-hts festvox-kallpc16k festvox-kdlpc16k"}


@functools.lru_cache(maxsize=4096)
def _clean(make: tuple) -> tuple[np.ndarray, tuple[int, int]]:
    """(float64 16 kHz signal with PAD silence around the speech, (speech start, end) samples)."""
    kind = make[0]
    if kind == "silence":
        n = int(make[1] * RATE)
        return np.zeros(n), (0, n)
    if kind == "file":
        x = _read_any(make[1])
        return x, (0, len(x))
    speech = _synth_cached(make)
    a, b = int(PAD[0] * RATE), int(PAD[1] * RATE)
    return np.concatenate([np.zeros(a), speech, np.zeros(b)]), (a, a + len(speech))


def _read_any(path: str) -> np.ndarray:
    if path.endswith(".raw"):                        # pocketsphinx test data: 16 kHz s16le
        return np.fromfile(path, "<i2").astype(np.float64)
    x, rate = audio.read_wav(path)
    return audio._resample(x, rate, RATE)


def _synth_cached(make: tuple) -> np.ndarray:
    _, synth, name, params, text = make
    key = hashlib.sha1(repr((CORPUS_FORMAT, synth_version(synth), name, params, text, RATE)).encode())
    out = cache_dir() / synth / f"{key.hexdigest()[:20]}.wav"
    if out.exists():
        return audio.read_wav(out)[0].astype(np.float64)
    out.parent.mkdir(parents=True, exist_ok=True)
    x, rate = _run_synth(synth, name, dict(params), text)
    x = audio._resample(x, rate, RATE)
    lo, hi = audio.speech_bounds(x)
    x = np.clip(np.round(x[int(lo * RATE): int(hi * RATE)]), -32768, 32767)
    if len(x) == 0:
        raise RuntimeError(f"{synth} voice {name} said nothing for {text!r}")
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    audio.write_wav(tmp, x)
    os.replace(tmp, out)                             # atomic: other processes read the cache too
    return x


def _run_synth(synth: str, name: str, params: dict, text: str) -> tuple[np.ndarray, int]:
    with tempfile.TemporaryDirectory(prefix="voice_anim_corpus_") as tmp:
        wav = Path(tmp) / "out.wav"
        stretch = params.get("stretch", 1.0)
        if synth == "espeak":
            cmd = ["espeak-ng", "-v", name, "-s", str(params["speed"]), "-p", str(params["pitch"]),
                   "-w", str(wav), text]
        elif synth == "flite":
            cmd = ["flite", "-voice", name, "--setf", f"duration_stretch={stretch}", "-t", text, "-o", str(wav)]
        else:
            (Path(tmp) / "text.txt").write_text(text + "\n")
            # the HTS voice ignores Duration_Stretch: its variants get sox's tempo below
            cmd = ["text2wave", "-eval", f"(voice_{name})", "-eval", f"(Parameter.set 'Duration_Stretch {stretch})",
                   "-o", str(wav), str(Path(tmp) / "text.txt")]
        subprocess.run(cmd, capture_output=True, check=True)
        if synth == "festival" and name.endswith("_hts") and stretch != 1.0:
            fast = Path(tmp) / "tempo.wav"
            subprocess.run(["sox", str(wav), str(fast), "tempo", "-s", f"{1.0 / stretch:.4f}"],
                           capture_output=True, check=True)
            wav = fast
        x, rate = audio.read_wav(wav)
    return x.astype(np.float64), rate


# -- noise -----------------------------------------------------------------------------------------
def noise_signal(n: int, kind: str, seed: int) -> np.ndarray:
    """``n`` samples of unit-RMS noise: pink, white or babble (a random window of the babble bed)."""
    rng = np.random.default_rng(seed)
    if kind == "babble":
        bed = babble_bed()
        reps = int(np.ceil(n / len(bed))) + 1
        start = int(rng.integers(0, len(bed)))
        x = np.tile(bed, reps)[start:start + n]
    else:
        x = audio.make_noise(n, rng, kind)
    return x / (np.sqrt((x ** 2).mean()) + 1e-12)


@functools.lru_cache(maxsize=1)
def babble_bed(seconds: float = 30.0) -> np.ndarray:
    """Five streams of read speech (flite and espeak-ng voices) overlapped: a room of talkers."""
    n = int(seconds * RATE)
    bed = np.zeros(n)
    speakers = [Voice("flite", "awb", ""), Voice("flite", "rms", ""), Voice("flite", "slt", ""),
                _espeak("en-us", 170), _espeak("en-gb+f2", 150)]
    for si, v in enumerate(speakers):
        stream, t = np.zeros(n), int(si * 0.37 * RATE)
        for k in range(len(BABBLE_TEXT) * 2):
            text = BABBLE_TEXT[(k + si) % len(BABBLE_TEXT)]
            x = _synth_cached(_make_synth(v, text, 0))
            x = x / (np.sqrt((x ** 2).mean()) + 1e-12)
            end = min(n, t + len(x))
            stream[t:end] += x[: end - t]
            t = end + int(0.15 * RATE)
            if t >= n:
                break
        bed += stream
    return bed / np.sqrt((bed ** 2).mean())


def mix(clean: np.ndarray, snr_db: float, kind: str, seed: int,
        span: tuple[int, int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(clean + noise, noise): noise power over the whole signal = speech power over ``span``
    (default: all of it) minus ``snr_db``."""
    a, b = span or (0, len(clean))
    p_speech = float((np.asarray(clean[a:b], np.float64) ** 2).mean())
    noise = noise_signal(len(clean), kind, seed) * np.sqrt(p_speech / 10 ** (snr_db / 10))
    return clean + noise, noise


# -- command line ----------------------------------------------------------------------------------
def summary(its: Iterable[Item]) -> str:
    """Rows x splits item counts, and the speakers per split."""
    its = list(its)
    rows = sorted({it.row for it in its})
    lines = [f"{'row':<28} {'tuning':>7} {'report':>7}"]
    for row in rows:
        n = [sum(it.row == row and it.split == s for it in its) for s in SPLITS]
        lines.append(f"{row:<28} {n[0]:>7} {n[1]:>7}")
    for s in SPLITS:
        spk = sorted({it.speaker for it in its if it.split == s and it.source != "noise"})
        lines.append(f"{s} speakers ({len(spk)}): " + ", ".join(
            x for x in spk if not x.startswith(SC_PREFIX)) + f" + {sum(x.startswith(SC_PREFIX) for x in spk)} "
            "Speech Commands speakers")
    return "\n".join(lines)


def main(argv=None) -> int:
    import argparse
    ap = argparse.ArgumentParser(description="List (and with --prepare synthesize) the speech corpus.")
    ap.add_argument("--lang", default="both", choices=("en", "ko", "both"))
    ap.add_argument("--split", default="all", choices=SPLITS + ("all",))
    ap.add_argument("--prepare", action="store_true", help="synthesize every item into the cache")
    args = ap.parse_args(argv)
    for lang in (("en", "ko") if args.lang == "both" else (args.lang,)):
        its = items(lang, args.split)
        print(f"== {lang}: {len(its)} items ==\n{summary(its)}")
        if args.prepare:
            t0 = time.perf_counter()
            prepare(its)
            print(f"prepared {len(its)} items in {time.perf_counter() - t0:.0f} s (cache {cache_dir()})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
