"""Speech recognition core (bpy-free) -- API committed first, engines follow in the next commits.

See the module docstring of the final version for the design.
"""
from __future__ import annotations

import queue
from dataclasses import dataclass
from typing import Protocol

from .errors import DependencyMissing, SpeechError  # noqa: F401


@dataclass
class Recognition:
    """One recognized utterance."""
    text: str                 # what the recognizer heard ("" when rejected as garbage)
    command: dict | None      # the grammar command, None when out of grammar / rejected
    confidence: float         # 0..1
    seconds: float            # processing time spent on this utterance
    start: float              # audio time of the utterance start, seconds from stream start
    end: float                # audio time of the utterance end
    final: bool = True        # False for partial results


class Recognizer(Protocol):
    missing_words: list[str]
    def accept(self, pcm16: bytes) -> Recognition | None: ...
    def flush(self) -> Recognition | None: ...
    def reset(self) -> None: ...
    def set_names(self, names: list[str], clips: list[str] = ()) -> None: ...


def make_recognizer(engine: str = "pocketsphinx", lang: str = "en", model_dir=None, grammar=None,
                    threshold: float = 0.5) -> Recognizer:
    raise NotImplementedError("coming in the next commit")


def recognize_file(path, engine: str = "pocketsphinx", lang: str = "en", model_dir=None,
                   names=(), clips=()) -> Recognition:
    raise NotImplementedError("coming in the next commit")


def list_input_devices() -> list[tuple[str, str]]:
    raise NotImplementedError("coming in the next commit")


class MicrophoneSource:
    def __init__(self, device=None, samplerate: int = 16000, blocksize: int = 1600): ...


class WavFileSource:
    def __init__(self, path, realtime: bool = False, chunk_ms: int = 100): ...


class Listener:
    def __init__(self, recognizer, source, mode: str = "continuous"):
        self.results: queue.Queue = queue.Queue()
