"""The listener thread: audio source -> recognizer -> ``queue.Queue`` of Recognitions.

The Blender side drains the queue on a main-thread timer; this thread never touches bpy.
"""
from __future__ import annotations

import queue
import threading
import time

from ..errors import SpeechError
from .recognizer import Recognition, SegmentedRecognizer


class Listener:
    """Reads a source, runs the recognizer, puts every Recognition on ``results``.

    Runs in its own thread and never touches bpy. ``mode='push_to_talk'`` only decodes while
    ``set_talking(True)``; releasing flushes the utterance. With a file source the thread ends
    by itself at the end of the file.
    """

    def __init__(self, recognizer: SegmentedRecognizer, source, mode: str = "continuous"):
        if mode not in ("continuous", "push_to_talk"):
            raise SpeechError(f"unknown listening mode {mode!r}; use 'continuous' or 'push_to_talk'")
        self.recognizer = recognizer
        self.source = source
        self.mode = mode
        self.results: queue.Queue[Recognition] = queue.Queue()
        self.error: str = ""
        self._stop = threading.Event()
        self._talking = threading.Event()
        self._release = threading.Event()
        self._names: tuple[list[str], list[str]] | None = None  # set_names() for the thread
        self._thread: threading.Thread | None = None

    @property
    def level(self) -> float:
        """Input level of the source (RMS, 0..1 of full scale)."""
        return float(getattr(self.source, "level", 0.0))

    @property
    def warning(self) -> str:
        """The source's warning (e.g. a microphone delivering pure silence), or ""."""
        return getattr(self.source, "warning", "")

    @property
    def listening(self) -> bool:
        """Whether the listener thread is running."""
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        """Reset the recognizer, start the source and the listener thread (no-op if running)."""
        if self.listening:
            return
        self._stop.clear()
        self.error = ""
        self.recognizer.reset()
        self.source.start()
        self._thread = threading.Thread(target=self._run, name="voice_anim-listener", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Ask the thread to stop; it stops the source on its way out (see :meth:`join`)."""
        self._stop.set()

    def join(self, timeout: float | None = None) -> None:
        """Wait for the thread to end."""
        if self._thread is not None:
            self._thread.join(timeout)

    def set_talking(self, talking: bool) -> None:
        """Push-to-talk: press (True) or release (False); releasing flushes the utterance."""
        if talking:
            self._talking.set()
        elif self._talking.is_set():
            self._talking.clear()
            self._release.set()

    def set_names(self, names, clips=()) -> None:
        """New runtime names and clip keywords (any thread); the listener thread hands them to
        the recognizer before its next read, which applies them between utterances."""
        self._names = (list(names), list(clips))

    def _emit(self, rec: Recognition | None) -> None:
        if rec is not None:
            rec.wall_time = time.monotonic()
            self.results.put(rec)

    def _run(self) -> None:
        try:
            # the source is running: what is said meanwhile waits in its queue
            self.recognizer.warm_up()
            was_talking = False
            while not self._stop.is_set():
                if self._names is not None:
                    names, self._names = self._names, None
                    self.recognizer.set_names(*names)
                pcm = self.source.read(timeout=0.05)
                talking = self.mode == "continuous" or self._talking.is_set()
                if self.mode == "push_to_talk":
                    if talking and not was_talking:
                        self.recognizer.reset()
                    if self._release.is_set():
                        self._release.clear()
                        if pcm is not None:
                            self._emit(self.recognizer.accept(pcm))
                            pcm = None
                        self._emit(self.recognizer.flush())
                    was_talking = talking
                if pcm is None:
                    if getattr(self.source, "finished", False):
                        self._emit(self.recognizer.flush())
                        break
                    continue
                if talking:
                    self._emit(self.recognizer.accept(pcm))
        except Exception as err:  # noqa: BLE001 - reported to the UI through .error
            self.error = f"{type(err).__name__}: {err}"
        finally:
            try:
                self.source.stop()
            except Exception as err:  # noqa: BLE001
                self.error = self.error or f"stopping the audio source failed: {err}"

