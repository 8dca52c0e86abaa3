"""Add-on preferences (``bl_idname`` = the extension's package): the per-user voice settings.

Engine, language, model folder, input device, confidence threshold, listening mode and the
push-to-talk key, plus the URL and checksum the "Download speech model" operator uses
(overridable, e.g. for a mirror or a test server). Nothing here imports sounddevice or vosk at
registration: the input-device list is read lazily, cached, and refreshed on demand, and it
holds a single explanatory item when PortAudio or an input device is missing.
"""
import textwrap

import bpy
from bpy.props import EnumProperty, FloatProperty, StringProperty
from bpy.types import AddonPreferences, Operator

from .. import __package__ as base_package
from ..voice_anim.errors import VoiceAnimError
from ..voice_anim.voice import download, engine_download
from ..voice_anim.voice.sources import input_devices_error, list_input_devices
from .voice.model_paths import models_dir, whisper_dir

ENGINES = (
    ('AUTO', "Automatic", "Whisper + PocketSphinx for English when the Whisper engine is "
                          "installed (Download Whisper Engine), else PocketSphinx; PocketSphinx "
                          "for Korean, or Vosk with a Korean model folder"),
    ('WHISPER', "Whisper + PocketSphinx", "English: the PocketSphinx grammar search proposes a "
                                          "command, Whisper tiny.en (trained on real speech) "
                                          "confirms or rejects it; needs Download Whisper Engine"),
    ('POCKETSPHINX', "PocketSphinx", "Offline, no download: English, and Korean read in English "
                                     "phones (the model ships with the pocketsphinx package)"),
    ('VOSK', "Vosk", "Offline, English and Korean; needs a vosk model folder (Download Speech "
                     "Model fetches the small English one)"),
)

LANGUAGES = (
    ('EN', "English", "English grammar (grammars/en.json)"),
    ('KO', "Korean", "Korean grammar (grammars/ko.json): PocketSphinx reads it in English phones "
                     "(no download), or Vosk with a Korean model folder"),
)

MODES = (
    ('CONTINUOUS', "Continuous", "Listen all the time; every recognized command is queued"),
    ('PUSH_TO_TALK', "Push to Talk", "Only listen while the talk key is held in the 3D view "
                                     "(or while the Talk button is toggled on)"),
)

# Keys that make sense to hold while speaking and are free in the default keymap.
_PTT_KEYS = ('F5', 'F6', 'F7', 'F8', 'F13', 'F14', 'F15', 'F16', 'RIGHT_ALT', 'RIGHT_CTRL',
             'RIGHT_SHIFT', 'ACCENT_GRAVE', 'PAUSE', 'INSERT', 'HOME', 'END', 'PAGE_UP',
             'PAGE_DOWN', 'NUMPAD_0', 'NUMPAD_PERIOD', 'BUTTON4MOUSE', 'BUTTON5MOUSE')


def _ptt_key_items():
    names = {item.identifier: item.name
             for item in bpy.types.Event.bl_rna.properties['type'].enum_items}
    return [(key, names.get(key, key), f"Hold {names.get(key, key)} to talk")
            for key in _PTT_KEYS if key in names]


class InputDevices:
    """Cached input-device enum items (PortAudio is probed once, and again on Refresh)."""

    def __init__(self):
        self.items = None  # list of enum item tuples, kept alive for Blender
        self.reason = ""   # why the list is empty, or ""

    def refresh(self):
        """Probe PortAudio again; returns the new enum items (one 'NONE' item explaining why
        when there is no device) and sets :attr:`reason`."""
        devices, reason = [], ""
        try:
            devices = list(list_input_devices())
            if not devices:
                reason = input_devices_error()
        except (ImportError, VoiceAnimError, OSError) as err:
            reason = str(err) or type(err).__name__
        except Exception as err:  # shown to the user, so a broken listing never breaks the UI
            reason = f"cannot list audio input devices: {err!r}"
        if not devices and not reason:
            reason = ("PortAudio found no audio input device: connect a microphone, then press "
                      "Refresh (or use the WAV File source, or type commands)")
        self.reason = reason
        if devices:
            self.items = [('DEFAULT', "System Default", "The system's default input device")]
            self.items += [(str(ident), str(label), f"Input device {label}")
                           for ident, label in devices]
        else:
            self.items = [('NONE', "No Input Device", reason)]
        return self.items

    def enum_items(self):
        """The cached enum items, probing PortAudio on first use."""
        return self.items if self.items is not None else self.refresh()


input_devices = InputDevices()


def _input_device_items(_prefs, _context):
    # a plain function: EnumProperty refuses bound methods as item callbacks
    return input_devices.enum_items()


