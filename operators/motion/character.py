"""The "Add Voice Anim Character" operator: the 16-bone armature of ``voice_anim.motion.rig`` + a body.

The armature is built from the rig data so that pose values in Blender are the core's values:

* every bone's rest matrix (``bone.matrix_local``) is exactly ``rig.rest_frames[i]`` with its
  head at ``rig.heads[i]``, both converted from the core's Y-up world to Blender's Z-up with
  ``(x, y, z) -> (x, -z, y)`` (:data:`Y_UP_TO_Z_UP`). The core's bone-local rotations
  (``RetargetResult.local_quaternions`` / ``euler``) are therefore the pose bones' rotations
  unchanged, because a rotation expressed in a bone's own rest frame does not depend on the
  world axes;
* ``rotation_mode`` is the joint's ``rotation_order``; rotation axes outside the joint's DOF are
  locked, only the Hip may translate;
* joints with anatomical limits get a Limit Rotation constraint in local space (knees and
  elbows bend one way).

The body is a low-poly mesh, one tapered 8-sided tube per bone (a box-like pelvis and chest,
a taller head), every vertex weighted 1.0 to its bone, deformed by an Armature modifier.
Everything is created with bulk calls (``from_pydata``, ``vertex_groups[i].add``).

``build_character`` needs no registered add-on, so ``operators/batch.py`` can use it headless.
"""
from __future__ import annotations

import math

import bpy
import numpy as np
from bpy.props import BoolProperty, StringProperty
from mathutils import Matrix

from ...voice_anim.motion.rig import RIG

# Core world (Y-up, faces +Z) -> Blender world (Z-up, faces -Y): (x, y, z) -> (x, -z, y).
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])

# Cross-section half-widths of the body tube of each bone, (along bone X, along bone Z), metres,
# at the head and at the tail of the bone.
_BODY_RADII = {
    "Hip": ((0.15, 0.10), (0.15, 0.10)),
    "Trunk_comp": ((0.14, 0.10), (0.18, 0.11)),
    "Neck": ((0.05, 0.05), (0.05, 0.05)),
    "Head_comp": ((0.085, 0.10), (0.08, 0.09)),
    "Shoulder": ((0.055, 0.055), (0.045, 0.045)),
    "Forearm": ((0.045, 0.045), (0.035, 0.035)),
    "Hand": ((0.02, 0.045), (0.015, 0.04)),
    "Thigh": ((0.08, 0.08), (0.055, 0.055)),
    "Shin": ((0.055, 0.055), (0.04, 0.04)),
    "Foot": ((0.045, 0.04), (0.04, 0.02)),
}
_SIDES = 8
# Tubes that start before their bone's head (metres along the bone), so the pelvis covers the
# hip joints and the shoulders meet the chest.
_BODY_EXTEND = {"Hip": 0.09, "Left_Shoulder": 0.03, "Right_Shoulder": 0.03}


def rest_matrices_blender() -> np.ndarray:
    """(J, 4, 4) armature-space rest matrices of the rig bones in Blender axes."""
    mats = np.zeros((len(RIG.names), 4, 4))
    mats[:, :3, :3] = Y_UP_TO_Z_UP @ RIG.rest_frames
    mats[:, :3, 3] = RIG.heads @ Y_UP_TO_Z_UP.T
    mats[:, 3, 3] = 1.0
    return mats


def _radii(name: str):
    return _BODY_RADII.get(name) or _BODY_RADII[name.split("_", 1)[1]]


def body_mesh_arrays():
    """Vertices (V, 3) in armature space, quad/n-gon faces and the bone index of each vertex."""
    angles = np.linspace(0.0, 2.0 * math.pi, _SIDES, endpoint=False)
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=1)  # (S, 2) in the bone's X/Z plane
    verts, faces, owner = [], [], []
    mats = rest_matrices_blender()
    for j, name in enumerate(RIG.names):
        (hx, hz), (tx, tz) = _radii(name)
        length = float(RIG.lengths[j])
        local = []
        start = -_BODY_EXTEND.get(name, 0.0)
        for y, (rx, rz) in ((start, (hx, hz)), (length, (tx, tz))):
            local.append(np.stack([ring[:, 0] * rx, np.full(_SIDES, y), ring[:, 1] * rz], axis=1))
        local = np.concatenate(local)  # (2S, 3): head ring then tail ring
        world = local @ mats[j, :3, :3].T + mats[j, :3, 3]
        base = sum(len(v) for v in verts)
        verts.append(world)
        owner.append(np.full(len(world), j))
        for s in range(_SIDES):
            a, b = s, (s + 1) % _SIDES
            faces.append((base + a, base + b, base + _SIDES + b, base + _SIDES + a))
        faces.append(tuple(base + s for s in reversed(range(_SIDES))))  # head cap
        faces.append(tuple(base + _SIDES + s for s in range(_SIDES)))  # tail cap
    return np.concatenate(verts), faces, np.concatenate(owner)


