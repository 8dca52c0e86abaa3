"""Bulk key writing and reading for Actions: the fast path between numpy arrays and F-curves.

Every clip the add-on writes (retargeted rotations, root location, navigation root keys) goes
through :func:`write_fcurves`: ``keyframe_points.add(n)`` once, then ``foreach_set('co')`` and
``foreach_set('interpolation')`` with flat arrays, then ``fcurve.update()``. That is one call
per F-curve instead of one ``keyframe_insert`` per key (see ``bench/bench_retarget_speed.py``
for the measured difference).

Actions changed in Blender 4.4 (layered actions with slots and channelbags). The helpers here
use the slotted API when it exists and the legacy ``action.fcurves`` otherwise, so callers
never care which Blender they run in:

* :func:`new_action` makes an Action (Blender adds ``.001`` suffixes on name collisions, so
  nothing existing is overwritten) and, on 4.4+, one Object slot for it.
* :func:`write_fcurves` / :func:`read_fcurves` move ``(frames, values)`` arrays in and out.
* :func:`assign_action` and :func:`push_to_nla` hang an Action on an object (active action, or
  an NLA track + strip), setting the slot where the Blender version has slots.
"""
from __future__ import annotations

import bpy
import numpy as np

__all__ = [
    "INTERPOLATION",
    "HAS_SLOTS",
    "new_action",
    "action_slot",
    "channelbag",
    "action_fcurves",
    "ensure_fcurves",
    "write_fcurves",
    "read_fcurves",
    "fcurve_index",
    "fcurve_frame_range",
    "assign_action",
    "push_to_nla",
]

# RNA enum values of Keyframe.interpolation, as foreach_set wants them.
INTERPOLATION = {'CONSTANT': 0, 'LINEAR': 1, 'BEZIER': 2}

# Blender 4.4+ has layered actions (Action.slots); older versions only Action.fcurves.
HAS_SLOTS = "slots" in bpy.types.Action.bl_rna.properties


def new_action(name: str, slot_name: str | None = None, id_type: str = 'OBJECT'):
    """A new Action called ``name`` (or ``name.001``... if taken); on 4.4+ with one slot."""
    action = bpy.data.actions.new(name)
    if HAS_SLOTS:
        action.slots.new(id_type=id_type, name=slot_name or name)
    return action


def action_slot(action):
    """The slot the add-on writes into (the first one), or ``None`` before Blender 4.4."""
    if not HAS_SLOTS:
        return None
    if len(action.slots) == 0:
        action.slots.new(id_type='OBJECT', name=action.name)
    return action.slots[0]


def channelbag(action, slot=None, ensure: bool = True):
    """The F-curve container of ``slot`` (default: the first slot) on 4.4+; ``None`` before."""
    if not HAS_SLOTS:
        return None
    slot = slot or action_slot(action)
    if len(action.layers) == 0:
        if not ensure:
            return None
        action.layers.new("Layer")
    layer = action.layers[0]
    if len(layer.strips) == 0:
        if not ensure:
            return None
        layer.strips.new(type='KEYFRAME')
    strip = layer.strips[0]
    if ensure:
        return strip.channelbag(slot, ensure=True)
    return strip.channelbag(slot)


def action_fcurves(action, slot=None):
    """All F-curves of ``action`` for ``slot`` (the first slot by default), as a list."""
    if not HAS_SLOTS:
        return list(action.fcurves)
    if slot is None and len(action.slots) == 0:
        return []
    bag = channelbag(action, slot, ensure=False)
    return list(bag.fcurves) if bag is not None else []


def _group(container, name):
    if name is None:
        return None
    group = container.groups.get(name)
    return group if group is not None else container.groups.new(name)


def ensure_fcurves(action, data_path: str, index_count: int, group: str | None = None, slot=None):
    """The ``index_count`` F-curves of ``data_path`` (indices 0..n-1), created if missing."""
    if HAS_SLOTS:
        container = channelbag(action, slot, ensure=True)
    else:
        container = action
    curves = []
    grp = _group(container, group)
    for index in range(index_count):
        fcurve = container.fcurves.find(data_path, index=index)
        if fcurve is None:
            fcurve = container.fcurves.new(data_path, index=index)
        if grp is not None and fcurve.group != grp:
            fcurve.group = grp
        curves.append(fcurve)
    return curves


def write_fcurves(action, data_path: str, index_count: int, frames, values, group: str | None = None,
                  interpolation: str = 'LINEAR', slot=None):
    """Replace the keys of ``data_path[0..index_count-1]`` with ``values`` at ``frames``.

    ``frames`` is ``(F,)`` (scene frame numbers, may be fractional) and ``values`` is
    ``(F, index_count)`` (or ``(F,)`` when ``index_count`` is 1). Any keys already on those
    F-curves are removed first, so writing twice never doubles keys. Returns the F-curves.
    """
    frames = np.asarray(frames, dtype=np.float64).reshape(-1)
    values = np.asarray(values, dtype=np.float64).reshape(len(frames), -1)
    if values.shape[1] != index_count:
        raise ValueError(f"write_fcurves({data_path!r}): values have {values.shape[1]} columns, "
                         f"expected index_count={index_count}")
    if not np.all(np.isfinite(values)):
        raise ValueError(f"write_fcurves({data_path!r}): values contain NaN or infinity")
    n = len(frames)
    co = np.empty((n, 2), dtype=np.float32)
    co[:, 0] = frames
    ipo = np.full(n, INTERPOLATION[interpolation], dtype=np.int32)
    curves = ensure_fcurves(action, data_path, index_count, group, slot)
    for index, fcurve in enumerate(curves):
        points = fcurve.keyframe_points
        if len(points):
            if hasattr(points, "clear"):
                points.clear()
            else:  # very old Blender: no clear()
                for _ in range(len(points)):
                    points.remove(points[-1], fast=True)
        points.add(n)
        co[:, 1] = values[:, index]
        points.foreach_set("co", co.ravel())
        points.foreach_set("interpolation", ipo)
        fcurve.update()
    return curves


