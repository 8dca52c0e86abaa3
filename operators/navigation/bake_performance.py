"""Bake Performance: flatten a navigation run into one action per character.

After a run a character's performance lives in three places: the run's root action ("<name>
Navigation": object location and rotation, the clip rate), the stride-matched clip strips on the
"Voice Anim Locomotion" NLA tracks (scale, repeat, blend in/out, hold) and the rig's rotation
modes. :func:`bake_performance` evaluates all of it itself, for every frame of a range at once,
with numpy, mirroring Blender's NLA evaluation (``blenkernel/intern/anim_sys.cc``, ``nla.cc``):

* per track, bottom to top, the strip that plays at a frame (inside a strip; before the first
  one only when it holds; in a gap or after the end the previous strip's last frame when it
  holds or holds forward);
* strip time ``action start + fmod(t - strip start, action length * scale) / scale`` (the
  action's end frame on the strip's last frame when the repeat count is whole), in single
  precision like Blender;
* influence ramping over blend in / blend out (or the strip's animated influence);
* REPLACE / ADD / SUBTRACT / MULTIPLY blending, starting from each channel's default value
  (the NLA's base), then the active action on top with its influence and blend type.

It never sets the scene frame to read a pose back (what ``bpy.ops.nla.bake`` does once per
frame) and writes the result with one bulk ``foreach_set`` per F-curve (``keys.write_fcurve``).
``tests/blender/test_bake_performance.py`` checks it against Blender's own evaluation;
``bench/bench_bake.py`` measures the speed against ``nla.bake``.

The contract exporters rely on is :func:`bake_performance`'s docstring. :func:`unbake` takes a
performance back (the NLA playback as it was), which Clear Baked Keys and a new run call.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass

import bpy
import numpy as np

from .. import keys
from .clips import TRACK_CLIPS
from .session import NAVIGATION_PROP, ROOT_GROUP

PERFORMANCE_PROP = "voice_anim_performance"        # on an Action: a baked performance
STATE_PROP = "voice_anim_performance_state"        # on it, JSON: what the bake changed
DEFAULT_TOLERANCE = 1e-3   # "only keys that matter"; see docs/tuning.md, DEFAULT_TOLERANCE
BLEND_MODES = ('REPLACE', 'ADD', 'SUBTRACT', 'MULTIPLY')
_FLT_EPSILON = 1.1920929e-07   # Blender's IS_EQF


def _is_eqf(a: float, b: float) -> bool:
    return abs(float(np.float32(a) - np.float32(b))) < _FLT_EPSILON


@dataclass
class _Layer:
    """One source of values over the bake range: an NLA strip or the active action."""

    label: str
    fcurves: list
    times: np.ndarray       # (F,) action time at each frame
    influence: np.ndarray   # (F,) 0 where the layer has no effect
    blend: str


# ---------------------------------------------------------------------------------------------
# Strips: which one plays, at what action time, how strongly


def _check_strip(obj, track, strip) -> None:
    """A clear error for the strip features the evaluation does not reproduce."""
    where = f"{obj.name}: NLA strip {strip.name!r} on track {track.name!r}"
    if strip.type != 'CLIP':
        raise ValueError(f"{where} is a {strip.type.lower()} strip; Bake Performance evaluates "
                         f"action strips only (ungroup meta strips, remove transitions)")
    if strip.blend_type not in BLEND_MODES:
        raise ValueError(f"{where} blends with {strip.blend_type}; Bake Performance supports "
                         f"Replace, Add, Subtract and Multiply")
    if strip.use_animated_time:
        raise ValueError(f"{where} has an animated strip time; turn it off to bake")


def _strip_fcurves(strip) -> list:
    if strip.action is None:
        return []
    if keys.HAS_SLOTS:   # a strip without a slot animates nothing (4.4+)
        return keys.action_fcurves(strip.action, strip.action_slot) \
            if strip.action_slot is not None else []
    return keys.action_fcurves(strip.action)


def _strip_influence(strip, t: np.ndarray) -> np.ndarray:
    """``nlastrip_get_influence``: linear ramps over blend in and blend out, else 1."""
    if strip.use_animated_influence:
        curve = next((fc for fc in strip.fcurves if fc.data_path == "influence"), None)
        if curve is None:
            return np.full(len(t), float(strip.influence))
        return np.clip(keys.evaluate_fcurve(curve, t), 0.0, 1.0)
    f32 = np.float32
    start, end = f32(strip.frame_start), f32(strip.frame_end)
    blend_in, blend_out = f32(abs(strip.blend_in)), f32(abs(strip.blend_out))
    out = np.ones(len(t), dtype=np.float32)
    ramp_in = np.zeros(len(t), dtype=bool)
    if not _is_eqf(blend_in, 0.0):
        ramp_in = t <= start + blend_in
        out[ramp_in] = np.abs(t[ramp_in] - start) / blend_in
    if not _is_eqf(blend_out, 0.0):
        ramp_out = ~ramp_in & (t >= end - blend_out)
        out[ramp_out] = np.abs(end - t[ramp_out]) / blend_out
    return out.astype(np.float64)


def _strip_time(strip, t: np.ndarray) -> np.ndarray:
    """``nlastrip_get_frame_actionclip`` (evaluation): scene frames -> action frames."""
    f32 = np.float32
    start, end = f32(strip.frame_start), f32(strip.frame_end)
    act_start, act_end = f32(strip.action_frame_start), f32(strip.action_frame_end)
    scale = f32(abs(strip.scale)) if not _is_eqf(strip.scale, 0.0) else f32(1.0)
    repeat = f32(strip.repeat) if not _is_eqf(strip.repeat, 0.0) else f32(1.0)
    length = f32(1.0) if _is_eqf(act_start, act_end) else f32(act_end - act_start)
    phase = np.fmod(t - start, f32(length * scale)) / scale
    at_end = np.abs(t - end) < _FLT_EPSILON if _is_eqf(repeat, math.floor(repeat)) \
        else np.zeros(len(t), dtype=bool)
    if strip.use_reverse:
        times = act_end - phase
        times[at_end] = act_start
    else:
        times = act_start + phase
        times[at_end] = act_end
    return times.astype(np.float64)


def _strip_owner(strips: list, frames32: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, the index of the strip that plays (-1: none) and the strip-clamped time
    (``nlastrips_ctime_get_strip``; strips are sorted by start, as tracks keep them)."""
    starts = np.array([s.frame_start for s in strips], dtype=np.float32)
    ends = np.array([s.frame_end for s in strips], dtype=np.float32)
    owner = np.full(len(frames32), -1)
    ctime = frames32.copy()
    for i in range(len(strips)):
        inside = (owner < 0) & (frames32 >= starts[i]) & (frames32 <= ends[i])
        owner[inside] = i
    rest = owner < 0
    count = np.searchsorted(starts, frames32, side='right')   # strips starting at or before
    if strips[0].extrapolation == 'HOLD':
        before = rest & (count == 0)
        owner[before], ctime[before] = 0, starts[0]
    holds = np.array([s.extrapolation != 'NOTHING' for s in strips])
    prev = np.maximum(count - 1, 0)
    after = rest & (count > 0) & holds[prev]
    owner[after], ctime[after] = prev[after], ends[prev[after]]
    return owner, ctime


