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

import bpy
from bpy.types import Panel, UIList

from ..operators.preferences import get_preferences
from ..operators.voice.listening import ENGINE_LABELS, controller, dependency_check
from ..operators.voice.model_download import downloads
from ..voice_anim.commands import describe
from .main import VoiceAnimPanel
from .text import Fit


class VOICEANIM_UL_voice_history(UIList):
    """Recognized utterances and typed commands, newest first."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        # text (what was said or typed), confidence; accepted or not is the icon at the end.
        # What it did ("play dance; replaces go to the target") is below the list.
        fit = Fit(context, "Voice").list_row(side_buttons=1)
        split = layout.split(factor=1.0 - fit.unit / fit.width, align=True)
        cells = [(item.text, 'REC' if item.source == 'voice' else 'CONSOLE', False)]
        if item.source == 'voice':
            cells.append((f"{item.confidence:.2f}", 'NONE', True))
        fit.part_minus(1).columns(split, cells)
        split.label(text="", icon='CHECKMARK' if item.accepted else 'X')


def history_detail(item) -> str:
    """What a history entry did: its command, and what it replaced; or why it was rejected."""
    if not item.accepted:
        return f"\u201c{item.text}\u201d: {item.note or 'rejected'}"
    try:
        did = describe(json.loads(item.command)) if item.command else "queued"
    except ValueError:
        did = "queued"
    return f"\u201c{item.text}\u201d: {did}" + (f"; {item.note}" if item.note else "")


def heard_line(settings) -> str:
    """What was heard and what became of it: "heard \u201cturn on the light\u201d: not a
    command (0.12)", or "heard \u201cwalk\u201d: walk (1.00)"."""
    line = f"heard \u201c{settings.last_text}\u201d"
    if settings.last_verdict:
        line += f": {settings.last_verdict}"
    return f"{line} ({settings.last_confidence:.2f})"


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
        problems = dependency_check.get(prefs)
        engine = getattr(getattr(controller.session, "listener", None), "engine", "") if listening else ""
        fit = Fit(context, "Voice")
        # on a line of its own: "Whisper + PocketSphinx" or "PocketSphinx (no download)" and the
        # language do not fit beside the listening state in a narrow sidebar
        fit.box().label(box, f"{ENGINE_LABELS.get(engine, '') or dependency_check.engine_label} "
                             f"\u00b7 {prefs.language.lower()}")
        box.progress(factor=settings.input_level, type='BAR',
                     text=f"Input level {settings.input_level:.0%}")
        if settings.last_text:
            fit.box().label(box, heard_line(settings), icon='OUTLINER_DATA_SPEAKER')
        if settings.status:
            fit.box().label(box, settings.status, icon='ERROR')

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
            fit.label(col, f"Push to talk: hold {prefs.push_to_talk_key} or toggle Talk",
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
        if 0 <= settings.history_index < len(settings.history):
            fit.label(layout, history_detail(settings.history[settings.history_index]),
                      icon='INFO')

        # -- model and dependencies ----------------------------------------------------------
        if downloads.running:
            col = layout.column(align=True)
            fraction = downloads.job.fraction
            col.progress(factor=fraction or 0.0, type='BAR', text=downloads.job.describe())
            col.operator("voiceanim.cancel_model_download", icon='CANCEL')
        else:
            layout.operator("voiceanim.download_model", icon='IMPORT')
            if downloads.message:
                fit.label(layout, downloads.message,
                          icon='ERROR' if downloads.failed else 'CHECKMARK')
        if problems:
            box = layout.box()
            header = box.row()
            fit.box().part_minus(1).label(header, "Voice input problems", icon='ERROR',
                                          wrap=False)
            header.operator("voiceanim.check_voice_dependencies", text="", icon='FILE_REFRESH')
            for problem in problems:
                fit.box().label(box, problem)


classes = (VOICEANIM_UL_voice_history, VOICEANIM_PT_voice)
register, unregister = bpy.utils.register_classes_factory(classes)
