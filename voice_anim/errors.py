"""Error types of the core. Operators turn them into ``self.report({'ERROR'}, str(err))``.

Every message names the file, line, bone or setting at fault and says what to do.

The entry points (the CLI verbs, the demo runner) share two helpers: :func:`one_line`, the
one-line form of any exception (the core's own errors as they are, others with their type),
and :func:`stop_signals`, a context manager during which SIGTERM raises KeyboardInterrupt like
Ctrl-C, so one ``except KeyboardInterrupt`` handles both.
"""
from __future__ import annotations

import contextlib
import signal
import threading


class VoiceAnimError(RuntimeError):
    """Base class of every error the core raises on purpose."""


class BVHError(VoiceAnimError):
    """A BVH file could not be read or written. ``path`` and ``line`` locate the problem."""

    def __init__(self, message: str, path: str | None = None, line: int | None = None):
        self.path = path
        self.line = line
        where = ""
        if path is not None and line is not None:
            where = f"{path}, line {line}: "
        elif path is not None:
            where = f"{path}: "
        elif line is not None:
            where = f"line {line}: "
        super().__init__(where + message)
        self.message = message


class MappingError(VoiceAnimError):
    """A source skeleton could not be mapped onto the rig (for example, not a humanoid)."""


class PlannerError(VoiceAnimError):
    """Invalid grid, goal or character input for the planner."""


class SpeechError(VoiceAnimError):
    """A recognizer, model, audio device or grammar problem."""


class DependencyMissing(VoiceAnimError):  # noqa: N818 (public name that callers catch)
    """An optional dependency (vosk, sounddevice, PortAudio, pocketsphinx) is not available."""


def one_line(exc: BaseException) -> str:
    """``exc`` as one line: a VoiceAnimError's message as it is (it names file and line); an
    OSError as ``<file>: <reason>``; anything else as ``<Type>: <message>``."""
    if isinstance(exc, VoiceAnimError):
        text = str(exc)
    elif isinstance(exc, OSError) and exc.strerror:
        where = exc.filename if exc.filename is not None else ""
        text = f"{where}: {exc.strerror}" if where else exc.strerror
    else:
        text = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    return " ".join(text.split())


@contextlib.contextmanager
def stop_signals():
    """While inside, SIGTERM raises KeyboardInterrupt in the main thread (as Ctrl-C does); the
    previous handler comes back on exit. Does nothing outside the main thread."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def _raise(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, _raise)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
