"""The parent "Voice Anim" panel in the 3D viewport sidebar."""
import bpy


class VoiceAnimPanel:
    """Mixin: where every Voice Anim panel lives."""

    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "Voice Anim"


class VOICEANIM_PT_main(VoiceAnimPanel, bpy.types.Panel):
    bl_label = "Voice Anim"

    def draw(self, context):
        layout = self.layout
        layout.operator("voiceanim.add_character", icon='ARMATURE_DATA')


classes = (VOICEANIM_PT_main,)
register, unregister = bpy.utils.register_classes_factory(classes)