# The add-on's per-user voice settings (Preferences > Add-ons > Voice Anim). A comment, not a
# docstring: Blender would take a docstring as the class's RNA description.
class VOICEANIM_AP_preferences(AddonPreferences):
    bl_idname = base_package

    engine: EnumProperty(name="Engine", description="Speech recognizer", items=ENGINES,
                         default='AUTO')
    language: EnumProperty(name="Language", description="Language of the voice commands",
                           items=LANGUAGES, default='EN')
    model_dir: StringProperty(name="Model Folder", subtype='DIR_PATH',
                              description="Vosk model folder (contains am/ and conf/). Empty: the "
                                          "model downloaded by Download Speech Model, for English")
    input_device: EnumProperty(name="Input Device", description="Microphone to listen to "
                               "(listed by PortAudio through sounddevice)",
                               items=_input_device_items)
    confidence_threshold: FloatProperty(
        name="Confidence Threshold", min=0.0, max=1.0, default=0.5, subtype='FACTOR',
        description="A command is obeyed only when its confidence reaches this; below, it is "
                    "shown in the history, not obeyed. Whisper engine: the probability that the "
                    "command is what was said, from the evidence of both recognizers (1 = Whisper "
                    "wrote exactly that; 0.5 = a false command weighed as four missed ones). "
                    "PocketSphinx / Vosk: how well the engine's second search supports it. "
                    "Higher: fewer false commands, more repeats")
    attention_word: StringProperty(
        name="Attention Word", default="",
        description="Continuous mode only: a command must start with this word (\"Blender, "
                    "walk\"). With the Whisper engine, commands said after it are heard better "
                    "in noise; with PocketSphinx alone, short sentences can still fire one. "
                    "Empty: off")
    mode: EnumProperty(name="Mode", description="When to listen", items=MODES,
                       default='CONTINUOUS')
    push_to_talk_key: EnumProperty(name="Push-to-Talk Key", items=_ptt_key_items(), default='F5',
                                   description="Hold this key over the 3D view to talk "
                                               "(Push to Talk mode)")
    model_url: StringProperty(name="Model URL", description="Where Download Speech Model fetches "
                              "the vosk model zip from")
    whisper_mirror: StringProperty(name="Whisper Mirror", description="Download Whisper Engine "
                                   "fetches the pinned wheels from this URL folder instead of "
                                   "PyPI (same files, same SHA-256 checks). Empty: PyPI")
    model_sha256: StringProperty(name="Model SHA-256", description="Expected SHA-256 of the model "
                                 "zip (hex); the download is rejected when it differs")

    def draw(self, context):
        layout = self.layout
        col = layout.column()
        col.use_property_split = True
        col.prop(self, "engine")
        col.prop(self, "language")
        col.prop(self, "model_dir")
        col.prop(self, "confidence_threshold")
        col.prop(self, "mode")
        if self.mode == 'PUSH_TO_TALK':
            col.prop(self, "push_to_talk_key")
        else:
            col.prop(self, "attention_word")
        row = col.row(align=True)
        row.prop(self, "input_device")
        row.operator("voiceanim.refresh_input_devices", text="", icon='FILE_REFRESH')
        if input_devices.reason:
            box = col.box()
            for line in _wrap(input_devices.reason):
                box.label(text=line, icon='INFO')
        box = layout.box()
        box.label(text="Speech Model Download", icon='IMPORT')
        sub = box.column()
        sub.use_property_split = True
        sub.prop(self, "model_url", text="URL")
        sub.prop(self, "model_sha256", text="SHA-256")
        sub.label(text=f"Default: {download.DEFAULT_MODEL_URL}")
        folder = models_dir()
        installed = [p.name for p in download.installed_models(folder)]
        box.label(text=f"Models folder: {folder}", icon='FILE_FOLDER')
        box.label(text="Installed: " + (", ".join(installed) if installed else "none"))
        box.operator("voiceanim.download_model", icon='IMPORT')
        self._draw_whisper(layout)

    def _draw_whisper(self, layout):
        box = layout.box()
        box.label(text="Whisper Engine (English: better rejection of what is no command)",
                  icon='IMPORT')
        sub = box.column()
        sub.use_property_split = True
        sub.prop(self, "whisper_mirror", text="Mirror")
        installed = engine_download.is_engine(whisper_dir())
        box.label(text=f"Installed in {whisper_dir()}" if installed else
                  "Not installed: PocketSphinx runs alone", icon='CHECKMARK' if installed else 'INFO')
        box.operator("voiceanim.download_whisper", icon='IMPORT')


def _wrap(text, width=90):
    return textwrap.wrap(text, width) or [""]


def get_preferences(context=None):
    """The add-on's preferences (raises KeyError when the add-on is not enabled)."""
    context = context or bpy.context
    return context.preferences.addons[base_package].preferences


class VOICEANIM_OT_refresh_input_devices(Operator):
    """List the audio input devices again (after plugging in a microphone)"""

    bl_idname = "voiceanim.refresh_input_devices"
    bl_label = "Refresh Input Devices"
    bl_options = {'REGISTER'}

    def execute(self, context):
        items = input_devices.refresh()
        if input_devices.reason:
            self.report({'WARNING'}, input_devices.reason)
        else:
            self.report({'INFO'}, f"{len(items) - 1} input device(s) found")
        return {'FINISHED'}


classes = (VOICEANIM_AP_preferences, VOICEANIM_OT_refresh_input_devices)
register, unregister = bpy.utils.register_classes_factory(classes)