def build_body(arm_obj, collection, name: str):
    """The skinned low-poly body of ``arm_obj``: a mesh object parented to it."""
    verts, faces, owner = body_mesh_arrays()
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts.tolist(), [], faces)
    mesh.validate()
    mesh.update()
    body = bpy.data.objects.new(name, mesh)
    collection.objects.link(body)
    body.parent = arm_obj
    for j, bone_name in enumerate(RIG.names):
        group = body.vertex_groups.new(name=bone_name)
        group.add(np.flatnonzero(owner == j).tolist(), 1.0, 'REPLACE')
    modifier = body.modifiers.new("Armature", 'ARMATURE')
    modifier.object = arm_obj
    modifier.use_vertex_groups = True
    return body


def _limit_constraint(pbone, limits: dict):
    con = pbone.constraints.new('LIMIT_ROTATION')
    con.name = "Voice Anim Limits"
    con.owner_space = 'LOCAL'
    for axis, (lo, hi) in limits.items():
        a = axis.lower()
        setattr(con, f"use_limit_{a}", True)
        setattr(con, f"min_{a}", math.radians(lo))
        setattr(con, f"max_{a}", math.radians(hi))
    if hasattr(con, "euler_order"):
        con.euler_order = 'AUTO'  # decompose with the bone's own rotation_mode
    return con


def build_character(context, name="VoiceAnim Character", location=(0.0, 0.0, 0.0),
                    collection=None, with_body: bool = True, with_limits: bool = True):
    """Create the rig armature object (and its body mesh) and return the armature object.

    Links into ``collection`` (default: the active collection). Works without the add-on
    registered; ``Object.voice_anim.rig.is_character`` is set when the property exists.
    """
    collection = collection or context.collection
    arm_data = bpy.data.armatures.new(name)
    arm_data.display_type = 'STICK'
    obj = bpy.data.objects.new(name, arm_data)
    obj.location = location
    obj.show_in_front = True
    collection.objects.link(obj)
    view_layer = context.view_layer
    previous_active = view_layer.objects.active
    previous_mode = context.mode
    if previous_mode != 'OBJECT':
        bpy.ops.object.mode_set(mode='OBJECT')
    view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode='EDIT')
    try:
        edit_bones = arm_data.edit_bones
        for i, joint in enumerate(RIG.joints):
            bone = edit_bones.new(joint.name)
            bone.head = (0.0, 0.0, 0.0)
            bone.tail = (0.0, float(RIG.lengths[i]), 0.0)
            bone.matrix = Matrix(rest_matrices_blender()[i].tolist())
            if joint.parent:
                bone.parent = edit_bones[joint.parent]
                bone.use_connect = False
            bone.use_deform = True
    finally:
        bpy.ops.object.mode_set(mode='OBJECT')
    for joint in RIG.joints:
        pbone = obj.pose.bones[joint.name]
        pbone.rotation_mode = joint.rotation_order
        pbone.lock_rotation = tuple(axis not in joint.dof for axis in "XYZ")
        pbone.lock_location = (not joint.translates,) * 3
        pbone.lock_scale = (True, True, True)
        if with_limits and joint.limits:
            _limit_constraint(pbone, joint.limits)
    settings = getattr(getattr(obj, "voice_anim", None), "rig", None)
    if settings is not None:
        settings.is_character = True
    if with_body:
        body = build_body(obj, collection, f"{obj.name} Body")
        if settings is not None and hasattr(settings, "body"):
            settings.body = body
    view_layer.objects.active = previous_active if previous_active is not None else obj
    return obj


def is_character(obj) -> bool:
    """True for an armature made by :func:`build_character` (or one that matches the rig)."""
    if obj is None or obj.type != 'ARMATURE':
        return False
    settings = getattr(getattr(obj, "voice_anim", None), "rig", None)
    if settings is not None and settings.is_character:
        return True
    return all(name in obj.data.bones for name in RIG.names)


class VOICEANIM_OT_add_character(bpy.types.Operator):
    """Add a Voice Anim character (rig and body) at the 3D cursor."""

    bl_description = ("Add a Voice Anim character at the 3D cursor: the 16-bone rig the retargeter "
                      "and navigation drive, with a simple skinned body")

    bl_idname = "voiceanim.add_character"
    bl_label = "Add Voice Anim Character"
    bl_options = {'REGISTER', 'UNDO'}

    name: StringProperty(name="Name", description="Name of the new character", default="Character")
    body: BoolProperty(name="Body Mesh", description="Add a simple body mesh skinned to the bones",
                       default=True)
    limits: BoolProperty(name="Joint Limits",
                         description="Add Limit Rotation constraints (knees and elbows bend one way)",
                         default=True)

    def execute(self, context):
        if context.mode != 'OBJECT':
            bpy.ops.object.mode_set(mode='OBJECT')
        obj = build_character(context, self.name, tuple(context.scene.cursor.location),
                              with_body=self.body, with_limits=self.limits)
        for other in context.selected_objects:
            other.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj
        return {'FINISHED'}


def _add_menu_entry(self, context):
    self.layout.operator(VOICEANIM_OT_add_character.bl_idname, icon='ARMATURE_DATA')


classes = (VOICEANIM_OT_add_character,)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    bpy.types.VIEW3D_MT_add.append(_add_menu_entry)


def unregister():
    bpy.types.VIEW3D_MT_add.remove(_add_menu_entry)
    _unregister_classes()
