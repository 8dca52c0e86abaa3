"""Locomotion clips for navigation runs: which Action plays a keyword, its in-place copy, and the
NLA strips that play the clips along a run.

For each clip keyword a run uses an action tagged ``action.voice_anim.keyword = keyword`` (or
named after the keyword), else the built-in CMU library clip (``voice_anim/library``), converted
once per file. It plays an in-place copy (the root bone's straight-line travel removed; its slope
is the clip's root speed) as NLA strips on two alternating tracks with blend in/out, scaled so
that the clip's root speed times the playback rate equals the character's ground speed (stride
matching: the stance foot stays put).

Also used outside navigation: the Motion Library panel (:func:`clip_keyword`,
:data:`IN_PLACE_PROP`), Load Built-in Clips (:func:`library_clip_source`) and the voice
controller (:func:`clip_keyword`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import bpy
import numpy as np

from ...voice_anim.motion import library
from .. import keys
from ..motion.clip_io import write_result_action

CLIP_KEYWORDS = ("idle", "walk", "run", "turn_left", "turn_right", "uneven")
CLIP_RATE_PROP = "voice_anim_clip_rate"     # keyed custom property: the core's clip rate
CLIP_TAG_PROP = "voice_anim_clip"          # on an Action: the clip keyword it plays
IN_PLACE_PROP = "voice_anim_in_place_of"   # on an Action: the clip it was made from
ROOT_SPEED_PROP = "voice_anim_root_speed"  # on an in-place copy: the root speed taken out, m/s
ROOT_BONE = "Hip"
TRACK_CLIPS = ("Voice Anim Locomotion A", "Voice Anim Locomotion B")
BLEND_FRAMES = 4.0
MIN_TRAVEL_SPEED = 0.3   # m/s; a clip whose root moves slower is not stride-matched
IN_PLACE_KEYWORDS = ("idle", "turn_left", "turn_right")   # play clips (jump...) too, below
MIN_RUN_FRAMES = 8   # shorter runs of a clip join their neighbour: no 2-frame flicker


@dataclass
class ClipAction:
    keyword: str
    action: object            # the in-place copy
    frame_range: tuple[float, float]
    root_speed: float         # m/s of the root motion that was taken out


def plays_clips(obj) -> bool:
    """True for characters that get clip strips: armatures with the rig's root bone."""
    return obj.type == 'ARMATURE' and ROOT_BONE in obj.pose.bones


def clip_keyword(action) -> str:
    """The keyword an Action plays (``Action.voice_anim.keyword``; older files: the
    ``"voice_anim_clip"`` custom property)."""
    settings = getattr(action, "voice_anim", None)
    return (settings.keyword if settings is not None else "") or action.get(CLIP_TAG_PROP, "")


def _find_clip_source(keyword: str):
    tagged = [a for a in bpy.data.actions if clip_keyword(a) == keyword
              and not a.get(IN_PLACE_PROP)]
    if tagged:
        return tagged[0]
    named = [a for a in bpy.data.actions if not a.get(IN_PLACE_PROP)
             and a.name.lower().replace(" ", "_").split(".")[0] == keyword]
    return named[0] if named else None


def library_clip_source(keyword: str, character):
    """An Action of the built-in motion library clip ``keyword`` (CMU, retargeted onto the rig),
    made once per file and tagged ``voice_anim_clip``; None when the library has no such clip.

    The library BVHs are already on the 16-joint rig, so this is a plain conversion of the BVH
    into pose keys (no IK, no foot lock), written by the retarget side's bulk writer.
    """
    existing = _find_clip_source(keyword)
    if existing is not None:
        return existing
    # Heavy (retarget, IK, contacts, mapping): loaded when a library clip is first made.
    from ...voice_anim.motion.retarget import RetargetOptions, retarget
    try:
        library.clip_info(keyword)
    except (KeyError, OSError, ValueError):
        return None
    options = RetargetOptions(ik_legs=False, foot_lock=False, ground=False,
                              compute_metrics=False, rest="bind")
    result = retarget(library.load_clip(keyword), "auto", options)
    action = write_result_action(character, result, f"Library {keyword}", frame_start=1)
    action.voice_anim.keyword = keyword
    action["voice_anim_library"] = True
    return action


def in_place_clip(keyword: str, fps: float, character=None) -> ClipAction | None:
    """The clip action for ``keyword`` with its root travel removed, or None when there is none.

    The source is an action tagged ``action.voice_anim.keyword = keyword`` (or named after the
    keyword). The copy subtracts the straight-line trend of the root bone's location curves (the
    travel), keeping the bob and sway; the trend's slope is the clip's root speed, which the
    stride-matched playback rate divides by.
    """
    source = _find_clip_source(keyword)
    if source is None and character is not None and plays_clips(character):
        source = library_clip_source(keyword, character)
    if source is None:
        return None
    cached = [a for a in bpy.data.actions if a.get(IN_PLACE_PROP) == source.name]
    if cached:
        action = cached[0]
        return ClipAction(keyword, action, tuple(action.frame_range),
                          float(action.get(ROOT_SPEED_PROP, 0.0)))
    action = source.copy()
    action.name = f"{source.name} (in place)"
    action[IN_PLACE_PROP] = source.name
    action.use_fake_user = True
    path = f'pose.bones["{ROOT_BONE}"].location'
    velocity, detrended = [], {}
    for index, (t, v) in keys.curve_keys(action, path).items():
        if len(t) < 2:
            velocity.append(0.0)
            continue
        slope = float(np.polyfit(t, v, 1)[0])
        detrended[index] = v - slope * (t - t[0])
        velocity.append(slope)
    keys.set_key_values(action, path, detrended)
    speed = float(np.linalg.norm(velocity)) * fps
    action[ROOT_SPEED_PROP] = speed
    return ClipAction(keyword, action, tuple(action.frame_range), speed)


