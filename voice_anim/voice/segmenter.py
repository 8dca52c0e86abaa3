"""Energy segmentation: where utterances start, pause and end in a 16 kHz int16 stream.

:class:`Segmenter` turns samples into start / audio / pause / end events with an adaptive
noise floor; :func:`dither` gives gated or synthetic audio the noise floor a real microphone
has (exact digital zeros wreck the engines' cepstral mean normalisation).
"""
from __future__ import annotations

from collections import deque

import numpy as np

SAMPLE_RATE = 16000
FRAME = 160                      # 10 ms analysis frame
DITHER_SIGMA = 24.0     # int16 LSB, about -62 dBFS
#: how fast the noise floor follows a quieter frame (per 10 ms frame). 0.05 lets continuous
#: listening hear commands under background talk but misses a word that starts a clip (a
#: push-to-talk buffer): not yet. See docs/tuning.md, FLOOR_DOWN.
FLOOR_DOWN = 0.3


class Segmenter:
    """Energy voice-activity detector with an adaptive noise floor.

    A frame is speech when it is ``start_db`` above the noise floor (and above an absolute
    floor, so dithered silence never counts). An utterance starts after ``onset`` speech frames
    and ends after ``hangover`` frames back near the floor; ``preroll`` frames before the onset
    are included so the first consonant is not clipped. The floor follows a quieter frame at
    ``floor_down`` per frame and louder background slowly.

    ``pause`` (< ``hangover``): after that many quiet frames a ("pause", frame) event comes,
    preceded by all the utterance's audio so far. A recognizer can decode the utterance then,
    speculatively, while the hangover runs out: if the utterance ends at that pause (no speech
    before the hangover is over), the result is ready at once; if speech resumes, it is dropped.
    """

    def __init__(self, start_db: float = 12.0, stop_db: float = 7.0, onset: int = 3,
                 hangover: int = 22, preroll: int = 25, max_frames: int = 800,
                 abs_floor_db: float = 36.0, pause: int | None = 6,
                 floor_down: float = FLOOR_DOWN):
        self.start_db, self.stop_db, self.onset, self.hangover = start_db, stop_db, onset, hangover
        self.floor_down = floor_down
        self.pause = pause if pause is not None and 0 < pause < hangover else None
        self.preroll, self.max_frames, self.abs_floor_db = preroll, max_frames, abs_floor_db
        self.reset()

    def reset(self) -> None:
        """Forget the noise floor and any utterance in progress."""
        self.floor_db: float | None = None
        self.in_speech = False
        self.frames_total = 0              # frames consumed since reset
        self.ring: deque[np.ndarray] = deque(maxlen=self.preroll)
        self.run = 0                       # consecutive loud (idle) / quiet (speech) frames
        self.utt_frames = 0
        self.voiced_frames = 0
        self.utt_start = 0
        self.ended_quiet = False
        self._rest = np.zeros(0, np.int16)

    def _update_floor(self, e_db: float) -> None:
        if self.floor_db is None:
            self.floor_db = e_db
        elif e_db < self.floor_db:
            self.floor_db = (1.0 - self.floor_down) * self.floor_db + self.floor_down * e_db
        elif not self.in_speech and e_db < self.floor_db + self.start_db:
            self.floor_db = 0.98 * self.floor_db + 0.02 * e_db

    def process(self, samples: np.ndarray) -> list[tuple[str, object]]:
        """Feed int16 samples; returns events ("start", frame), ("audio", int16), ("pause", frame),
        ("end", frame)."""
        x = np.concatenate([self._rest, samples]) if len(self._rest) else samples
        n = len(x) // FRAME
        self._rest = x[n * FRAME:].copy()
        events: list[tuple[str, object]] = []
        if n == 0:
            return events
        frames = x[: n * FRAME].reshape(n, FRAME)
        energies = 10.0 * np.log10((frames.astype(np.float64) ** 2).mean(axis=1) + 1.0)
        pending: list[np.ndarray] = []
        for frame, e_db in zip(frames, energies, strict=True):
            self._update_floor(float(e_db))
            floor = max(self.floor_db, 20.0)
            self.frames_total += 1
            if not self.in_speech:
                self.ring.append(frame)
                loud = e_db > floor + self.start_db and e_db > self.abs_floor_db
                self.run = self.run + 1 if loud else 0
                if self.run >= self.onset:
                    self.in_speech = True
                    self.utt_start = self.frames_total - len(self.ring)
                    self.utt_frames = len(self.ring)
                    self.voiced_frames = self.run
                    self.run = 0
                    events.append(("start", self.utt_start))
                    pending = list(self.ring)
                    self.ring.clear()
                continue
            pending.append(frame)
            self.utt_frames += 1
            quiet = e_db < floor + self.stop_db
            if quiet:
                self.run += 1
            else:
                self.run = 0
                self.voiced_frames += 1
            if self.run == self.pause and self.utt_frames < self.max_frames:
                events.append(("audio", np.concatenate(pending)))
                pending = []
                events.append(("pause", self.frames_total))
            if self.run >= self.hangover or self.utt_frames >= self.max_frames:
                # the last `hangover` frames were all quiet (not cut at max_frames)
                self.ended_quiet = self.run >= self.hangover
                events.append(("audio", np.concatenate(pending)))
                pending = []
                events.append(("end", self.frames_total))
                self.in_speech = False
                self.run = 0
        if pending:
            events.append(("audio", np.concatenate(pending)))
        return events


def dither(samples: np.ndarray, rng: np.random.Generator, sigma: float = DITHER_SIGMA) -> np.ndarray:
    """Add a -62 dBFS noise floor: real microphones have one, gated/synthetic audio does not."""
    noisy = samples.astype(np.float64) + rng.normal(0.0, sigma, len(samples))
    return np.clip(np.round(noisy), -32768, 32767).astype(np.int16)

