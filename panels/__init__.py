"""Sidebar UI: the "Voice Anim" tab of the 3D viewport's N panel.

The parent panel registers first; feature sub-panels hang under it via ``bl_parent_id``.
"""
from ..operators.ordering import register_in_order, unregister_in_reverse
from . import main, retarget, navigation, voice

_modules = (main, retarget, navigation, voice)


def register():
    register_in_order(_modules)


def unregister():
    unregister_in_reverse(_modules)