def _segments(clips: list[str], min_run: int = MIN_RUN_FRAMES) -> list[tuple[int, int, str]]:
    """Runs of equal clip names: (first index, end index exclusive, clip); a run shorter than
    ``min_run`` frames is absorbed by the run before it (the first one by the run after)."""
    runs, start = [], 0
    for i in range(1, len(clips) + 1):
        if i == len(clips) or clips[i] != clips[start]:
            runs.append([start, i, clips[start]])
            start = i
    merged = []
    for run in runs:
        if merged and (run[1] - run[0] < min_run or run[2] == merged[-1][2]):
            merged[-1][1] = run[1]
        elif merged and merged[-1][1] - merged[-1][0] < min_run:
            merged[-1][1], merged[-1][2] = run[1], run[2]
        else:
            merged.append(run)
    return [tuple(r) for r in merged]


def _clip_tracks(anim) -> list:
    """The two clip tracks of ``anim`` (made if missing), emptied."""
    tracks = []
    for name in TRACK_CLIPS:
        track = anim.nla_tracks.get(name) if hasattr(anim.nla_tracks, "get") else None
        if track is None:
            track = anim.nla_tracks.new()
            track.name = name
        for strip in list(track.strips):
            track.strips.remove(strip)
        tracks.append(track)
    return tracks


def layout_clip_strips(obj, record, clips: dict, fps: float) -> None:
    """One NLA strip per run of the same clip, on two alternating tracks so that consecutive
    strips overlap by ``BLEND_FRAMES`` and cross-fade (blend in / blend out).

    ``record`` has per-frame ``frames``, ``clips`` and ``speeds`` (the session's record).
    Stride matching: the clip plays in place at ``scale = 1 / rate`` where ``rate`` is the mean
    of the core's clip_rate (= root speed / clip root speed) over the run, so one stride of the
    clip covers exactly one stride of ground and the feet do not slide.
    """
    if obj.type != 'ARMATURE':
        return
    anim = obj.animation_data
    tracks = _clip_tracks(anim)
    frames = record.frames
    placed = 0
    for first, end, keyword in _segments(record.clips):
        speed = float(np.mean(record.speeds[first:end]))
        clip = _clip_for(keyword, speed, clips)
        if clip is None:
            continue
        # Stride matching: ground covered per frame = clip root motion played per frame.
        # Clips that barely travel (idle, turning on the spot, play clips) play at their own pace.
        travels = (clip.root_speed >= MIN_TRAVEL_SPEED and clip.keyword in CLIP_KEYWORDS
                   and clip.keyword not in IN_PLACE_KEYWORDS)
        rate = speed / clip.root_speed if travels else 1.0
        rate = min(max(rate, 0.1), 10.0)
        start = frames[first] - (BLEND_FRAMES / 2.0 if placed else 0.0)
        stop = frames[end - 1] + 1 + (BLEND_FRAMES / 2.0 if end < len(frames) else 0.0)
        track = tracks[placed % 2]
        try:
            strip = track.strips.new(f"{keyword} {frames[first]}", int(math.floor(start)),
                                     clip.action)
        except RuntimeError:   # no room on this track (very short runs): a track of its own
            track = anim.nla_tracks.new()
            track.name = TRACK_CLIPS[placed % 2]
            strip = track.strips.new(f"{keyword} {frames[first]}", int(math.floor(start)),
                                     clip.action)
        strip.use_auto_blend = False
        strip.blend_type = 'REPLACE'
        strip.extrapolation = 'NOTHING' if placed else 'HOLD_FORWARD'
        clip_len = max(clip.frame_range[1] - clip.frame_range[0], 1.0)
        strip.scale = 1.0 / rate
        strip.repeat = max((stop - strip.frame_start) / (clip_len * strip.scale), 0.01)
        blend = min(BLEND_FRAMES, (strip.frame_end - strip.frame_start) / 2.0)
        strip.blend_in = blend if placed else 0.0
        strip.blend_out = blend if end < len(frames) else 0.0
        placed += 1


def _clip_for(keyword: str, speed: float, clips: dict):
    """The clip to play for the core's clip ``keyword``; close stand-ins when it is missing."""
    if keyword in clips:
        return clips[keyword]
    moving = speed > 0.1
    fallbacks = {"run": ("walk",), "uneven": ("walk",),
                 "turn_left": ("walk", "idle") if moving else ("idle", "walk"),
                 "turn_right": ("walk", "idle") if moving else ("idle", "walk")}
    for other in fallbacks.get(keyword, ("walk", "idle") if moving else ("idle",)):
        if other in clips:
            return clips[other]
    return None