def _track_layers(obj, track, frames: np.ndarray) -> list[_Layer]:
    strips = list(track.strips)
    if not strips:
        return []
    for strip in strips:
        _check_strip(obj, track, strip)
    owner, ctime = _strip_owner(strips, frames.astype(np.float32))
    layers = []
    for i, strip in enumerate(strips):
        mine = owner == i
        fcurves = _strip_fcurves(strip)
        if strip.mute or not fcurves or not mine.any():
            continue
        influence, times = np.zeros(len(frames)), np.zeros(len(frames))
        influence[mine] = _strip_influence(strip, ctime[mine])
        times[mine] = _strip_time(strip, ctime[mine])
        layers.append(_Layer(f"{track.name}/{strip.name}", fcurves, times, influence,
                             strip.blend_type))
    return layers


def _action_layer(obj, anim, frames: np.ndarray, nla: bool) -> _Layer | None:
    """The active action: without NLA tracks evaluated as is; with them a strip on top (the
    action's influence and blend type, no time mapping)."""
    action = anim.action
    if action is None:
        return None
    slot = keys.object_slot(obj, action)
    fcurves = [] if keys.HAS_SLOTS and slot is None else keys.action_fcurves(action, slot)
    influence = np.ones(len(frames))
    blend = 'REPLACE'
    if nla:
        blend = anim.action_blend_type
        if blend not in BLEND_MODES:
            raise ValueError(f"{obj.name}: the active action {action.name!r} blends with {blend}; "
                             f"Bake Performance supports Replace, Add, Subtract and Multiply")
        influence[:] = anim.action_influence
        if anim.action_extrapolation == 'NOTHING':
            lo, hi = action.frame_range
            influence[(frames < lo) | (frames > hi)] = 0.0
    return _Layer(action.name, fcurves, frames.astype(np.float64), influence, blend)


