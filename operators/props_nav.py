"""Settings sub-groups for this feature (placeholder until the feature lands)."""
import bpy
from bpy.types import PropertyGroup


class NavObjectSettings(PropertyGroup):
    pass


class NavSceneSettings(PropertyGroup):
    pass


classes = (NavObjectSettings, NavSceneSettings)
register, unregister = bpy.utils.register_classes_factory(classes)
