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
  nothing existing is overwritten) and, on 4.4+, one Object slot for it;
  :func:`new_object_action` also makes it an object's active action, ready for keys.
* :func:`write_fcurves` / :func:`read_fcurves` move ``(frames, values)`` arrays in and out
  (:func:`read_fcurves` samples at given frames; :func:`read_keys` / :func:`object_keys` return
  the keys as stored); :func:`write_fcurve` writes one curve with its own frames;
  :func:`evaluate_fcurve` evaluates a curve at fractional times as Blender does (NLA strip
  time); :func:`insert_key` adds one key per channel (live recording).
* :func:`curve_keys` / :func:`set_key_values` read and rewrite the key values of existing
  curves in place (frames unchanged).
* :func:`assign_action` and :func:`push_to_nla` hang an Action on an object (active action, or
  an NLA track + strip), setting the slot where the Blender version has slots;
  :func:`object_slot`, :func:`slot_handle`, :func:`slot_by_handle` and :func:`set_action` let
  callers remember an object's action with its slot and put both back.
"""
from __future__ import annotations

import bpy
import numpy as np

__all__ = [
    "INTERPOLATION",
    "HAS_SLOTS",
    "new_action",
    "new_object_action",
    "action_slot",
    "channelbag",
    "action_fcurves",
    "ensure_fcurves",
    "write_fcurves",
    "write_fcurve",
    "evaluate_fcurve",
    "insert_key",
    "read_fcurve",
    "read_fcurves",
    "read_keys",
    "object_keys",
    "curve_keys",
    "set_key_values",
    "fcurve_index",
    "fcurve_frame_range",
    "assign_action",
    "set_action",
    "object_slot",
    "slot_handle",
    "slot_by_handle",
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


def new_object_action(obj, name: str):
    """A new Action ``name`` made the active action of ``obj``, ready for keys: on 4.4+ with a
    slot named after ``obj`` (assigned) and its layer, strip and channel bag."""
    action = new_action(name, slot_name=obj.name)
    assign_action(obj, action)
    channelbag(action)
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


def _container(action, slot=None, ensure: bool = True):
    """What holds the F-curves: the slot's channel bag on 4.4+, the action itself before."""
    return channelbag(action, slot, ensure=ensure) if HAS_SLOTS else action


def ensure_fcurves(action, data_path: str, index_count: int, group: str | None = None, slot=None):
    """The ``index_count`` F-curves of ``data_path`` (indices 0..n-1), created if missing."""
    container = _container(action, slot)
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
    curves = ensure_fcurves(action, data_path, index_count, group, slot)
    for index, fcurve in enumerate(curves):
        _fill_keys(fcurve, frames, values[:, index], interpolation)
    return curves


def _fill_keys(fcurve, frames: np.ndarray, values: np.ndarray, interpolation: str) -> None:
    """Replace every key of ``fcurve`` with ``values`` at ``frames`` (two bulk ``foreach_set``)."""
    n = len(frames)
    co = np.empty((n, 2), dtype=np.float32)
    co[:, 0] = frames
    co[:, 1] = values
    points = fcurve.keyframe_points
    if len(points):
        if hasattr(points, "clear"):
            points.clear()
        else:  # very old Blender: no clear()
            for _ in range(len(points)):
                points.remove(points[-1], fast=True)
    points.add(n)
    points.foreach_set("co", co.ravel())
    points.foreach_set("interpolation", np.full(n, INTERPOLATION[interpolation], dtype=np.int32))
    fcurve.update()


def write_fcurve(action, data_path: str, index: int, frames, values, group: str | None = None,
                 interpolation: str = 'LINEAR', slot=None):
    """Replace the keys of the one F-curve ``data_path[index]`` (made if missing) with ``values``
    at ``frames`` (both ``(K,)``); unlike :func:`write_fcurves`, each channel may have its own
    frames (a simplified bake keeps different frames per curve). Returns the F-curve."""
    frames = np.asarray(frames, dtype=np.float64).reshape(-1)
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    if len(values) != len(frames) or not np.all(np.isfinite(values)):
        raise ValueError(f"write_fcurve({data_path!r}[{index}]): {len(values)} finite values "
                         f"needed for {len(frames)} frames")
    fcurve = _find_or_new(_container(action, slot), data_path, index, group)
    _fill_keys(fcurve, frames, values, interpolation)
    return fcurve