def _layers(obj, frames: np.ndarray) -> tuple[list[_Layer], bool]:
    """Every layer of ``obj``'s animation, bottom to top, and whether the NLA evaluates it (then
    channels start from their defaults)."""
    anim = obj.animation_data
    if anim is None:
        return [], False
    if anim.use_tweak_mode:
        raise ValueError(f"{obj.name}: its NLA is in tweak mode; leave it (Tab in the NLA editor) "
                         f"before Bake Performance")
    tracks = list(anim.nla_tracks) if anim.use_nla else []
    solo = [t for t in tracks if t.is_solo]
    playing = solo[:1] if solo else [t for t in tracks if not t.mute]
    layers = [layer for track in playing for layer in _track_layers(obj, track, frames)]
    top = None if solo else _action_layer(obj, anim, frames, nla=bool(tracks))
    if top is not None:
        layers.append(top)
    return layers, bool(tracks)


# ---------------------------------------------------------------------------------------------
# Evaluation


def _default_value(obj, data_path: str, index: int) -> float | None:
    """The RNA default of a float channel (the NLA's base value), None for channels that are
    not baked: custom properties, paths that do not resolve, non-float properties."""
    if data_path.endswith("]"):
        return None
    head, _, name = data_path.rpartition(".")
    try:
        owner = obj.path_resolve(head) if head else obj
    except ValueError:
        return None
    prop = owner.bl_rna.properties.get(name) if hasattr(owner, "bl_rna") else None
    if prop is None or prop.type != 'FLOAT':
        return None
    if prop.is_array:
        defaults = tuple(prop.default_array)
        return float(defaults[index]) if index < len(defaults) else None
    return float(prop.default)


def _blend(lower: np.ndarray, value: np.ndarray, weight: np.ndarray, mode: str) -> np.ndarray:
    """``nla_blend_value``."""
    if mode == 'ADD':
        return lower + value * weight
    if mode == 'SUBTRACT':
        return lower - value * weight
    if mode == 'MULTIPLY':
        return weight * (lower * value) + (1.0 - weight) * lower
    return lower * (1.0 - weight) + value * weight


def _normalize_quaternions(channels: dict) -> None:
    """Blended quaternions are not unit length; Blender normalizes them when it builds the
    matrix, so the baked keys store the normalized ones (same pose, clean curves)."""
    paths = {path for path, _ in channels if path.endswith("rotation_quaternion")}
    for path in paths:
        if all((path, i) in channels for i in range(4)):
            q = np.stack([channels[(path, i)] for i in range(4)], axis=1)
            norm = np.linalg.norm(q, axis=1, keepdims=True)
            q = np.where(norm > 1e-12, q / np.maximum(norm, 1e-12), [1.0, 0.0, 0.0, 0.0])
            for i in range(4):
                channels[(path, i)] = q[:, i]


