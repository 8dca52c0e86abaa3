"""The documented bounds of every size a user can set or a file can declare.

Each bound is checked *before* anything of that size is allocated, with :func:`check`, which
raises the caller's :class:`~voice_anim.errors.VoiceAnimError` subclass with a message that
names the value and the bound ("frames after resampling = 23000000 is over the limit of
1000000 ..."). The bounds are far above any real use (a 9-hour take at 30 fps, a 4096-joint
skeleton, a 4096 x 4096 planning grid) and low enough that the memory and time they allow
stay within a desktop's reach.

========================  ==============  ====================================================
name                      bound           what it bounds
========================  ==============  ====================================================
MAX_FRAMES                1,000,000       frames of a clip, declared, read, or after resampling
MAX_FPS                   1000            ``--fps`` and a BVH's frame rate (``1 / Frame Time``)
MAX_FRAME_TIME            3600 s          a BVH's ``Frame Time``
MAX_JOINTS                4096            joints of a skeleton
MAX_DEPTH                 512             joint-chain depth (ROOT = 1)
MAX_BVH_BYTES             1 GiB           a BVH file's size
MAX_GRID_CELLS            16,777,216      planning grid cells (width x height, 4096^2)
MAX_CHARACTERS            1000            characters of a Simulation
MAX_STEP_DT               60 s            one ``Simulation.step(dt)``
MAX_CLEARANCE_RADIUS      1000 m          ``Grid.clearance(radius)``
MAX_WAV_SECONDS           4 h             a WAV file's duration
MIN/MAX_SAMPLE_RATE       1000-384,000 Hz a WAV file's sample rate
MAX_SCRIPT_BYTES          10 MB           a demo script file
MAX_SCRIPT_DEPTH          32              JSON nesting of a demo script
MAX_SCRIPT_CHARACTERS     100             characters in a demo script (each is a Blender rig)
MAX_SCRIPT_OBJECTS        1000            targets + obstacles in a demo script
MAX_SCRIPT_COMMANDS       10,000          commands in a demo script
========================  ==============  ====================================================
"""
from __future__ import annotations

import math

from .errors import VoiceAnimError

__all__ = ["MAX_FRAMES", "MAX_FPS", "MAX_FRAME_TIME", "MAX_JOINTS", "MAX_DEPTH", "MAX_BVH_BYTES",
           "MAX_GRID_CELLS", "MAX_CHARACTERS", "MAX_STEP_DT", "MAX_CLEARANCE_RADIUS",
           "MAX_WAV_SECONDS", "MIN_SAMPLE_RATE", "MAX_SAMPLE_RATE", "MAX_SCRIPT_BYTES",
           "MAX_SCRIPT_DEPTH", "MAX_SCRIPT_CHARACTERS", "MAX_SCRIPT_OBJECTS",
           "MAX_SCRIPT_COMMANDS", "check"]

MAX_FRAMES = 1_000_000
MAX_FPS = 1000.0
MAX_FRAME_TIME = 3600.0
MAX_JOINTS = 4096
MAX_DEPTH = 512
MAX_BVH_BYTES = 1 << 30
MAX_GRID_CELLS = 4096 * 4096
MAX_CHARACTERS = 1000
MAX_STEP_DT = 60.0
MAX_CLEARANCE_RADIUS = 1000.0
MAX_WAV_SECONDS = 4 * 3600.0
MIN_SAMPLE_RATE = 1000
MAX_SAMPLE_RATE = 384_000
MAX_SCRIPT_BYTES = 10_000_000
MAX_SCRIPT_DEPTH = 32
MAX_SCRIPT_CHARACTERS = 100
MAX_SCRIPT_OBJECTS = 1000
MAX_SCRIPT_COMMANDS = 10_000


def check(what: str, value, hi=None, error: type[VoiceAnimError] = VoiceAnimError, *,
          lo=None, hint: str = "", **where):
    """Return ``value`` when it is a number within ``lo``..``hi`` (either may be None);
    otherwise raise ``error(message, **where)``, the message naming ``what``, the value and
    the bound (NaN and infinities are always refused). ``where`` is passed on as is (e.g.
    ``path=``, ``line=`` for BVHError and ScriptError)."""
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        v = math.nan
    if math.isnan(v):
        problem = "is not a number"
    elif hi is not None and v > hi:
        problem = f"is over the limit of {_fmt(hi)}"
    elif lo is not None and v < lo:
        problem = f"is under the limit of {_fmt(lo)}"
    elif math.isinf(v):
        problem = "is not finite"
    else:
        return value
    raise error(f"{what} = {_fmt(value)} {problem}" + (f"; {hint}" if hint else ""), **where)


def _fmt(v) -> str:
    if isinstance(v, float) and v.is_integer() and abs(v) < 1e16:
        return str(int(v))
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)
