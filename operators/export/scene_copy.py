"""The temporary scene an FBX or glTF export runs in: the user's scene is never touched.

:func:`export_scene` makes a scene named after the character (the FBX exporter names its one
take, and the glTF exporter in ``'SCENE'`` mode its one animation, after the scene) holding
copies of the character and of the meshes it deforms. The copy plays a new action made from the
baked performance, sampled on every frame, with the root motion where game engines look for it:

* ``root_bone=False``, **on the hips**: the copy stands still at the origin and the motion the
  object had (the run's travel and turns) goes into the root bone of the armature (the Hip), so
  the Hip carries the whole path, as Unity's Humanoid rigs and "root motion from hips" expect;
* ``root_bone=True``, **on an added root bone**: a bone named :data:`ROOT_BONE` at the origin
  (lying along +Y on the floor, as Rigify's root does) becomes the parent of the Hip and carries
  the object's motion; the Hip keeps its own bob and sway. Unreal's root motion reads this bone.

An empty (a character without an armature) keeps its motion on its own node: root motion only.

Names: while the export runs the copies carry the original names (the file's nodes are
"Character 1", not "Character 1.001") and the originals a temporary one; a scene or an action
already holding the character's name is renamed for that time too. Everything is put back, and
every temporary data-block removed, on the way out, also when the exporter fails.
"""
from __future__ import annotations

import contextlib

import bpy
import numpy as np

from ...voice_anim.errors import VoiceAnimError
from ...voice_anim.motion import rotations as rot
from .. import keys
from ..motion.clip_io import object_matrices

ROOT_BONE = "root"
ROOT_BONE_LENGTH = 0.25   # metres; any length works, this one reads well in a viewport
_PARKED = " (exporting)"   # suffix of the names parked while the copies carry theirs


class ExportError(VoiceAnimError, ValueError):
    """An export that cannot be done as asked (nothing baked, a folder or file problem); the
    message names the character, folder or file and says what to do. Nothing was written."""


def frames_of(action) -> np.ndarray:
    """Every whole frame of ``action``'s frame range (both ends included)."""
    lo, hi = action.frame_range
    return np.arange(int(round(lo)), int(round(hi)) + 1, dtype=np.float64)


