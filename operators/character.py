"""The "Add Voice Anim Character" operator: builds the 16-bone armature from ``voice_anim.rig``."""
import bpy
import numpy as np
from bpy.props import StringProperty
from mathutils import Matrix

from ..voice_anim.rig import RIG

# Core world (Y-up, faces +Z) -> Blender world (Z-up, faces -Y).
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def build_character(context, name="VoiceAnim Character", location=(0.0, 0.0, 0.0)):
    """Create the rig armature object, link it to the active collection and return it."""
    arm_data = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, arm_data)
    obj.location = location
    context.collection.objects.link(obj)
    view_layer = context.view_layer
    previous_active = view_layer.objects.active
    view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode='EDIT')
    edit_bones = arm_data.edit_bones
    for i, joint in enumerate(RIG.joints):
        bone = edit_bones.new(joint.name)
        frame = Y_UP_TO_Z_UP @ RIG.rest_frames[i]
        head = Y_UP_TO_Z_UP @ RIG.heads[i]
        m = Matrix.Identity(4)
        for r in range(3):
            for c in range(3):
                m[r][c] = frame[r, c]
            m[r][3] = head[r]
        bone.length = float(RIG.lengths[i])
        bone.matrix = m
        bone.length = float(RIG.lengths[i])
        if joint.parent:
            bone.parent = edit_bones[joint.parent]
            bone.use_connect = False
    bpy.ops.object.mode_set(mode='OBJECT')
    for joint in RIG.joints:
        pbone = obj.pose.bones[joint.name]
        pbone.rotation_mode = joint.rotation_order
        pbone.lock_rotation = tuple(axis not in joint.dof for axis in "XYZ")
        pbone.lock_location = (not joint.translates,) * 3
    obj.voice_anim.rig.is_character = True if hasattr(obj.voice_anim.rig, "is_character") else False
    view_layer.objects.active = previous_active or obj
    return obj


class VOICEANIM_OT_add_character(bpy.types.Operator):
    """Add a Voice Anim character: the 16-bone rig the retargeter and navigation drive"""

    bl_idname = "voiceanim.add_character"
    bl_label = "Add Voice Anim Character"
    bl_options = {'REGISTER', 'UNDO'}

    name: StringProperty(name="Name", description="Name of the new character", default="Character")

    def execute(self, context):
        if context.mode != 'OBJECT':
            bpy.ops.object.mode_set(mode='OBJECT')
        obj = build_character(context, self.name, tuple(context.scene.cursor.location))
        for other in context.selected_objects:
            other.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj
        return {'FINISHED'}


classes = (VOICEANIM_OT_add_character,)
register, unregister = bpy.utils.register_classes_factory(classes)
