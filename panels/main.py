"""The parent "Voice Anim" panel in the 3D viewport sidebar, and the mixin of its sub-panels.

The sub-panels follow the workflow, top to bottom: Characters, Motion Library, Scene, Voice,
Simulate (``bl_order``).
"""
import bpy

from ..operators.navigation import scene_io
from ..operators.voice import listening as voice_listening
from .text import Fit


class VoiceAnimPanel:
    """Mixin: where every Voice Anim panel lives."""

    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "Voice Anim"


class VOICEANIM_PT_main(VoiceAnimPanel, bpy.types.Panel):
    bl_label = "Voice Anim"

    def draw(self, context):
        scene = context.scene
        chars = len(scene_io.characters(scene))
        listening = voice_listening.controller.listening and scene.voice_anim.voice.listening
        half = Fit(context, "Voice Anim").part(0.5)
        row = self.layout.row()
        half.label(row, f"{chars} character{'s' if chars != 1 else ''}", icon='ARMATURE_DATA',
                   wrap=False)
        half.label(row, "Listening" if listening else "Not listening",
                   icon='REC' if listening else 'PAUSE', wrap=False)


classes = (VOICEANIM_PT_main,)
register, unregister = bpy.utils.register_classes_factory(classes)
