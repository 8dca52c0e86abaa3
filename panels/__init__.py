"""Sidebar UI: the "Voice Anim" tab of the 3D viewport's N panel.

The parent panel registers first; feature sub-panels hang under it via ``bl_parent_id``.
"""
from ..operators.ordering import register_in_order, unregister_in_reverse
from . import characters, export, main, simulate, voice
from . import motion_library as retarget
from . import scene as navigation

# The workflow, top to bottom: Characters, Motion Library, Scene, Voice, Simulate, Export.
_modules = (main, characters, retarget, navigation, voice, simulate, export)


def register():
    register_in_order(_modules)


def unregister():
    unregister_in_reverse(_modules)
