"""The built-in motion library: small 16-joint BVH clips retargeted from CMU trials.

Motion data: CMU Graphics Lab Motion Capture Database, mocap.cs.cmu.edu. Built by
``scripts/build_library.py``; ``index.json`` lists per clip the keyword (walk, run, idle,
turn_left, turn_right, jump, dance, wave, punch, kick, bend), file, frames, fps, loop flag, root
speed (m/s), stride length (m) and gait period (s) for locomotion, heading change and the source
trial. The clips are already on the rig, so loading one is just :func:`voice_anim.motion.bvh.read_bvh`.
"""
from __future__ import annotations

import json
import os

from ..bvh import read_bvh

__all__ = ["LIBRARY_DIR", "CREDIT", "load_index", "keywords", "clip_info", "clip_path", "load_clip"]

LIBRARY_DIR = os.path.dirname(os.path.abspath(__file__))
CREDIT = "CMU Graphics Lab Motion Capture Database, mocap.cs.cmu.edu"


def load_index() -> dict:
    """The library's ``index.json`` (a dict with a ``clips`` list)."""
    with open(os.path.join(LIBRARY_DIR, "index.json"), encoding="utf-8") as fh:
        return json.load(fh)


def keywords() -> list[str]:
    """The keyword of every library clip."""
    return [c["keyword"] for c in load_index()["clips"]]


def clip_info(keyword: str) -> dict:
    """The index entry of the clip ``keyword``; KeyError naming the clips when there is none."""
    for c in load_index()["clips"]:
        if c["keyword"] == keyword:
            return c
    raise KeyError(f"no library clip {keyword!r}; clips are {', '.join(keywords())}")


def clip_path(keyword: str) -> str:
    """Path of the BVH file of the clip ``keyword``."""
    return os.path.join(LIBRARY_DIR, clip_info(keyword)["file"])


def load_clip(keyword: str):
    """The clip as a :class:`voice_anim.motion.bvh.Motion` (rig joint names, Y-up metres)."""
    return read_bvh(clip_path(keyword))