def evaluate(obj, frames) -> dict:
    """``{(data_path, index): (F,) values}``: what Blender's animation system gives every
    animated float channel of ``obj`` at ``frames``, computed from the strips and actions."""
    frames = np.asarray(frames, dtype=np.float64).reshape(-1)
    layers, _ = _layers(obj, frames)
    channels: dict = {}
    for layer in layers:
        for fcurve in layer.fcurves:
            key = (fcurve.data_path, fcurve.array_index)
            if key not in channels:
                default = _default_value(obj, *key)
                channels[key] = None if default is None else np.full(len(frames), default)
    channels = {k: v for k, v in channels.items() if v is not None}
    curve_cache: dict = {}
    for layer in layers:
        active = layer.influence > 0.0
        if not active.any():
            continue
        times, weight = layer.times[active], layer.influence[active]
        for fcurve in layer.fcurves:
            values = channels.get((fcurve.data_path, fcurve.array_index))
            if values is None or fcurve.mute:
                continue
            value = keys.evaluate_fcurve(fcurve, times, curve_cache)
            values[active] = _blend(values[active], value, weight, layer.blend)
    _normalize_quaternions(channels)
    return channels


def keep_mask(values: np.ndarray, tolerance: float) -> np.ndarray:
    """Which keys to keep of curves sampled every frame (``values`` ``(C, F)``): the fewest,
    both ends always, such that linear interpolation between the kept keys of each curve stays
    within ``tolerance`` of every sample. Ramer-Douglas-Peucker on the value axis (Ramer 1972;
    Douglas & Peucker 1973), split level by level for every curve and segment at once: each
    pass finds the worst sample of every open segment and splits the ones above tolerance."""
    values = np.atleast_2d(np.asarray(values, dtype=np.float64))
    curves, count = values.shape
    keep = np.zeros((curves, count), dtype=bool)
    if count <= 2:
        keep[:] = True
        return keep
    keep[:, 0] = keep[:, -1] = True
    flat = values.ravel()
    seg_curve = np.arange(curves)
    seg_a, seg_b = np.zeros(curves, dtype=np.int64), np.full(curves, count - 1, dtype=np.int64)
    while len(seg_curve):
        inner = seg_b - seg_a - 1
        open_ = inner > 0
        seg_curve, seg_a, seg_b, inner = seg_curve[open_], seg_a[open_], seg_b[open_], inner[open_]
        if not len(seg_curve):
            break
        seg = np.repeat(np.arange(len(seg_curve)), inner)        # segment of each inner sample
        starts = np.cumsum(inner) - inner
        offset = np.arange(int(inner.sum())) - starts[seg] + 1   # 1 .. inner
        index = seg_a[seg] + offset
        base = seg_curve[seg] * count
        first, last = flat[base + seg_a[seg]], flat[base + seg_b[seg]]
        line = first + (last - first) * (offset / (seg_b - seg_a)[seg])
        error = np.abs(flat[base + index] - line)
        worst = np.maximum.reduceat(error, starts)
        at_worst = np.full(len(seg_curve), -1)
        hits = np.flatnonzero(error == worst[seg])
        at_worst[seg[hits]] = hits                    # any sample with the worst error
        split = worst > tolerance
        cut = index[at_worst[split]]
        curve = seg_curve[split]
        keep[curve, cut] = True
        seg_curve = np.concatenate([curve, curve])
        seg_a, seg_b = np.concatenate([seg_a[split], cut]), np.concatenate([cut, seg_b[split]])
    return keep


def keep_indices(values: np.ndarray, tolerance: float) -> np.ndarray:
    """:func:`keep_mask` of one curve, as the indices of the samples to keep."""
    return np.flatnonzero(keep_mask(np.asarray(values)[None, :], tolerance)[0])


# ---------------------------------------------------------------------------------------------
# Hooking a performance up, and taking it back


def has_performance(obj) -> bool:
    return obj.voice_anim.nav.performance is not None


def can_bake(obj) -> bool:
    """True when ``obj`` has animation to flatten (an active action, strips on a track that
    plays, or a performance baked before)."""
    anim = obj.animation_data
    return anim is not None and (anim.action is not None or has_performance(obj)
                                 or any(len(t.strips) and not t.mute for t in anim.nla_tracks))


def key_count(action) -> int:
    """Keys over every F-curve of ``action`` (its first slot on 4.4+)."""
    return sum(len(fc.keyframe_points) for fc in keys.action_fcurves(action)) if action else 0


def _group_name(data_path: str) -> str:
    if data_path.startswith('pose.bones["'):
        return data_path[len('pose.bones["'):].split('"]', 1)[0]
    return ROOT_GROUP


