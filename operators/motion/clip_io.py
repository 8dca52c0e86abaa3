"""Retarget results in and out of Blender data, for the retarget operators and the batch path.

* Writing: :func:`write_result_action` turns a core ``RetargetResult`` into an Action of pose
  keys (:func:`pose_channels`, one bulk :func:`keys.write_fcurves` call per channel);
  :func:`add_clip` makes it a clip of a character (Action + its own NLA track, the newest plays).
* Reading: :func:`motion_from_armature` turns an armature in the scene and its Action into a core
  ``Motion`` (rest pose from ``bone.matrix_local``, F-curves read in bulk through ``keys``; no
  ``frame_set`` stepping), the arrays of :meth:`voice_anim.motion.bvh.Motion.from_arrays`;
  :func:`object_matrices` reads an object's own channels (the root motion a navigation run or
  Bake Performance keys) the same way, and :func:`write_armature_bvh` writes what an armature
  plays as a BVH file with the core's writer: Y-up metres, like the CLI's output (Blender's own
  BVH exporter writes its Z-up axes, which Blender's importer then lays flat).

Axes. The core works in Y-up metres (character faces +Z); Blender in Z-up. Points convert with
``(x, y, z) -> (x, -z, y)`` (:data:`character.Y_UP_TO_Z_UP`). Bone-local pose rotations need no
conversion: the character's bones rest exactly in ``rig.rest_frames`` (converted), so a rotation
in a bone's own frame is the same number in both worlds. The Hip's ``location`` is in its rest
frame too: ``loc = R_rest^T (root - head_rest)``.
"""
from __future__ import annotations

import json
import os
import re

import bpy
import numpy as np

from .. import keys
from .character import Y_UP_TO_Z_UP, build_character, is_character

Z_UP_TO_Y_UP = Y_UP_TO_Z_UP.T
# Marks an Action this module wrote from a retarget result (navigation's "voice_anim_clip" is a
# keyword tag, set by whoever decides which clip plays what; we leave it alone).
RETARGETED_PROP = "voice_anim_retargeted"


def core():
    """The motion core modules; heavy, so imported on first use, not when the add-on loads."""
    from ...voice_anim.motion import bvh, mapping, retarget, rig, rotations
    return bvh, mapping, retarget, rotations, rig


def scene_fps(scene) -> float:
    return scene.render.fps / scene.render.fps_base


def set_scene_fps(scene, fps: float) -> None:
    """Set the scene frame rate to ``fps`` (integer fps with a base for rates like 29.97)."""
    whole = max(1, int(round(fps)))
    scene.render.fps = whole
    scene.render.fps_base = whole / fps


# --------------------------------------------------------------------------- writing a result
def pose_channels(result, obj) -> list[tuple[str, int, np.ndarray, str]]:
    """``(data_path, index_count, values (F, n), group)`` for every key curve of ``result``.

    Rotations follow each pose bone's ``rotation_mode`` (Euler in any order, quaternion or
    axis-angle); the Hip also gets ``location`` in its bone-local rest frame.
    """
    _, _, _, rot, rig = core()
    R = rig.RIG
    out = []
    for j, name in enumerate(result.names):
        pbone = obj.pose.bones.get(name)
        if pbone is None:
            continue
        path = f'pose.bones["{name}"]'
        mode = pbone.rotation_mode
        q = result.local_quaternions[:, j]
        if mode == 'QUATERNION':
            out.append((path + ".rotation_quaternion", 4, rot.qcontinuous(q), name))
        elif mode == 'AXIS_ANGLE':
            q = rot.qcontinuous(q)
            q = q * np.where(q[:, :1] < 0, -1.0, 1.0)
            angle = 2.0 * np.arccos(np.clip(q[:, 0], -1.0, 1.0))
            s = np.sqrt(np.maximum(1.0 - q[:, 0] ** 2, 0.0))
            axis = np.where(s[:, None] > 1e-9, q[:, 1:] / np.maximum(s, 1e-9)[:, None], [0.0, 1.0, 0.0])
            out.append((path + ".rotation_axis_angle", 4, np.column_stack([angle, axis]), name))
        else:
            if mode == R.joints[R.index(name)].rotation_order:
                e = result.euler[:, j]
            else:
                applied = rot.unwrap_euler(rot.qto_euler(q, mode), mode)
                e = np.empty_like(applied)
                for k, a in enumerate(mode):
                    e[:, "XYZ".index(a)] = applied[:, k]
            out.append((path + ".rotation_euler", 3, e, name))
        if j == 0 or name == "Hip":
            loc = (result.root_translation - R.heads[j]) @ R.rest_frames[j]
            out.append((path + ".location", 3, loc, name))
    return out


