"""Voice Anim: direct several retargeted characters through a changing scene, by voice or text.

This file only registers and unregisters. The Blender side lives in ``operators`` and
``panels``; the bpy-free core is the ``voice_anim`` sub-package.
"""
from . import operators, panels


def register():
    operators.register()
    panels.register()


def unregister():
    panels.unregister()
    operators.unregister()