def _track(anim, name: str):
    return next((t for t in anim.nla_tracks if t.name == name), None)


def _set_tracks(anim, state: dict, baked: bool) -> None:
    """The run's tracks while a performance plays (``baked``: the tracks in ``state`` muted, its
    solo track un-soloed), or as the run left them."""
    for name in state.get("muted", []):
        track = _track(anim, name)
        if track is not None:
            track.mute = baked
    solo = _track(anim, state.get("solo") or "")
    if solo is not None:
        solo.is_solo = not baked


def _hook(obj, action, state: dict) -> None:
    """Make ``action`` play alone on ``obj`` (the tracks in ``state`` muted / un-soloed)."""
    anim = obj.animation_data or obj.animation_data_create()
    _set_tracks(anim, state, baked=True)
    source = bpy.data.actions.get(state.get("source") or "")
    if source is not None:
        source.use_fake_user = True   # nothing else uses it while the performance plays
    keys.set_action(obj, action, keys.action_slot(action))
    anim.action_blend_type, anim.action_influence = 'REPLACE', 1.0
    anim.action_extrapolation = 'HOLD'
    obj.voice_anim.nav.performance = action


def _capture_state(obj) -> dict:
    """What :func:`_hook` changes, to put back: the active action (slot, fake user, blending),
    the playing tracks, the solo track."""
    anim = obj.animation_data
    source = anim.action if anim is not None else None
    tracks = list(anim.nla_tracks) if anim is not None else []
    return {"source": source.name if source is not None else "",
            "slot": keys.slot_handle(keys.object_slot(obj)),
            "fake_user": bool(source.use_fake_user) if source is not None else False,
            "muted": [t.name for t in tracks if not t.mute],
            "solo": next((t.name for t in tracks if t.is_solo), ""),
            "blend": anim.action_blend_type if anim is not None else 'REPLACE',
            "influence": float(anim.action_influence) if anim is not None else 1.0,
            "extrapolation": anim.action_extrapolation if anim is not None else 'HOLD'}


def _drop_nla(obj, state: dict) -> None:
    """Replace NLA: remove the clip tracks and the run's root action (never anything else)."""
    anim = obj.animation_data
    for name in TRACK_CLIPS:
        while (track := _track(anim, name)) is not None:
            anim.nla_tracks.remove(track)
    state["muted"] = [n for n in state["muted"] if n not in TRACK_CLIPS]
    source = bpy.data.actions.get(state.get("source") or "")
    if source is not None and source.get(NAVIGATION_PROP):
        source.use_fake_user = False
        if source.users == 0:
            bpy.data.actions.remove(source)
        state.update(source="", slot=None, fake_user=False)


def unbake(obj, remove: bool = True):
    """Take ``obj``'s baked performance back: the action it replaced plays again, with the NLA
    tracks it muted. The performance action is deleted (``remove``) when nothing else uses it;
    returns ``(action, state)`` (``None`` when there was no performance)."""
    nav = obj.voice_anim.nav
    action = nav.performance
    if action is None:
        return None
    try:
        state = json.loads(action.get(STATE_PROP, "{}"))
    except ValueError:
        state = {}
    nav.performance = None
    anim = obj.animation_data
    if anim is not None:
        _set_tracks(anim, state, baked=False)
        if anim.action == action:
            source = bpy.data.actions.get(state.get("source") or "")
            keys.set_action(obj, source, keys.slot_by_handle(source, state.get("slot")))
            if source is not None:
                source.use_fake_user = bool(state.get("fake_user", False))
            anim.action_blend_type = state.get("blend", 'REPLACE')
            anim.action_influence = state.get("influence", 1.0)
            anim.action_extrapolation = state.get("extrapolation", 'HOLD')
    if remove and action.users == 0:
        bpy.data.actions.remove(action)
    return action, state


# ---------------------------------------------------------------------------------------------
# The bake