def fcurve_frame_range(fcurves) -> tuple[float, float] | None:
    """(first, last) key frame over ``fcurves``, or ``None`` when none has a key."""
    lo, hi = np.inf, -np.inf
    for fcurve in fcurves:
        points = fcurve.keyframe_points
        if len(points):
            lo = min(lo, points[0].co[0])
            hi = max(hi, points[-1].co[0])
    return None if lo > hi else (float(lo), float(hi))


def read_fcurve(fcurve, frames: np.ndarray) -> np.ndarray:
    """Values of ``fcurve`` at ``frames``, in bulk when possible.

    Keys read with one ``foreach_get``. When the curve has a key on every requested frame
    (what importers write), the key values are the answer; linear curves are interpolated with
    numpy. Only sparse curves with other interpolations (hand-keyed Bezier) fall back to
    ``fcurve.evaluate`` per frame, which is exact but slower.
    """
    points = fcurve.keyframe_points
    n = len(points)
    if n == 0:
        return np.zeros(len(frames))
    co = np.empty(n * 2, dtype=np.float32)
    points.foreach_get("co", co)
    co = co.reshape(n, 2).astype(np.float64)
    key_frames, key_values = co[:, 0], co[:, 1]
    if n == 1:
        return np.full(len(frames), key_values[0])
    ipo = np.empty(n, dtype=np.int32)
    points.foreach_get("interpolation", ipo)
    if len(fcurve.modifiers) or (fcurve.extrapolation == 'LINEAR'
                                 and (frames.min() < key_frames[0] or frames.max() > key_frames[-1])):
        return np.array([fcurve.evaluate(float(f)) for f in frames])
    inside = frames[(frames >= key_frames[0]) & (frames <= key_frames[-1])]
    pos = np.clip(np.searchsorted(key_frames, inside), 0, n - 1)
    every_frame_keyed = bool(np.all(np.abs(key_frames[pos] - inside) < 1e-4))
    if every_frame_keyed or np.all(ipo[:-1] == INTERPOLATION['LINEAR']):
        return np.interp(frames, key_frames, key_values)  # constant extrapolation outside
    return np.array([fcurve.evaluate(float(f)) for f in frames])


def fcurve_index(action, slot=None) -> dict:
    """``{data_path: {array_index: fcurve}}`` of ``action``, for many :func:`read_fcurves` calls."""
    index: dict = {}
    for fc in action_fcurves(action, slot):
        index.setdefault(fc.data_path, {})[fc.array_index] = fc
    return index


def read_fcurves(action, data_path: str, index_count: int, frames, default=0.0, slot=None,
                 index: dict | None = None):
    """``(F, index_count)`` values of ``data_path`` at ``frames``, or ``None`` if no curve exists.

    Missing indices of an existing property get ``default`` (a scalar or a per-index sequence).
    ``index`` (from :func:`fcurve_index`) saves scanning the action's curves on every call.
    """
    frames = np.asarray(frames, dtype=np.float64).reshape(-1)
    if index is None:
        index = fcurve_index(action, slot)
    curves = index.get(data_path, {})
    if not curves:
        return None
    defaults = np.broadcast_to(np.asarray(default, dtype=np.float64), (index_count,))
    out = np.empty((len(frames), index_count))
    for index in range(index_count):
        fcurve = curves.get(index)
        out[:, index] = read_fcurve(fcurve, frames) if fcurve is not None else defaults[index]
    return out


def assign_action(obj, action):
    """Make ``action`` the active action of ``obj`` (with its slot on 4.4+)."""
    ad = obj.animation_data or obj.animation_data_create()
    ad.action = action
    if HAS_SLOTS and action is not None and ad.action_slot is None:
        ad.action_slot = action_slot(action)
    return ad


def push_to_nla(obj, action, start: float = 1.0, track_name: str | None = None, mute_others=()):
    """Put ``action`` on a new NLA track of ``obj`` as one strip starting at ``start``.

    ``mute_others`` lists existing tracks to mute, so the new clip is the one that plays.
    Returns ``(track, strip)``.
    """
    ad = obj.animation_data or obj.animation_data_create()
    for track in mute_others:
        track.mute = True
    track = ad.nla_tracks.new()
    track.name = track_name or action.name
    strip = track.strips.new(action.name, int(round(start)), action)
    if HAS_SLOTS and strip.action_slot is None:
        strip.action_slot = action_slot(action)
    return track, strip