def _find_or_new(container, data_path: str, index: int, group: str | None):
    """The container's curve for ``data_path[index]``; a new one gets ``group``."""
    fcurve = container.fcurves.find(data_path, index=index)
    if fcurve is None:
        fcurve = container.fcurves.new(data_path, index=index)
        grp = _group(container, group)
        if grp is not None:
            fcurve.group = grp
    return fcurve


def insert_key(action, data_path: str, frame: float, values, group: str | None = None, slot=None,
               interpolation: str = 'LINEAR') -> None:
    """One key per channel of ``data_path`` at ``frame`` (``values[i]`` on index ``i``).

    For recording a few keys at a time (a live run keys each frame as it plays); bulk writes go
    through :func:`write_fcurves`. A curve made here gets ``group``; existing ones keep theirs.
    """
    container = _container(action, slot)
    for index, value in enumerate(values):
        fcurve = _find_or_new(container, data_path, index, group)
        key = fcurve.keyframe_points.insert(frame, float(value), options={'FAST'})
        key.interpolation = interpolation


def _key_co(fcurve) -> np.ndarray:
    """The keys of ``fcurve`` as a flat float64 ``[frame0, value0, frame1, ...]`` array."""
    points = fcurve.keyframe_points
    co = np.empty(2 * len(points))
    points.foreach_get("co", co)
    return co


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


def _curve_keys(fcurve, cache: dict | None):
    """``(key frames, key values, interpolation kind or None)`` of ``fcurve``; kind None means
    numpy cannot evaluate it (Bezier, mixed interpolation, modifiers)."""
    pointer = fcurve.as_pointer() if cache is not None else None
    if pointer in (cache or {}):
        return cache[pointer]
    points = fcurve.keyframe_points
    n = len(points)
    co = np.empty(n * 2, dtype=np.float32)
    ipo = np.empty(n, dtype=np.int32)
    if n:
        points.foreach_get("co", co)
        points.foreach_get("interpolation", ipo)
    kinds = set(ipo[:-1].tolist()) if n > 1 else {INTERPOLATION['LINEAR']}
    numpy_kind = len(kinds) == 1 and not kinds - {INTERPOLATION['LINEAR'], INTERPOLATION['CONSTANT']}
    kind = kinds.pop() if numpy_kind and not len(fcurve.modifiers) else None
    found = (co[0::2].astype(np.float64), co[1::2].astype(np.float64), kind)
    if cache is not None:
        cache[pointer] = found
    return found


def evaluate_fcurve(fcurve, times, cache: dict | None = None) -> np.ndarray:
    """``fcurve`` evaluated at any (fractional) ``times``, as Blender evaluates it.

    Curves whose keys are all LINEAR or all CONSTANT (what the add-on writes) are evaluated with
    numpy, in single precision like Blender (constant or linear extrapolation). Anything else
    (Bezier, mixed interpolation, modifiers) falls back to ``fcurve.evaluate`` per time, which is
    exact and slower. Unlike :func:`read_fcurve`, never assumes the times fall on keys.
    ``cache`` (a dict kept by the caller while the curves do not change) saves reading the keys
    of a curve again, e.g. a clip played by several strips.
    """
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    key_frames, key_values, kind = _curve_keys(fcurve, cache)
    n = len(key_frames)
    if kind is None or (n == 0 and len(fcurve.modifiers)):
        return np.array([fcurve.evaluate(float(t)) for t in times])
    if n == 0 or len(times) == 0:
        return np.zeros(len(times))
    t32 = times.astype(np.float32).astype(np.float64)
    if kind == INTERPOLATION['CONSTANT']:
        pos = np.clip(np.searchsorted(key_frames, t32, side='right') - 1, 0, n - 1)
        out = key_values[pos]
    else:
        out = np.interp(t32, key_frames, key_values)
    if fcurve.extrapolation == 'LINEAR' and n > 1:
        # Blender extrapolates linearly along the first/last key's segment (linear keys).
        lo, hi = t32 < key_frames[0], t32 > key_frames[-1]
        slope_lo = (key_values[1] - key_values[0]) / max(key_frames[1] - key_frames[0], 1e-12)
        slope_hi = (key_values[-1] - key_values[-2]) / max(key_frames[-1] - key_frames[-2], 1e-12)
        out[lo] = key_values[0] + slope_lo * (t32[lo] - key_frames[0])
        out[hi] = key_values[-1] + slope_hi * (t32[hi] - key_frames[-1])
    return out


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