def _write(obj, frames: np.ndarray, channels: dict, every_frame: bool, tolerance: float):
    """A new "<name> Performance" action holding ``channels`` as LINEAR keys."""
    action = keys.new_action(f"{obj.name} Performance", slot_name=obj.name)
    action[PERFORMANCE_PROP] = True
    names = sorted(channels)
    kept = keep_mask(np.stack([channels[n] for n in names]), tolerance) if names and not \
        every_frame else np.ones((len(names), len(frames)), dtype=bool)
    for (data_path, index), mask in zip(names, kept, strict=True):
        values = channels[(data_path, index)]
        keys.write_fcurve(action, data_path, index, frames[mask], values[mask],
                          group=_group_name(data_path))
    return action


def bake_performance(context, objects, frame_start: int, frame_end: int, *, every_frame: bool = True,
                     tolerance: float = DEFAULT_TOLERANCE, keep_nla: bool = True) -> list:
    """Flatten each character's run into one action; returns the objects baked.

    After it, for every ``obj`` returned:

    * ``obj.voice_anim.nav.performance`` is the new action ("<name> Performance", tagged
      ``["voice_anim_performance"]``) and ``obj.animation_data.action`` is that action (with its
      one Object slot on 4.4+), played with Replace at influence 1;
    * it keys every animated float channel: object ``location`` and ``rotation_euler`` (Euler
      XYZ, as runs key them) and, for armatures, each pose bone's rotation channel (its own
      rotation mode; quaternions normalized) and the Hip's ``location`` (bob and sway; the
      travel is on the object). LINEAR keys on every frame ``frame_start..frame_end``
      (``every_frame``), else a subset, both ends included, that stays within ``tolerance`` of
      the every-frame bake on every frame (see docs/bake_performance.md);
    * ``keep_nla``: the NLA tracks that played are muted and the run's "<name> Navigation"
      action is kept (fake user), so :func:`unbake` (Clear Baked Keys) brings the NLA playback
      back; otherwise the clip tracks and the run's root action are removed.

    A character baked before is taken back first (its performance replaced). Raises
    ``ValueError`` naming the character or setting on bad input; nothing is changed then.
    """
    objects = list(objects)
    _check_inputs(objects, frame_start, frame_end, every_frame, tolerance)
    frames = np.arange(frame_start, frame_end + 1, dtype=np.float64)
    evaluated = _evaluate_taking_back(objects, frames)
    wm = context.window_manager if context is not None else None
    if wm is not None:
        wm.progress_begin(0, len(objects))
    try:
        for i, (obj, channels) in enumerate(zip(objects, evaluated, strict=True)):
            state = _capture_state(obj)
            action = _write(obj, frames, channels, every_frame, tolerance)
            _hook(obj, action, state)
            if not keep_nla:
                _drop_nla(obj, state)
            action[STATE_PROP] = json.dumps(state)
            if wm is not None:
                wm.progress_update(i + 1)
    finally:
        if wm is not None:
            wm.progress_end()
    return objects


def _check_inputs(objects: list, frame_start: int, frame_end: int, every_frame: bool,
                  tolerance: float) -> None:
    if frame_end < frame_start:
        raise ValueError(f"Bake Performance: end frame {frame_end} is before start {frame_start}")
    if not every_frame and not tolerance > 0.0:
        raise ValueError(f"Bake Performance: tolerance {tolerance} must be above 0")
    if not objects:
        raise ValueError("Bake Performance: no characters to bake")
    for obj in objects:
        if not can_bake(obj):
            raise ValueError(f"Bake Performance: {obj.name} has nothing to bake; run Bake "
                             f"Simulation (or Simulate) first")


def _evaluate_taking_back(objects: list, frames: np.ndarray) -> list[dict]:
    """Every object's channels, evaluated from its NLA playback: a performance baked before is
    taken back first, and put back as it was when any evaluation fails (nothing half-done)."""
    taken_back = {}
    try:
        for obj in objects:
            if has_performance(obj):
                taken_back[obj.name] = (obj, unbake(obj, remove=False))
        evaluated = [evaluate(obj, frames) for obj in objects]
    except Exception:
        for obj, (action, state) in taken_back.values():
            _hook(obj, action, state)
        raise
    for _, (action, _) in taken_back.values():
        if action.users == 0:
            bpy.data.actions.remove(action)
    return evaluated
