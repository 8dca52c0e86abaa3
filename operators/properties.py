"""The settings groups: ``Scene.voice_anim``, ``Object.voice_anim`` and ``Action.voice_anim``.

One PropertyGroup per data-block type (Scene and Object made of one sub-group per feature; the
Action one holds a clip's keyword), so every setting of the add-on is found, and removed on
unregister, in one place.
"""
import bpy
from bpy.props import PointerProperty
from bpy.types import PropertyGroup

from .command_queue import VoiceAnimCommandQueue
from .motion.props import ClipActionSettings, RetargetSceneSettings, RigObjectSettings
from .navigation.props import NavObjectSettings, NavSceneSettings
from .voice.props import VoiceSceneSettings


class VoiceAnimSceneSettings(PropertyGroup):
    retarget: PointerProperty(type=RetargetSceneSettings, name="Retarget")
    nav: PointerProperty(type=NavSceneSettings, name="Navigation")
    voice: PointerProperty(type=VoiceSceneSettings, name="Voice")
    commands: PointerProperty(type=VoiceAnimCommandQueue, name="Command Queue")


class VoiceAnimObjectSettings(PropertyGroup):
    rig: PointerProperty(type=RigObjectSettings, name="Character")
    nav: PointerProperty(type=NavObjectSettings, name="Navigation")


classes = (VoiceAnimSceneSettings, VoiceAnimObjectSettings)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    bpy.types.Scene.voice_anim = PointerProperty(type=VoiceAnimSceneSettings, name="Voice Anim")
    bpy.types.Object.voice_anim = PointerProperty(type=VoiceAnimObjectSettings, name="Voice Anim")
    bpy.types.Action.voice_anim = PointerProperty(type=ClipActionSettings, name="Voice Anim Clip")


def unregister():
    del bpy.types.Action.voice_anim
    del bpy.types.Object.voice_anim
    del bpy.types.Scene.voice_anim
    _unregister_classes()
