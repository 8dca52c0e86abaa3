"""Settings sub-groups for this feature (placeholder until the feature lands)."""
import bpy
from bpy.types import PropertyGroup


class RigObjectSettings(PropertyGroup):
    pass


class RetargetSceneSettings(PropertyGroup):
    pass


classes = (RigObjectSettings, RetargetSceneSettings)
register, unregister = bpy.utils.register_classes_factory(classes)