def write_result_action(obj, result, name: str, frame_start: int = 1):
    """A new Action ``name`` (suffixed on collision) holding ``result`` as keys for ``obj``."""
    action = keys.new_action(name, slot_name=obj.name)
    action.use_fake_user = True
    frames = frame_start + np.arange(result.n_frames, dtype=np.float64)
    for data_path, n, values, group in pose_channels(result, obj):
        keys.write_fcurves(action, data_path, n, frames, values, group=group)
    return action


def clip_metrics_json(result) -> str:
    """The scalar quality metrics of ``result`` as JSON (kept on the Action, shown in the panel)."""
    flat = {k: (bool(v) if isinstance(v, (bool, np.bool_)) else float(v))
            for k, v in (result.metrics or {}).items()
            if isinstance(v, (bool, int, float, np.bool_, np.integer, np.floating))}
    return json.dumps(flat, sort_keys=True) if flat else ""


def clip_metrics(action) -> dict:
    """Metrics stored by :func:`add_clip` on ``action`` ({} if none)."""
    text = action.get("voice_anim_metrics") if action is not None else None
    try:
        return json.loads(text) if text else {}
    except (TypeError, ValueError):
        return {}


def clip_tracks(obj):
    """NLA tracks of ``obj`` that hold one Voice Anim clip (an Action with our marker)."""
    ad = obj.animation_data
    if ad is None:
        return []
    return [t for t in ad.nla_tracks
            if len(t.strips) == 1 and t.strips[0].action is not None
            and t.strips[0].action.get(RETARGETED_PROP)
            and not t.strips[0].action.get("voice_anim_in_place_of")]  # navigation's copies


def add_clip(obj, result, name: str, scene, source_path: str = "", update_duration: bool = True):
    """Write ``result`` as a new clip of character ``obj``: Action + NLA track (newest plays)."""
    start = scene.frame_start
    action = write_result_action(obj, result, name, start)
    action[RETARGETED_PROP] = True
    clip = getattr(action, "voice_anim", None)   # None when used unregistered (the benchmark)
    if clip is not None and not clip.keyword:
        clip.keyword = default_keyword(source_path or name)
    if source_path:
        action["voice_anim_source"] = source_path
    metrics = clip_metrics_json(result)
    if metrics:
        action["voice_anim_metrics"] = metrics
    ad = obj.animation_data or obj.animation_data_create()
    if ad.action is not None and ad.action.get(RETARGETED_PROP):
        ad.action = None  # an older clip made active for editing; it stays on its NLA track
    keys.push_to_nla(obj, action, start=start, track_name=action.name, mute_others=clip_tracks(obj))
    settings = getattr(getattr(obj, "voice_anim", None), "rig", None)
    if settings is not None:
        settings.last_clip = action.name
        settings.source_path = source_path
    if update_duration:
        scene.frame_end = max(scene.frame_end, start + result.n_frames - 1)
    return action


def default_keyword(path: str) -> str:
    """A clip's keyword from its file name when that is a word or two ("dance.bvh" -> "dance",
    "Turn Left.bvh" -> "turn_left"); "" for names like "07_01" (edit it in the Motion Library)."""
    stem = os.path.splitext(os.path.basename(path))[0].strip().lower()
    words = re.split(r"[\s_\-]+", stem)
    if not stem or len(words) > 3 or not all(w.isalpha() for w in words):
        return ""
    return "_".join(words)


def active_clip(obj):
    """The clip that plays on ``obj``: its active action, else the top unmuted clip track's."""
    ad = obj.animation_data
    if ad is None:
        return None
    if ad.action is not None:
        return ad.action
    for track in reversed(list(ad.nla_tracks)):
        if not track.mute and len(track.strips) and track.strips[0].action is not None:
            return track.strips[0].action
    return None


def find_character(context, create: bool = False, name: str = "Character"):
    """The active (or first selected) Voice Anim character; a new one if ``create``."""
    active = context.active_object
    if is_character(active):
        return active
    for obj in context.selected_objects:
        if is_character(obj):
            return obj
    if not create:
        return None
    if context.mode != 'OBJECT':
        bpy.ops.object.mode_set(mode='OBJECT')
    obj = build_character(context, name, tuple(context.scene.cursor.location))
    return obj


# --------------------------------------------------------------------------- reading an armature
def _bone_order(arm) -> list:
    """Bones of ``arm`` with parents before children."""
    out, seen = [], set()
    stack = [b for b in arm.bones if b.parent is None][::-1]
    while stack:
        b = stack.pop()
        if b.name in seen:
            continue
        seen.add(b.name)
        out.append(b)
        stack.extend(list(b.children)[::-1])
    return out