def _decompose(m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Location (F, 3), hemisphere-continuous rotation (F, 4) and scale (F, 3) of matrices."""
    scale = np.linalg.norm(m[:, :3, :3], axis=1)
    q = rot.qcontinuous(rot.qfrom_matrix(m[:, :3, :3] / scale[:, None, :]))
    return m[:, :3, 3].copy(), q, scale


def _pose_basis(values: dict, name: str, pbone, frames) -> np.ndarray:
    """(F, 4, 4) ``matrix_basis`` of pose bone ``name`` from the sampled channels."""
    F = len(frames)
    prefix = f'pose.bones["{name}"].'
    mode = pbone.rotation_mode
    if mode == 'QUATERNION':
        q = rot.qnormalize(values.get(prefix + "rotation_quaternion",
                                      np.tile(tuple(pbone.rotation_quaternion), (F, 1))))
    elif mode == 'AXIS_ANGLE':
        v = values.get(prefix + "rotation_axis_angle", np.tile(tuple(pbone.rotation_axis_angle), (F, 1)))
        q = rot.qfrom_axis_angle(v[:, 1:], v[:, 0])
    else:
        e = values.get(prefix + "rotation_euler", np.tile(tuple(pbone.rotation_euler), (F, 1)))
        q = rot.qfrom_euler(e[:, ["XYZ".index(a) for a in mode]], mode)
    m = np.zeros((F, 4, 4))
    m[:, :3, :3] = rot.qto_matrix(q) * values.get(prefix + "scale", np.tile(tuple(pbone.scale), (F, 1)))[:, None]
    m[:, :3, 3] = values.get(prefix + "location", np.tile(tuple(pbone.location), (F, 1)))
    m[:, 3, 3] = 1.0
    return m


_POSE_SIZES = {"location": 3, "rotation_euler": 3, "rotation_quaternion": 4, "rotation_axis_angle": 4,
               "scale": 3}


def sampled_pose_channels(obj, action, frames) -> dict:
    """``{data_path: (F, n)}``: every pose-bone transform curve of ``action`` on ``frames``."""
    slot = keys.object_slot(obj, action)
    index = keys.fcurve_index(action, slot)
    out = {}
    for path in index:
        if not path.startswith('pose.bones["'):
            continue
        bone, _, prop = path[len('pose.bones["'):].partition('"].')
        pbone = obj.pose.bones.get(bone)
        if pbone is None or prop not in _POSE_SIZES:
            continue
        n = _POSE_SIZES[prop]
        out[path] = keys.read_fcurves(action, path, n, frames, tuple(getattr(pbone, prop)), slot, index)
    return out


def root_bone_names(armature) -> list[str]:
    return [b.name for b in armature.bones if b.parent is None]


def export_channels(obj, action, frames, root_bone: bool):
    """``(channels, static_scale)``: the curves the export copy plays, as ``[(data_path, n,
    values (F, n), group)]``, and the uniform scale the copy keeps (the object's own). Root
    motion as described in the module docstring; rotations the export moves are quaternions."""
    world = object_matrices(obj, action, frames)
    scale = float(abs(np.linalg.det(world[0, :3, :3])) ** (1.0 / 3.0))
    local = world.copy()
    local[:, :3, :] /= scale        # the motion in the copy's (scaled) frame
    if obj.type != 'ARMATURE':
        loc, q, s = _decompose(world)
        return [("location", 3, loc, None), ("rotation_quaternion", 4, q, None), ("scale", 3, s, None)], 1.0
    values = sampled_pose_channels(obj, action, frames)
    roots = root_bone_names(obj.data)
    channels = []
    if root_bone:
        loc, q, _ = _decompose(local)   # the root bone's rest is the identity (see add_root_bone)
        channels += [(f'pose.bones["{ROOT_BONE}"].location', 3, loc, ROOT_BONE),
                     (f'pose.bones["{ROOT_BONE}"].rotation_quaternion', 4, q, ROOT_BONE)]
        moved = set()
    else:
        moved = set(roots)
        for name in roots:
            rest = np.array(obj.data.bones[name].matrix_local)
            target = local @ rest @ _pose_basis(values, name, obj.pose.bones[name], frames)
            loc, q, s = _decompose(np.linalg.inv(rest) @ target)
            prefix = f'pose.bones["{name}"].'
            channels += [(prefix + "location", 3, loc, name), (prefix + "rotation_quaternion", 4, q, name),
                         (prefix + "scale", 3, s, name)]
    for path, v in values.items():
        bone = path[len('pose.bones["'):].partition('"]')[0]
        if bone not in moved:
            channels.append((path, v.shape[1], v, bone))
    return channels, scale


# --------------------------------------------------------------------------- the scene
class _Session:
    """What one export changed in ``bpy.data``, to take back (:meth:`restore`)."""

    def __init__(self):
        self.renamed: list[tuple[object, str]] = []   # (data-block, its name before)
        self.created: list[tuple[object, object]] = []  # (collection of bpy.data, data-block)

    def park(self, collection, name: str) -> None:
        """Free ``name`` in ``collection`` (rename what holds it, to put back later)."""
        holder = collection.get(name)
        if holder is not None:
            self.renamed.append((holder, holder.name))
            holder.name = name + _PARKED

    def new(self, collection, block):
        self.created.append((collection, block))
        return block

    def give_name(self, collection, block, name: str) -> None:
        """``block`` takes ``name``; what held it is parked."""
        self.park(collection, name)
        block.name = name

    def restore(self) -> None:
        for collection, block in reversed(self.created):
            with contextlib.suppress(ReferenceError):
                collection.remove(block)
        for block, name in reversed(self.renamed):
            with contextlib.suppress(ReferenceError):
                block.name = name
        self.created.clear()
        self.renamed.clear()


def _copy_deformed_meshes(session, obj, copy, scene) -> None:
    """Copies of the meshes parented to ``obj`` (its body), deformed by ``copy`` instead. They
    stay unparented where they rest (glTF wants a skinned mesh at the root: its node's parents
    would not move it), the Armature modifier moves them."""
    for child in obj.children:
        if child.type != 'MESH':
            continue
        body = session.new(bpy.data.objects, child.copy())
        body.animation_data_clear()
        body.parent = None
        body.matrix_world = copy.matrix_world @ child.matrix_parent_inverse @ child.matrix_basis
        for modifier in body.modifiers:
            if modifier.type == 'ARMATURE' and modifier.object == obj:
                modifier.object = copy
        scene.collection.objects.link(body)
        _shown(body, scene)
        session.give_name(bpy.data.objects, body, child.name)


def _shown(obj, scene) -> None:
    """A copy the exporters see: a hidden original must not hide its copy from them."""
    obj.hide_viewport = obj.hide_render = False
    obj.hide_set(False, view_layer=scene.view_layers[0])


def add_root_bone(context, scene, copy) -> None:
    """A bone :data:`ROOT_BONE` at the origin (rest = identity) becomes the parent of the
    armature's root bones. Edit mode on the copy, inside the temporary scene."""
    view_layer = scene.view_layers[0]
    roots = root_bone_names(copy.data)
    if ROOT_BONE in copy.data.bones:
        raise ExportError(f"{copy.name}: the armature already has a bone named '{ROOT_BONE}'; "
                         "export with the root motion on the hips instead")
    view_layer.objects.active = copy
    with context.temp_override(scene=scene, view_layer=view_layer, active_object=copy, object=copy):
        bpy.ops.object.mode_set(mode='EDIT')
        try:
            bones = copy.data.edit_bones
            root = bones.new(ROOT_BONE)
            root.head, root.tail, root.roll = (0.0, 0.0, 0.0), (0.0, ROOT_BONE_LENGTH, 0.0), 0.0
            for name in roots:
                bones[name].parent = root
                bones[name].use_connect = False
        finally:
            bpy.ops.object.mode_set(mode='OBJECT')


@contextlib.contextmanager
def export_scene(context, obj, action, root_bone: bool = False):
    """A temporary scene named after ``obj`` holding a copy of it playing ``action`` (see the
    module docstring); yields the scene. Everything is removed and renamed back on exit."""
    session = _Session()
    frames = frames_of(action)
    source = context.scene
    try:
        session.park(bpy.data.scenes, obj.name)
        scene = session.new(bpy.data.scenes, bpy.data.scenes.new(obj.name))
        scene.render.fps, scene.render.fps_base = source.render.fps, source.render.fps_base
        scene.frame_start, scene.frame_end = int(frames[0]), int(frames[-1])
        scene.frame_current = scene.frame_start
        copy = session.new(bpy.data.objects, obj.copy())
        if obj.type == 'ARMATURE':
            copy.data = session.new(bpy.data.armatures, obj.data.copy())
            session.give_name(bpy.data.armatures, copy.data, obj.data.name)
        copy.animation_data_clear()
        copy.parent = None
        copy.constraints.clear()
        scene.collection.objects.link(copy)
        _shown(copy, scene)
        session.give_name(bpy.data.objects, copy, obj.name)
        channels, scale = export_channels(obj, action, frames, root_bone and obj.type == 'ARMATURE')
        copy.matrix_world = np.diag([scale, scale, scale, 1.0]).tolist()
        if obj.type == 'ARMATURE':
            _copy_deformed_meshes(session, obj, copy, scene)
            if root_bone:
                add_root_bone(context, scene, copy)
        _play(session, copy, channels, frames, obj.name)
        yield scene
    finally:
        session.restore()


def _play(session, copy, channels, frames, name: str) -> None:
    """A new action ``name`` with ``channels`` (every frame, linear), made ``copy``'s; the
    rotations it writes as quaternions switch their owners to quaternion mode."""
    session.park(bpy.data.actions, name)
    action = session.new(bpy.data.actions, keys.new_action(name, slot_name=copy.name))
    for data_path, n, values, group in channels:
        keys.write_fcurves(action, data_path, n, frames, values, group=group)
        if data_path.endswith("rotation_quaternion"):
            owner = copy.pose.bones[group] if group is not None else copy
            owner.rotation_mode = 'QUATERNION'
    keys.assign_action(copy, action)
