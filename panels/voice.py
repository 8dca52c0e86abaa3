"""The "Voice" sub-panel: listening state, input level, last text, history, typed commands.

It only reads state: the main-thread timer in ``operators/voice/listening.py`` writes
``Scene.voice_anim.voice``, and the dependency check is cached
(``operators.voice.listening.dependency_check``): drawing never imports vosk, and imports
sounddevice at most once, to list the input devices.
The Talk button toggles (Blender buttons cannot report being held); holding the push-to-talk
key works through the modal key listener that Start Listening runs in Push to Talk mode.
"""
from __future__ import annotations

import json
import textwrap

import bpy
from bpy.types import Panel, UIList

from ..operators.preferences import get_preferences
from ..operators.voice.listening import controller, dependency_check
from ..operators.voice.model_download import downloads
from .main import VoiceAnimPanel


class VOICEANIM_UL_voice_history(UIList):
    """Recognized utterances and typed commands, newest first."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        icon = 'CHECKMARK' if item.accepted else 'X'
        row = layout.row(align=True)
        source = 'REC' if item.source == 'voice' else 'CONSOLE'
        row.label(text=item.text, icon=source)
        if item.source == 'voice':
            row.label(text=f"{item.confidence:.2f}")
        if item.accepted and item.command:
            try:
                command = json.loads(item.command)
                row.label(text=" ".join(str(v) for v in command.values()), icon=icon)
            except ValueError:
                row.label(text="", icon=icon)
        else:
            row.label(text=item.note or "", icon=icon)


# The Voice sub-panel (see the module docstring). A comment, not a docstring: Blender would
# show a docstring as the panel's tooltip.
class VOICEANIM_PT_voice(VoiceAnimPanel, Panel):
    bl_label = "Voice"
    bl_parent_id = "VOICEANIM_PT_main"
    bl_order = 4

    def draw(self, context):
        layout = self.layout
        prefs = get_preferences(context)
        settings = context.scene.voice_anim.voice
        listening = controller.listening and settings.listening

        # -- state ---------------------------------------------------------------------------
        box = layout.box()
        row = box.row()
        if listening:
            row.label(text="Listening", icon='REC')
        else:
            row.label(text="Not listening", icon='PAUSE')
        row.label(text=f"{prefs.engine.title()} · {prefs.language.lower()}")
        box.progress(factor=settings.input_level, type='BAR',
                     text=f"Input level {settings.input_level:.0%}")
        if settings.last_text:
            box.label(text=f"\u201c{settings.last_text}\u201d  ({settings.last_confidence:.2f})",
                      icon='OUTLINER_DATA_SPEAKER')
        if settings.status:
            for line in _wrap(settings.status):
                box.label(text=line, icon='ERROR')

        # -- start / stop --------------------------------------------------------------------
        row = layout.row(align=True)
        if listening:
            row.operator("voiceanim.stop_listening", icon='CANCEL')
            if prefs.mode == 'PUSH_TO_TALK':
                row.operator("voiceanim.talk", text="Talk", icon='REC', depress=settings.talking)
        else:
            row.operator("voiceanim.start_listening", icon='PLAY')
        col = layout.column(align=True)
        col.prop(settings, "source", text="Source")
        if settings.source == 'WAV_FILE':
            col.prop(settings, "wav_path", text="")
            col.prop(settings, "wav_realtime")
        if prefs.mode == 'PUSH_TO_TALK':
            col.label(text=f"Push to talk: hold {prefs.push_to_talk_key} or toggle Talk",
                      icon='INFO')

        # -- typed commands ------------------------------------------------------------------
        row = layout.row(align=True)
        row.prop(settings, "typed_command", text="", icon='CONSOLE')
        row.operator("voiceanim.send_text_command", text="Send")

        # -- history -------------------------------------------------------------------------
        row = layout.row()
        row.template_list("VOICEANIM_UL_voice_history", "", settings, "history", settings,
                          "history_index", rows=4)
        row.operator("voiceanim.clear_voice_history", text="", icon='TRASH')

        # -- model and dependencies ----------------------------------------------------------
        if downloads.running:
            col = layout.column(align=True)
            fraction = downloads.job.fraction
            col.progress(factor=fraction or 0.0, type='BAR', text=downloads.job.describe())
            col.operator("voiceanim.cancel_model_download", icon='CANCEL')
        else:
            layout.operator("voiceanim.download_model", icon='IMPORT')
            if downloads.message:
                for line in _wrap(downloads.message):
                    layout.label(text=line, icon='ERROR' if downloads.failed else 'CHECKMARK')
        problems = dependency_check.get(prefs)
        if problems:
            box = layout.box()
            header = box.row()
            header.label(text="Voice input problems", icon='ERROR')
            header.operator("voiceanim.check_voice_dependencies", text="", icon='FILE_REFRESH')
            for problem in problems:
                for line in _wrap(problem, 48):
                    box.label(text=line)


def _wrap(text: str, width: int = 48) -> list[str]:
    return textwrap.wrap(text, width) or [""]


classes = (VOICEANIM_UL_voice_history, VOICEANIM_PT_voice)
register, unregister = bpy.utils.register_classes_factory(classes)
