"""Real test audio: espeak-ng synthesis, noise, and the Speech Commands clips.

Used by the speech tests, by ``bench/bench_voice_blender.py`` and the latency part of
``bench/bench_speech.py``, and by ``devtools/speech_corpus.py`` (the evaluation corpus: more
synthesizers, babble noise, near-misses, real speech, and the tuning / report split).
Synthesized WAVs are cached in a temp folder per user (``VOICE_ANIM_AUDIO_CACHE`` overrides it),
keyed by text, voice, speed, noise and seed, so a session synthesizes each utterance once. Every
file is 16 kHz mono int16 with silence around the speech, like a push-to-talk or VAD segment.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import wave
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from devtools.paths import VOICE

RATE = 16000
SPEECH_COMMANDS = Path(os.environ.get("VOICE_ANIM_SPEECH_COMMANDS", VOICE / "speech_commands"))

#: (espeak-ng voice, words per minute): six+ different synthetic speakers for English.
EN_VOICES = [("en-us", 165), ("en-gb", 150), ("en+f3", 175), ("en+m7", 140),
             ("en-us+f2", 190), ("en-gb-scotland", 160), ("en-029+m3", 155), ("en-us-nyc+f4", 170)]
#: Korean: espeak-ng has one Korean voice; variants change pitch / timbre.
KO_VOICES = [("ko", 160), ("ko+f3", 150), ("ko+m7", 140), ("ko+f2", 180),
             ("ko+m3", 170), ("ko+f4", 130)]

#: Read speech that is not a command (some share words with commands on purpose).
EN_OUT_OF_GRAMMAR = [
    "the weather is nice today",
    "can you hear me",
    "I think we should have lunch soon",
    "where did I put my keys",
    "this is a test of the microphone",
    "let me check the email first",
    "what time is the meeting",
    "the dog is walking in the park",
    "I left my phone in the car",
    "how are you doing",
    "turn the music down please",
    "hello there",
    "that looks really good",
    "we need more coffee",
    "open the window",
    "my name is John",
]
KO_OUT_OF_GRAMMAR = [
    "오늘 날씨가 좋네요",
    "안녕하세요",
    "점심 먹으러 갈까요",
    "지금 몇 시예요",
    "커피 한 잔 주세요",
    "이거 정말 좋아요",
    "내일 다시 만나요",
    "전화 좀 해 주세요",
    "창문을 열어 주세요",
    "감사합니다",
    "나는 학생입니다",
    "집에 가고 싶어요",
]
#: Speech Commands words that are no command of ours (must trigger nothing).
NON_COMMAND_WORDS = ["yes", "no", "up", "down", "on", "off", "happy", "sheila", "wow", "zero",
                     "four", "five", "bed", "bird", "cat", "dog", "house", "marvin", "tree"]


@dataclass
class Utterance:
    path: str              # 16 kHz mono int16 WAV
    text: str              # what was said
    voice: str
    speed: int
    snr_db: float | None   # None = clean
    speech_start: float    # seconds: first / last sample above the clean signal's energy gate
    speech_end: float


def cache_dir() -> Path:
    base = os.environ.get("VOICE_ANIM_AUDIO_CACHE")
    path = Path(base) if base else Path(tempfile.gettempdir()) / f"voice_anim_audio_{os.getuid()}"
    path.mkdir(parents=True, exist_ok=True)
    return path


def have_espeak() -> bool:
    return shutil.which("espeak-ng") is not None


def read_wav(path: str | os.PathLike) -> tuple[np.ndarray, int]:
    with wave.open(str(path), "rb") as w:
        rate, width, channels = w.getframerate(), w.getsampwidth(), w.getnchannels()
        raw = w.readframes(w.getnframes())
    assert width == 2, path
    data = np.frombuffer(raw, np.int16).reshape(-1, channels)[:, 0]
    return data, rate


def write_wav(path: str | os.PathLike, samples: np.ndarray, rate: int = RATE) -> None:
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(np.asarray(samples, np.int16).tobytes())


def _resample(x: np.ndarray, src: int, dst: int) -> np.ndarray:
    if src == dst:
        return x.astype(np.float64)
    from scipy.signal import resample_poly
    g = np.gcd(src, dst)
    return resample_poly(x.astype(np.float64), dst // g, src // g)


def speech_bounds(x: np.ndarray, rate: int = RATE) -> tuple[float, float]:
    """First and last 10 ms frame whose energy is within 35 dB of the loudest frame."""
    hop = rate // 100
    n = len(x) // hop
    if n == 0:
        return 0.0, 0.0
    e = (x[: n * hop].astype(np.float64).reshape(n, hop) ** 2).mean(axis=1) + 1e-9
    on = np.nonzero(10 * np.log10(e / e.max()) > -35)[0]
    return float(on[0] * hop / rate), float((on[-1] + 1) * hop / rate)


def synth(text: str, voice: str = "en-us", speed: int = 160, snr_db: float | None = None,
          pad: tuple[float, float] = (0.4, 0.6), seed: int = 0, noise: str = "pink",
          gain: float = 1.0) -> Utterance:
    """Say ``text`` with espeak-ng; optionally mix noise at ``snr_db`` (relative to speech)."""
    key = hashlib.sha1(repr((text, voice, speed, snr_db, pad, seed, noise, gain)).encode()).hexdigest()[:16]
    out = cache_dir() / f"{key}.wav"
    meta = out.with_suffix(".txt")
    if out.exists() and meta.exists():
        start, end = map(float, meta.read_text().split())
        return Utterance(str(out), text, voice, speed, snr_db, start, end)
    proc = subprocess.run(["espeak-ng", "-v", voice, "-s", str(speed), "--stdout", text],
                          capture_output=True, check=True)
    raw = cache_dir() / f"{key}.raw.wav"
    raw.write_bytes(proc.stdout)
    x, rate = read_wav(raw)
    raw.unlink()
    x = _resample(x, rate, RATE) * gain
    lo, hi = speech_bounds(x)
    x = x[int(lo * RATE): int(hi * RATE)]               # trim espeak's own silence
    x = np.concatenate([np.zeros(int(pad[0] * RATE)), x, np.zeros(int(pad[1] * RATE))])
    start, end = pad[0], pad[0] + (hi - lo)
    if snr_db is not None:
        rng = np.random.default_rng(seed)
        speech = x[int(start * RATE): int(end * RATE)]
        p_speech = float((speech ** 2).mean())
        n = make_noise(len(x), rng, noise)
        n *= np.sqrt(p_speech / (10 ** (snr_db / 10)) / (n ** 2).mean())
        x = x + n
    write_wav(out, np.clip(np.round(x), -32768, 32767))
    meta.write_text(f"{start} {end}")
    return Utterance(str(out), text, voice, speed, snr_db, start, end)


def make_noise(n: int, rng: np.random.Generator, kind: str = "pink") -> np.ndarray:
    """White or pink (1/f, room-like) noise, unit-ish scale."""
    white = rng.standard_normal(n)
    if kind == "white":
        return white
    spec = np.fft.rfft(white)
    f = np.arange(len(spec), dtype=np.float64)
    f[0] = 1.0
    return np.fft.irfft(spec / np.sqrt(f), n)


def noise_clip(seconds: float = 1.5, level: float = 300.0, seed: int = 0, kind: str = "pink") -> str:
    """A WAV of noise only (no speech): must trigger nothing."""
    out = cache_dir() / f"noise_{kind}_{seconds}_{level}_{seed}.wav"
    if not out.exists():
        x = make_noise(int(seconds * RATE), np.random.default_rng(seed), kind)
        write_wav(out, x / x.std() * level)
    return str(out)


def speech_command_clips(word: str) -> list[str]:
    folder = SPEECH_COMMANDS / word
    return sorted(str(p) for p in folder.glob("*.wav")) if folder.is_dir() else []


def concat(paths: list[str], gap: float = 1.0, out_name: str | None = None) -> tuple[str, list[tuple[float, float]]]:
    """Join WAVs with ``gap`` s of silence; returns the path and each clip's (start, end) span."""
    parts, spans, t = [], [], 0.0
    for p in paths:
        x, rate = read_wav(p)
        x = _resample(x, rate, RATE)
        parts += [x, np.zeros(int(gap * RATE))]
        spans.append((t, t + len(x) / RATE))
        t += len(x) / RATE + gap
    key = hashlib.sha1(repr((paths, gap)).encode()).hexdigest()[:16]
    out = cache_dir() / (out_name or f"concat_{key}.wav")
    write_wav(out, np.clip(np.round(np.concatenate(parts)), -32768, 32767))
    return str(out), spans
