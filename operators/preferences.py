"""Add-on preferences (``bl_idname = __package__`` of the extension)."""
import bpy
from bpy.types import AddonPreferences

from .. import __package__ as base_package


class VOICEANIM_AP_preferences(AddonPreferences):
    bl_idname = base_package

    def draw(self, context):
        self.layout.label(text="Voice Anim preferences")


classes = (VOICEANIM_AP_preferences,)
register, unregister = bpy.utils.register_classes_factory(classes)
