"""Settings sub-group for voice control (placeholder until the feature lands)."""
import bpy
from bpy.types import PropertyGroup


class VoiceSceneSettings(PropertyGroup):
    pass


classes = (VoiceSceneSettings,)
register, unregister = bpy.utils.register_classes_factory(classes)