source_action = active_clip  # what plays on a source armature is read the same way


def _channel_reader(action, frames, slot=None):
    """``read(data_path, n, default) -> (F, n)``: the action's curves at ``frames`` (bulk), or
    ``default`` on every frame where the action has no curve (or there is no action)."""
    curves = keys.fcurve_index(action, slot) if action is not None else {}
    F = len(frames)

    def read(data_path, n, default):
        v = None
        if action is not None:
            v = keys.read_fcurves(action, data_path, n, frames, default, slot, curves)
        return np.tile(np.asarray(default, dtype=np.float64), (F, 1)) if v is None else v
    return read


def _rotation_quaternions(read, owner, prefix: str) -> np.ndarray:
    """(F, 4) rotations of ``owner`` (an object or a pose bone) in its ``rotation_mode``."""
    _, _, _, rot, _ = core()
    mode = owner.rotation_mode
    if mode == 'QUATERNION':
        return rot.qnormalize(read(prefix + "rotation_quaternion", 4, tuple(owner.rotation_quaternion)))
    if mode == 'AXIS_ANGLE':
        v = read(prefix + "rotation_axis_angle", 4, tuple(owner.rotation_axis_angle))
        return rot.qfrom_axis_angle(v[:, 1:], v[:, 0])
    v = read(prefix + "rotation_euler", 3, tuple(owner.rotation_euler))
    return rot.qfrom_euler(v[:, ["XYZ".index(a) for a in mode]], mode)


def object_matrices(obj, action, frames) -> np.ndarray:
    """(F, 4, 4) world matrices of ``obj`` playing its own channels from ``action`` at
    ``frames`` (bulk reads): location, rotation in its ``rotation_mode`` and scale; a channel
    the action does not key keeps the object's current value. A parent (and the parent
    inverse) is taken as it is now."""
    _, _, _, rot, _ = core()
    frames = np.asarray(frames, dtype=np.float64).reshape(-1)
    read = _channel_reader(action, frames, keys.object_slot(obj, action) if action is not None else None)
    basis = np.zeros((len(frames), 4, 4))
    basis[:, :3, :3] = rot.qto_matrix(_rotation_quaternions(read, obj, "")) \
        * read("scale", 3, tuple(obj.scale))[:, None, :]
    basis[:, :3, 3] = read("location", 3, tuple(obj.location))
    basis[:, 3, 3] = 1.0
    parent = np.array(obj.matrix_world) @ np.linalg.inv(np.array(obj.matrix_basis))
    return parent @ basis


def _uniform_scale(matrix) -> float:
    """The uniform scale of a 4x4 (or 3x3) matrix (the cube root of its determinant)."""
    return float(abs(np.linalg.det(np.asarray(matrix)[:3, :3])) ** (1.0 / 3.0))


def _pose_bases(obj, bones, action, frames) -> tuple[np.ndarray, np.ndarray]:
    """Pose rotations (F, J, 4) and locations (F, J, 3) of ``bones`` from ``action``."""
    read = _channel_reader(action, frames, keys.object_slot(obj, action) if action is not None else None)
    F, J = len(frames), len(bones)
    basis, loc = np.empty((F, J, 4)), np.zeros((F, J, 3))
    for i, bone in enumerate(bones):
        pb = obj.pose.bones[bone.name]
        prefix = f'pose.bones["{bone.name}"].'
        basis[:, i] = _rotation_quaternions(read, pb, prefix)
        loc[:, i] = read(prefix + "location", 3, tuple(pb.location))
    return basis, loc


