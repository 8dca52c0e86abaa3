"""Voice settings and state: ``Scene.voice_anim.voice``.

Settings the user edits (the audio source, the typed command field) sit beside the state the
main-thread timer of ``operators/voice/listening.py`` writes for the sidebar: listening or not, the input
level, the last recognized text and its confidence, and a short history. Engine, language, model
folder and device are per-user, so they live in the add-on preferences instead
(``operators/preferences.py``).
"""
import json

import bpy
from bpy.props import BoolProperty, CollectionProperty, EnumProperty, FloatProperty, IntProperty, StringProperty
from bpy.types import PropertyGroup

HISTORY_LIMIT = 30  # entries kept in the sidebar history (oldest dropped first)

AUDIO_SOURCES = (
    ('MICROPHONE', "Microphone", "Listen to the input device chosen in the add-on preferences"),
    ('WAV_FILE', "WAV File", "Play a WAV file into the recognizer as if it were the microphone "
                             "(for testing without a microphone)"),
)


class VoiceHistoryItem(PropertyGroup):
    """One recognized utterance or typed command, newest first in the sidebar."""

    text: StringProperty(name="Text", description="What was recognized or typed")
    confidence: FloatProperty(name="Confidence", description="Recognizer confidence (0 to 1); "
                              "1 for typed commands", min=0.0, max=1.0, subtype='FACTOR')
    command: StringProperty(name="Command", description="The command it gave, as JSON; empty when "
                            "the text was no command or was rejected")
    source: StringProperty(name="Source", description="'voice' or 'text'")
    accepted: BoolProperty(name="Accepted", description="The command went into the command queue")
    note: StringProperty(name="Note", description="Why it was rejected, when it was")


# Scene.voice_anim.voice: the audio source and typed command, and the state the timer writes.
# A comment, not a docstring: Blender would take a docstring as the RNA description.
class VoiceSceneSettings(PropertyGroup):
    # -- settings ---------------------------------------------------------------------------
    source: EnumProperty(name="Audio Source", description="Where Start Listening takes audio from",
                         items=AUDIO_SOURCES, default='MICROPHONE')
    wav_path: StringProperty(name="WAV File", subtype='FILE_PATH',
                             description="WAV file played into the recognizer when the audio "
                                         "source is WAV File (any rate; resampled to 16 kHz mono)")
    wav_realtime: BoolProperty(name="Real Time", default=True,
                               description="Feed the WAV file at its real speed, like a "
                                           "microphone; off feeds it as fast as it decodes")
    typed_command: StringProperty(name="Command",
                                  description="Type a command (\"turn left\", \"select character "
                                              "two\") and press Send: same grammar as voice")
    # -- state written by the main-thread timer (shown read-only in the sidebar) ---------------
    listening: BoolProperty(name="Listening", description="A listener is running for this scene",
                            default=False)
    talking: BoolProperty(name="Talking", description="Push-to-talk: the talk key or button is held",
                          default=False)
    input_level: FloatProperty(name="Input Level", description="Loudness of the audio input on "
                               "a dB meter: 0 = -60 dBFS or quieter, 1 = full scale",
                               min=0.0, max=1.0, subtype='FACTOR', default=0.0)
    last_text: StringProperty(name="Last Text", description="Text of the last recognized utterance")
    last_confidence: FloatProperty(name="Last Confidence", min=0.0, max=1.0, subtype='FACTOR',
                                   description="Confidence of the last recognized utterance")
    last_verdict: StringProperty(name="Last Verdict", description="What became of the last "
                                 "utterance: the command it gave, or why it was not obeyed "
                                 "(\"not a command\", \"low confidence\"...)")
    status: StringProperty(name="Status", description="Last problem of the voice input (missing "
                           "model, no microphone...), or empty")
    history: CollectionProperty(type=VoiceHistoryItem, name="History",
                                description="Recent utterances and typed commands, newest first")
    history_index: IntProperty(name="Active History Entry", default=0,
                               description="Selected row of the history list")


def add_history(settings, text: str, confidence: float, command_json: str, source: str,
                accepted: bool, note: str = "") -> None:
    """Prepend an entry to ``settings.history`` and drop the oldest beyond HISTORY_LIMIT."""
    if accepted and not note:
        note = _replaces_note(settings, command_json)
    item = settings.history.add()
    item.text = text
    item.confidence = max(0.0, min(1.0, float(confidence)))
    item.command = command_json
    item.source = source
    item.accepted = accepted
    item.note = note
    settings.history.move(len(settings.history) - 1, 0)
    while len(settings.history) > HISTORY_LIMIT:
        settings.history.remove(len(settings.history) - 1)
    settings.history_index = 0


def _replaces_note(settings, command_json: str) -> str:
    """"replaces go to the target" when the command just queued (the queue's last item, the
    same command) replaced an earlier one (``command_queue.push_command``); else ""."""
    queue = getattr(getattr(settings.id_data, "voice_anim", None), "commands", None)
    if queue is None or not len(queue.items) or not command_json:
        return ""
    last = queue.items[-1]
    try:
        same = json.loads(last.payload) == json.loads(command_json)
    except ValueError:
        return ""
    return f"replaces {last.replaces}" if same and last.replaces else ""


classes = (VoiceHistoryItem, VoiceSceneSettings)
register, unregister = bpy.utils.register_classes_factory(classes)