def read_keys(action, data_path: str, index_count: int, slot=None) -> tuple[np.ndarray, np.ndarray]:
    """The stored keys of ``data_path[0..index_count-1]``: frames ``(K,)`` and values
    ``(K, index_count)`` (the curves must exist and have keys on the same frames; the frames are
    those of the last index). ``slot`` defaults to the action's first slot."""
    container = _container(action, slot, ensure=False)
    frames, columns = None, []
    for index in range(index_count):
        fcurve = container.fcurves.find(data_path, index=index) if container is not None else None
        if fcurve is None:
            raise KeyError(f"{action.name}: no F-curve {data_path}[{index}]")
        co = _key_co(fcurve)
        frames = co[0::2]
        columns.append(co[1::2])
    return frames, np.stack(columns, axis=1)


def object_keys(obj, data_path: str, index_count: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`read_keys` of ``obj``'s active action, in the slot ``obj`` plays."""
    action = obj.animation_data.action
    return read_keys(action, data_path, index_count, object_slot(obj, action))


def curve_keys(action, data_path: str, slot=None) -> dict:
    """``{array_index: (frames, values)}`` of every F-curve of ``data_path`` (float64 arrays)."""
    out = {}
    for fcurve in action_fcurves(action, slot):
        if fcurve.data_path == data_path:
            co = _key_co(fcurve)
            out[fcurve.array_index] = (co[0::2], co[1::2])
    return out


def set_key_values(action, data_path: str, values: dict, slot=None) -> None:
    """Overwrite the key values of existing curves of ``data_path`` in place: ``values`` maps an
    array index to one value per key (frames and interpolation stay)."""
    for fcurve in action_fcurves(action, slot):
        if fcurve.data_path == data_path and fcurve.array_index in values:
            co = _key_co(fcurve)
            co[1::2] = values[fcurve.array_index]
            fcurve.keyframe_points.foreach_set("co", co)
            fcurve.update()


def object_slot(obj, action=None):
    """The slot ``obj`` plays (of ``action`` when given: ``None`` unless it is ``obj``'s active
    action); always ``None`` before Blender 4.4."""
    ad = obj.animation_data
    if not HAS_SLOTS or ad is None:
        return None
    if action is not None and ad.action != action:
        return None
    return ad.action_slot


def slot_handle(slot) -> int | None:
    """A slot's handle (stable while the action lives), to find it again; ``None`` for no slot."""
    return slot.handle if slot is not None else None


def slot_by_handle(action, handle: int | None):
    """The slot of ``action`` with ``handle``, or ``None`` (no such slot, or before 4.4)."""
    if not HAS_SLOTS or action is None or handle is None:
        return None
    return next((slot for slot in action.slots if slot.handle == handle), None)


def set_action(obj, action, slot=None):
    """Make ``action`` (or nothing) the active action of ``obj``, playing ``slot`` when one is
    given (4.4+); unlike :func:`assign_action`, no slot is picked or made otherwise."""
    ad = obj.animation_data or obj.animation_data_create()
    ad.action = action
    if HAS_SLOTS and action is not None and slot is not None:
        ad.action_slot = slot
    return ad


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