def motion_from_armature(obj, action=None, frames=None, frame_time: float | None = None,
                         object_motion=None):
    """A core ``Motion`` of armature ``obj`` playing ``action`` at ``frames`` (bulk reads).

    Rest: ``bone.matrix_local`` through the object's world matrix, converted to Y-up. A BVH-style
    local rotation (world-aligned rest axes) of a bone with rest rotation ``R`` (armature space,
    then world, then Y-up: ``W``) and pose basis ``B`` is ``W B W^-1``; the root's position is
    its pose head ``head + R loc``. Bones other than the root with location curves become full
    position channels (``offset + R loc``), as in the Bandai-Namco files.

    ``object_motion`` (F, 4, 4): the object's world matrix on every frame (root motion keyed on
    the object, :func:`object_matrices`). The rest is then the armature's own (at the object's
    uniform scale) and each frame's object rotation and translation go onto the root joint.
    """
    bvh, _, _, rot, _ = core()
    arm = obj.data
    bones = _bone_order(arm)
    names = [b.name for b in bones]
    index = {n: i for i, n in enumerate(names)}
    parents = np.array([index[b.parent.name] if b.parent else -1 for b in bones], dtype=np.int64)
    if object_motion is None:
        world = np.array(obj.matrix_world)
    else:
        world = np.diag([_uniform_scale(object_motion[0])] * 3 + [1.0])
    to_core = Z_UP_TO_Y_UP @ world[:3, :3]  # Blender armature space -> core world axes (scaled)
    sx = np.linalg.norm(world[:3, :3], axis=0)
    to_core_rot = Z_UP_TO_Y_UP @ (world[:3, :3] / sx)  # rotation only
    heads_arm = np.array([b.head_local for b in bones], float)
    tails_arm = np.array([b.tail_local for b in bones], float)
    rest_rot = np.array([np.array(b.matrix_local)[:3, :3] for b in bones], float)
    rest_rot /= np.linalg.norm(rest_rot, axis=1, keepdims=True)
    heads = heads_arm @ to_core.T + Z_UP_TO_Y_UP @ world[:3, 3]
    tails = tails_arm @ to_core.T + Z_UP_TO_Y_UP @ world[:3, 3]
    offsets = heads.copy()
    offsets[parents >= 0] = heads[parents >= 0] - heads[parents[parents >= 0]]
    has_child = set(int(p) for p in parents if p >= 0)
    end_sites = [None if i in has_child else tails[i] - heads[i] for i in range(len(bones))]

    if action is None:
        action = source_action(obj)
    if frames is None:
        if action is not None:
            lo, hi = action.frame_range
            frames = np.arange(int(round(lo)), int(round(hi)) + 1, dtype=np.float64)
        else:
            frames = np.array([float(bpy.context.scene.frame_current)])
    frames = np.asarray(frames, dtype=np.float64)
    W = np.einsum("ij,bjk->bik", to_core_rot, rest_rot)  # (J,3,3): bone rest frame in core axes
    Wq = rot.qfrom_matrix(W)
    basis, loc = _pose_bases(obj, bones, action, frames)
    local_q = rot.qmul(rot.qmul(Wq[None], basis), rot.qconj(Wq)[None])
    moving = np.abs(loc).max(axis=(0, 2)) > 1e-9
    # bone-local location -> core axes (scaled by the object's scale through to_core)
    loc_core = np.einsum("ij,bjk,fbk->fbi", to_core, rest_rot, loc)
    roots = np.flatnonzero(parents < 0)
    root_pos = heads[roots[0]] + loc_core[:, roots[0]]
    positions = None
    if moving[parents >= 0].any():
        positions = offsets[None] + loc_core
        positions[:, roots] = heads[roots][None] + loc_core[:, roots]
    if object_motion is not None:
        root_pos, positions = _onto_roots(object_motion, roots, heads, loc_core, local_q, positions)
    if frame_time is None:
        frame_time = 1.0 / scene_fps(bpy.context.scene)
    return bvh.Motion.from_arrays(names, parents, offsets, local_q, root_pos, frame_time,
                                  end_sites=end_sites, positions=positions,
                                  path=f"armature {obj.name}")


def _onto_roots(object_motion, roots, heads, loc_core, local_q, positions):
    """Put the object's per-frame rotation and translation onto the root joints (in place for
    ``local_q``); the new root positions (of the first root) and ``positions``."""
    _, _, _, rot, _ = core()
    m = np.asarray(object_motion, dtype=np.float64)
    r = m[:, :3, :3] / np.linalg.norm(m[:, :3, :3], axis=1, keepdims=True)
    r_core = Z_UP_TO_Y_UP @ r @ Z_UP_TO_Y_UP.T            # the rotation in core axes
    t_core = m[:, :3, 3] @ Z_UP_TO_Y_UP.T
    q = rot.qfrom_matrix(r_core)
    moved = {}
    for j in roots:
        p = heads[j] + loc_core[:, j]
        moved[j] = np.einsum("fij,fj->fi", r_core, p) + t_core
        local_q[:, j] = rot.qmul(q, local_q[:, j])
        if positions is not None:
            positions[:, j] = moved[j]
    return moved[roots[0]], positions


def write_armature_bvh(path, obj, action, frames, object_motion=None) -> str:
    """Write what armature ``obj`` plays from ``action`` at ``frames`` as a BVH file with the
    core's writer (atomic): Y-up, metres, the scene's frame time. Returns the path."""
    from ...voice_anim.motion.bvh_writer import write_bvh
    motion = motion_from_armature(obj, action, frames, object_motion=object_motion)
    return write_bvh(path, motion)
