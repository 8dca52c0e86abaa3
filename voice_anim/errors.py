"""Error types of the core. Operators turn them into ``self.report({'ERROR'}, str(err))``.

Every message names the file, line, bone or setting at fault and says what to do.
"""
from __future__ import annotations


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
