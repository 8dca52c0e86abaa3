"""Sidebar UI: the "Voice Anim" tab of the 3D viewport's N panel.

The parent panel registers first; feature sub-panels hang under it via ``bl_parent_id``.
"""
from . import main, retarget, navigation, voice

_modules = (main, retarget, navigation, voice)


def register():
    done = []
    try:
        for module in _modules:
            module.register()
            done.append(module)
    except Exception:
        for module in reversed(done):
            module.unregister()
        raise


def unregister():
    for module in reversed(_modules):
        module.unregister()
