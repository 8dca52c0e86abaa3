"""Operators, properties and preferences: the parts that touch ``bpy`` data.

Sub-modules register in the explicit order below and unregister in reverse (as Rigify does).
Each sub-module exposes ``register()`` and ``unregister()``. Errors are never swallowed: a
failing register raises, after undoing what was registered so far.
"""
from .ordering import register_in_order, unregister_in_reverse
from . import preferences, command_queue, properties
from .motion import props as props_retarget
from .navigation import props as props_nav
from .voice import props as props_voice
from .motion import character, retarget
from .navigation import simulate, scene_setup
from .voice import listening as voice

_modules = (
    preferences,
    command_queue,
    props_retarget,
    props_nav,
    props_voice,
    properties,  # after the sub-groups it points to
    character,
    retarget,
    simulate,
    scene_setup,
    voice,
)


def register():
    register_in_order(_modules)


def unregister():
    unregister_in_reverse(_modules)
