"""Sidebar sub-panel of this feature (placeholder until the feature lands)."""
import bpy

classes = ()
register, unregister = bpy.utils.register_classes_factory(classes)
