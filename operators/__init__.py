"""Operators, properties and preferences: the parts that touch ``bpy`` data.

Sub-modules register in the explicit order below and unregister in reverse (as Rigify does).
Each sub-module exposes ``register()`` and ``unregister()``. Errors are never swallowed: a
failing register raises, after undoing what was registered so far. Every operator gets the same
error boundary (:mod:`.boundary`) before it is registered.
"""
from . import boundary, command_queue, preferences, properties
from .export import performance as export_performance
from .motion import character, retarget
from .motion import props as props_retarget
from .navigation import props as props_nav
from .navigation import scene_setup, simulate
from .ordering import register_in_order, unregister_in_reverse
from .voice import listening as voice
from .voice import model_download
from .voice import props as props_voice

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
    export_performance,
)


# The modules that define operators (model_download registers with the voice module).
_operator_modules = (preferences, character, retarget, simulate, scene_setup, voice, model_download,
                     export_performance)


def register():
    for module in _operator_modules:
        boundary.guard(module.classes)
    register_in_order(_modules)


def unregister():
    unregister_in_reverse(_modules)
