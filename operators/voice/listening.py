"""Voice and typed commands on the Blender side: Start/Stop Listening, Send, Talk.

Processes, threads and Blender meet in one place. The recognizer runs in a child process
(``python -m voice_anim listen``: the audio device, the native speech libraries and the
decoder stay out of Blender's process); ``voice_anim.voice.child.ChildListener`` starts it,
restarts it with a backoff when it dies, and its reader thread only puts ``Recognition``
objects on a ``queue.Queue``. :func:`drain_timer`, a ``bpy.app.timers`` function on the main
thread, empties that queue, pushes commands into the scene's command queue
(``command_queue.push_command``), updates the sidebar state (``Scene.voice_anim.voice``), sends
new object and clip names to the child, and tags the UI for redraw. No bpy call is ever made
from another thread (the Blender API is not thread-safe).

All of it hangs on one object, :data:`controller`, which holds at most one listening session. It
is stopped on unregister, before a file loads (``load_pre``) and at interpreter exit
(``atexit``), so no child process or thread outlives the add-on or the file it was started for.

``bpy.app.timers`` only fire inside Blender's event loop; in background mode (the bpy module,
``blender -b``) callers run :func:`drain_timer` (or ``controller.drain()``) themselves.
"""
from __future__ import annotations

import atexit
import importlib.util
import json
import math
import os
import queue
import re
import sys
import threading
import time
from pathlib import Path

import bpy
from bpy.app.handlers import persistent
from bpy.props import EnumProperty, StringProperty
from bpy.types import Operator

from ...voice_anim.errors import DependencyMissing, SpeechError, VoiceAnimError
from ...voice_anim.motion import library
from ...voice_anim.voice import speech
from ...voice_anim.voice.child import ChildListener, child_args
from ...voice_anim.voice.engine_download import engine_site
from ...voice_anim.voice.grammar import load_grammar, spoken_form
from ...voice_anim.voice.whisper_engine import add_engine_dir
from ..command_queue import push_command
from ..navigation.clips import clip_keyword
from ..preferences import get_preferences, input_devices
from . import model_download
from .model_download import tag_ui_redraw as _tag_redraw
from .model_paths import default_model_path, whisper_dir
from .props import add_history

DRAIN_INTERVAL = 0.02  # seconds between timer runs while listening (a drain costs ~0.2 ms)
LEVEL_REDRAW_STEP = 0.01  # show (and redraw) input level changes at least this big
STOP_TIMEOUT = 3.0     # seconds to wait for the recognizer child and its threads to end
READY_TIMEOUT = 120.0  # seconds a waited-for start gives the child to load its model
VOCAB_INTERVAL = 1.0   # seconds between checks for new object / clip names while listening

EXAMPLE_COMMANDS = ("walk", "run", "stop", "turn left", "turn around", "go to the target",
                    "follow character one", "select character two", "select all",
                    "add an obstacle", "remove obstacle", "faster", "slower", "undo", "jump",
                    "dance")


def describe(command: dict) -> str:
    """A short human text for a command dict ("turn left", "select character 2")."""
    action = command.get("action", "?")
    rest = [str(v) for k, v in sorted(command.items()) if k != "action"]
    return " ".join([action.replace("_", " ")] + rest)


def level_meter(rms: float, floor_db: float = -60.0) -> float:
    """RMS (0..1 of full scale) -> meter position 0..1 on a dB scale (-60 dBFS .. 0 dBFS).

    A linear RMS bar barely moves for speech (about -25 dBFS = 0.06); a dB bar reads like a
    mixer's meter.
    """
    if rms <= 0.0:
        return 0.0
    return max(0.0, min(1.0, (20.0 * math.log10(rms) - floor_db) / -floor_db))


MAX_RUNTIME_WORDS = 3  # longer object/action names would only add confusable phrases


def runtime_vocabulary(scene) -> tuple[list[str], list[str]]:
    """Scene object names and motion clip names that join the grammar at run time.

    Clips: the built-in motion library's keywords and the keywords of the file's clips
    (``Action.voice_anim.keyword``, editable in the Motion Library panel). Names longer than
    ``MAX_RUNTIME_WORDS`` spoken words are left out.
    """
    def short(name):
        spoken = spoken_form(name)
        return bool(spoken) and len(spoken.split()) <= MAX_RUNTIME_WORDS

    names = sorted({obj.name for obj in scene.objects if short(obj.name)})
    clips = set(library.keywords())
    clips.update(k for k in (clip_keyword(a) for a in bpy.data.actions) if k and short(k))
    return names, sorted(clips)


def engine_settings(prefs) -> dict:
    """Preferences -> ``make_recognizer`` keyword arguments (``model_dir`` resolved)."""
    engine = None if prefs.engine == 'AUTO' else prefs.engine.lower()
    lang = prefs.language.lower()
    model_dir = bpy.path.abspath(prefs.model_dir) if prefs.model_dir else None
    if engine == 'vosk' and not model_dir:
        model_dir = default_model_path(lang) or speech.default_vosk_model(lang)
        if model_dir is None:
            how = ("press Download Speech Model in the Voice panel, or set "
                   if lang == "en" else "download a vosk model for this language and set ")
            raise DependencyMissing(f"No vosk model for language '{lang}': {how}the Model Folder "
                                    "in Preferences > Add-ons > Voice Anim")
    attention = prefs.attention_word.strip() if prefs.mode == 'CONTINUOUS' else ""
    return {"engine": engine, "lang": lang, "model_dir": model_dir,
            "threshold": float(prefs.confidence_threshold), "attention": attention}


#: the Python modules each engine imports in the recognizer child
ENGINE_MODULES = {"pocketsphinx": ("pocketsphinx",), "vosk": ("vosk",),
                  "whisper": ("pocketsphinx", "ctranslate2")}
#: how the panel names the engines
ENGINE_LABELS = {"pocketsphinx": "PocketSphinx", "vosk": "Vosk", "whisper": "Whisper + PocketSphinx"}


def running_engine(options: dict) -> str:
    """The engine ``make_recognizer`` runs for these options (Automatic resolved)."""
    add_engine_dir(engine_site(whisper_dir()))
    return options["engine"] or speech.default_engine(options["lang"], options["model_dir"])


class ListenSession:
    """One recognizer child process, the scene it feeds, and what the timer needs to know.

    The recognizer, the audio device and the decoder run in a child process
    (``python -m voice_anim listen``, driven by ``voice_anim.voice.child.ChildListener``), so
    native speech libraries never load into Blender. Starting it only spawns the process; the
    session is *loading* until the child says it is ready (a vosk model takes seconds to load),
    and the timer picks it up then, so Start Listening never freezes the UI. In background mode
    :meth:`VoiceController.start` waits for it instead. A child that dies is restarted with a
    backoff by the ChildListener; its status shows in the sidebar.
    """

    def __init__(self, scene_name: str, mode: str):
        self.scene_name = scene_name
        self.mode = mode  # 'continuous' or 'push_to_talk'
        self.listener: ChildListener | None = None
        self.vocabulary: tuple[list[str], list[str]] = ([], [])  # names, clips the child has
        self.vocabulary_due = 0.0  # time.monotonic() of the next runtime-vocabulary check
        self.talking = False  # push-to-talk state, applied once a loading listener is ready
        self.ready_shown = False  # the sidebar was told the listener is running
        self.commands_pushed = 0
        self.problem = ""  # listener error or warning last shown in the sidebar
        self.shown_level = 0.0  # input level at the last redraw
        self.history_changed = False  # a rejected utterance was added to the history

    @property
    def start_error(self) -> Exception | None:
        """The setting that keeps the child from ever listening (engine, model, WAV file...)."""
        return self.listener.fatal if self.listener is not None else None

    @property
    def loading(self) -> bool:
        """The child is starting (or restarting before its first ready)."""
        listener = self.listener
        return listener is not None and not listener.ready.is_set() and listener.fatal is None \
            and listener.listening

    def build(self, spec: dict) -> None:
        """Start the recognizer child for ``spec`` (no bpy here; returns at once)."""
        args = child_args(spec["options"], spec["names"], spec["clips"], wav=spec["wav"],
                          realtime=spec["realtime"], device=spec["device"], mode=self.mode)
        self.vocabulary = (list(spec["names"]), list(spec["clips"]))
        self.listener = ChildListener(args, mode=self.mode)
        self.listener.start()

    def shut(self) -> None:
        """Stop the child (stdin closed, then SIGTERM, then SIGKILL) and wait for its threads."""
        if self.listener is not None:
            self.listener.stop()
            self.listener.join(STOP_TIMEOUT)


class VoiceController:
    """Owns the listening session, its timer and the handlers that stop it."""

    def __init__(self):
        self.session: ListenSession | None = None
        self._lock = threading.Lock()  # start/stop may come from atexit on another thread

    # -- lifecycle ---------------------------------------------------------------------------
    @property
    def listening(self) -> bool:
        return self.session is not None

    def start(self, scene, prefs, source_settings, wait: bool | None = None) -> ListenSession:
        """Start listening with the current settings.

        Settings are read and checked here, on the main thread (missing model, WAV file or
        input device, or engine: ``DependencyMissing`` / ``SpeechError`` with a message for the
        user). The recognizer child is then started, and waited for when ``wait`` (default: in
        background mode; its errors are raised), else its errors show in the sidebar status.
        """
        self.stop()
        options = engine_settings(prefs)
        engine = running_engine(options)
        for module in ENGINE_MODULES[engine]:
            if not _importable(module):
                raise DependencyMissing(f"{DependencyCheck.why_missing(module)}, so the {engine} engine "
                                        "cannot listen: pick another engine in the preferences "
                                        "(or Download Whisper Engine), or type commands")
        names, clips = runtime_vocabulary(scene)
        spec = {"options": options, "names": names, "clips": clips, "wav": None,
                "realtime": False, "device": None}
        if source_settings.source == 'WAV_FILE':
            path = bpy.path.abspath(source_settings.wav_path)
            if not path:
                raise SpeechError("Audio source is WAV File but no file is set: choose one in "
                                  "the Voice panel (WAV File)")
            if not os.path.isfile(path):
                raise SpeechError(f"WAV file not found: {path}; choose an existing file in the "
                                  "Voice panel (WAV File), or switch the source to Microphone")
            spec["wav"], spec["realtime"] = path, source_settings.wav_realtime
        else:
            device = prefs.input_device if prefs.input_device not in ('', 'DEFAULT') else None
            if device == 'NONE':
                raise DependencyMissing(input_devices.reason or "no audio input device")
            spec["device"] = int(device) if device is not None and device.isdigit() else device
        mode = 'push_to_talk' if prefs.mode == 'PUSH_TO_TALK' else 'continuous'
        session = ListenSession(scene.name, mode)
        session.build(spec)
        if bpy.app.background if wait is None else wait:
            try:
                session.listener.wait_ready(READY_TIMEOUT)
            except VoiceAnimError:
                session.shut()
                raise
        with self._lock:
            self.session = session
        if not bpy.app.timers.is_registered(drain_timer):
            bpy.app.timers.register(drain_timer, first_interval=DRAIN_INTERVAL)
        settings = scene.voice_anim.voice
        settings.listening = True
        settings.talking = False
        settings.status = "Loading the speech recognizer..." if session.loading else ""
        return session

    def stop(self, scene=None, timers: bool = True) -> bool:
        """Stop listening (threads joined, timer removed). Safe to call when not listening.

        ``scene``: also clear its sidebar state (not done from handlers, where data is going).
        ``timers=False`` at interpreter exit, when bpy may already be gone.
        """
        with self._lock:
            session, self.session = self.session, None
        if timers and bpy.app.timers.is_registered(drain_timer):
            bpy.app.timers.unregister(drain_timer)
        if session is None:
            return False
        session.shut()
        if scene is not None:
            settings = scene.voice_anim.voice
            settings.listening = False
            settings.talking = False
            settings.input_level = 0.0
        return True

    def set_talking(self, talking: bool) -> None:
        """Push-to-talk: whether the listener takes in speech (kept for a loading session)."""
        session = self.session
        if session is not None:
            session.talking = bool(talking)  # applied when a loading listener is ready
            if session.listener is not None:
                session.listener.set_talking(bool(talking))

    # -- main-thread timer -------------------------------------------------------------------
    def drain(self) -> int:
        """Move recognized utterances into the scene; return how many commands were queued.

        Main thread only. Stops the session when its scene is gone or the listener ended.
        """
        session = self.session
        if session is None:
            return 0
        scene = bpy.data.scenes.get(session.scene_name)
        if scene is None:
            self.stop()
            return 0
        settings = scene.voice_anim.voice
        if session.start_error is not None:  # the starter thread failed
            settings.status = str(session.start_error)
            print(f"Voice Anim: cannot listen: {session.start_error}")
            self.stop(scene)
            _tag_redraw()
            return 0
        listener = session.listener
        if session.loading:  # show a failing start ("recognizer stopped: ...; restarting")
            if listener.error != session.problem:
                session.problem = settings.status = listener.error
                _tag_redraw()
            return 0
        if not session.ready_shown:  # first run since the starter thread finished
            session.ready_shown = True
            settings.status = ""
            if session.talking:
                listener.set_talking(True)
            _tag_redraw()
        self._update_vocabulary(scene, session)
        # read before draining: a listener that has ended has queued all it will ever queue
        ended = not getattr(listener, "listening", True)
        pushed = 0
        while True:
            try:
                result = listener.results.get_nowait()
            except queue.Empty:
                break
            pushed += self._take(scene, settings, session, result)
        changed = pushed > 0 or ended
        level = level_meter(float(getattr(listener, "level", 0.0) or 0.0))
        if abs(level - session.shown_level) >= LEVEL_REDRAW_STEP:
            # written only on a visible change: every RNA write tags the scene for an update
            session.shown_level = level
            settings.input_level = level
            changed = True
        problem = getattr(listener, "error", "") or getattr(listener, "warning", "")
        if problem != session.problem:  # e.g. a microphone delivering pure silence (macOS)
            session.problem = problem
            settings.status = problem
            changed = True
        if ended:
            # the source ended (end of WAV file) or failed: the thread is done, so are we
            self.stop(scene)
        if changed or session.history_changed:
            session.history_changed = False
            _tag_redraw()  # only the sidebar regions, and only when something shows a change
        return pushed

    @staticmethod
    def _update_vocabulary(scene, session) -> None:
        """Every VOCAB_INTERVAL s: send renamed / new objects and clips to the child."""
        now = time.monotonic()
        if now < session.vocabulary_due:
            return
        session.vocabulary_due = now + VOCAB_INTERVAL
        vocabulary = runtime_vocabulary(scene)
        if vocabulary != session.vocabulary:
            session.vocabulary = vocabulary
            session.listener.set_names(*vocabulary)

    def _take(self, scene, settings, session, result) -> int:
        text = (result.text or "").strip()
        if not result.final:
            if text:
                settings.last_text = text + " ..."
            return 0
        if not text and result.command is None:
            return 0  # silence or garbage the recognizer rejected with no text
        settings.last_text = text
        settings.last_confidence = max(0.0, min(1.0, float(result.confidence)))
        session.history_changed = True
        command = result.command
        if command is None:  # out of grammar, or rejected (low confidence, too short...)
            note = getattr(result, "reason", "") or "not a command"
            settings.last_verdict = note
            add_history(settings, text, result.confidence, "", 'voice', False, note)
            return 0
        settings.last_verdict = describe(command)
        push_command(scene, command, source='voice')
        session.commands_pushed += 1
        add_history(settings, text, result.confidence, json.dumps(command), 'voice', True)
        return 1


controller = VoiceController()


def drain_timer():
    """``bpy.app.timers`` callback: drain the listener; keep running while listening."""
    controller.drain()
    return DRAIN_INTERVAL if controller.listening else None


@persistent
def _stop_before_load(*_args):
    controller.stop()


def _stop_at_exit():
    controller.stop(timers=False)
    model_download.downloads.shutdown()


def _report_error(op, context, err) -> set:
    message = str(err)
    context.scene.voice_anim.voice.status = message
    op.report({'ERROR'}, message)
    return {'CANCELLED'}


class VOICEANIM_OT_start_listening(Operator):
    """Listen for voice commands (microphone or WAV file) and queue them for the scene"""

    bl_idname = "voiceanim.start_listening"
    bl_label = "Start Listening"
    bl_options = {'REGISTER'}

    _key = None  # push-to-talk key while the modal key listener runs
    _session = None  # the session this key listener serves

    def execute(self, context):
        prefs = get_preferences(context)
        settings = context.scene.voice_anim.voice
        try:
            session = controller.start(context.scene, prefs, settings)
        except (VoiceAnimError, OSError) as err:
            controller.stop(context.scene)
            return _report_error(self, context, err)
        missing = list(getattr(session.listener, "missing_words", None) or [])
        if missing:
            self.report({'WARNING'}, "Not in the model's vocabulary (ignored): " + ", ".join(missing))
        source = "WAV file" if settings.source == 'WAV_FILE' else "microphone"
        state = "Starting to listen" if session.loading else "Listening"
        self.report({'INFO'}, f"{state} ({prefs.engine.lower()}, {prefs.language.lower()}, "
                              f"{source}, {session.mode.replace('_', ' ')})")
        return {'FINISHED'}

    def invoke(self, context, event):
        result = self.execute(context)
        prefs = get_preferences(context)
        if result == {'FINISHED'} and prefs.mode == 'PUSH_TO_TALK' and context.window is not None:
            # a modal key listener: holding the push-to-talk key sets the listener talking
            self._key = prefs.push_to_talk_key
            self._session = controller.session
            context.window_manager.modal_handler_add(self)
            return {'RUNNING_MODAL'}
        return result

    def modal(self, context, event):
        if controller.session is None or controller.session is not self._session:
            return {'FINISHED'}  # stopped, or restarted (the new start runs its own listener)
        if event.type == self._key and event.value in {'PRESS', 'RELEASE'}:
            talking = event.value == 'PRESS'
            controller.set_talking(talking)
            context.scene.voice_anim.voice.talking = talking
            _tag_redraw()
            return {'RUNNING_MODAL'}
        return {'PASS_THROUGH'}


class VOICEANIM_OT_stop_listening(Operator):
    """Stop listening for voice commands"""

    bl_idname = "voiceanim.stop_listening"
    bl_label = "Stop Listening"
    bl_options = {'REGISTER'}

    def execute(self, context):
        session = controller.session
        stopped = controller.stop(context.scene)
        context.scene.voice_anim.voice.listening = False
        if stopped:
            self.report({'INFO'}, f"Stopped listening ({session.commands_pushed} voice command(s) "
                                  "queued)")
        else:
            self.report({'INFO'}, "Not listening")
        return {'FINISHED'}


TALK_ACTIONS = (
    ('TOGGLE', "Toggle", "Start talking if not talking, else stop"),
    ('PRESS', "Press", "Start talking"),
    ('RELEASE', "Release", "Stop talking"),
)


class VOICEANIM_OT_talk(Operator):
    """Push to talk: toggle whether the listener takes in speech (Push to Talk mode)"""

    bl_idname = "voiceanim.talk"
    bl_label = "Talk"
    bl_options = {'REGISTER'}

    action: EnumProperty(name="Action", description="What to do with the talk state",
                         items=TALK_ACTIONS, default='TOGGLE')

    @classmethod
    def poll(cls, context):
        return controller.listening

    def execute(self, context):
        settings = context.scene.voice_anim.voice
        talking = {'TOGGLE': not settings.talking, 'PRESS': True, 'RELEASE': False}[self.action]
        controller.set_talking(talking)
        settings.talking = talking
        _tag_redraw()
        return {'FINISHED'}


class VOICEANIM_OT_send_text_command(Operator):
    """Parse the typed text with the voice grammar and queue the command (no microphone needed)"""

    bl_idname = "voiceanim.send_text_command"
    bl_label = "Send"
    bl_options = {'REGISTER', 'UNDO'}

    text: StringProperty(name="Text", description="Command text; empty: the Voice panel's "
                         "command field", options={'SKIP_SAVE'})

    def execute(self, context):
        scene = context.scene
        settings = scene.voice_anim.voice
        text = (self.text or settings.typed_command).strip()
        if not text:
            self.report({'WARNING'}, "Type a command first, e.g. " + _examples())
            return {'CANCELLED'}
        try:
            grammar = load_grammar(get_preferences(context).language.lower())
        except VoiceAnimError as err:
            return _report_error(self, context, err)
        names, clips = runtime_vocabulary(scene)
        command = grammar.parse(text, names=names, clips=clips, loose=True)
        if command is None:
            add_history(settings, text, 1.0, "", 'text', False, "not a command")
            self.report({'WARNING'}, f"Not a command: \"{text}\". Try: {_examples()}")
            return {'CANCELLED'}
        push_command(scene, command, source='text')
        add_history(settings, text, 1.0, json.dumps(command), 'text', True)
        settings.last_text = text
        settings.last_confidence = 1.0
        settings.last_verdict = ""
        if not self.text:
            settings.typed_command = ""
        self.report({'INFO'}, f"Queued: {describe(command)}")
        return {'FINISHED'}


def _examples() -> str:
    return ", ".join(f"\"{e}\"" for e in EXAMPLE_COMMANDS)


class VOICEANIM_OT_clear_voice_history(Operator):
    """Clear the list of recognized and typed commands"""

    bl_idname = "voiceanim.clear_voice_history"
    bl_label = "Clear History"
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        context.scene.voice_anim.voice.history.clear()
        return {'FINISHED'}


class DependencyCheck:
    """Which optional pieces are missing, probed once (cheaply) and on Re-check."""

    def __init__(self):
        self.problems: list[str] | None = None
        self._key = None  # the preferences the problems were found for
        self.engine_label = ""   # the engine Start Listening would run
        self.whisper = False     # the Whisper engine is installed

    def check(self, prefs) -> list[str]:
        """The problems for these preferences (engine not installed, no vosk model, no input
        device), probed now and cached."""
        problems = []
        lang = prefs.language
        add_engine_dir(engine_site(whisper_dir()))
        self.whisper = speech.whisper_available()
        engine = prefs.engine if prefs.engine != 'AUTO' else \
            speech.default_engine(lang.lower(), prefs.model_dir or None).upper()   # what Automatic resolves to
        self.engine_label = self._engine_label(prefs.engine, engine, lang.lower())
        if engine == 'WHISPER' and not self.whisper:
            problems.append("The Whisper engine is not installed: press Download Whisper Engine "
                            "in the add-on preferences, or pick PocketSphinx")
        if engine in ('POCKETSPHINX', 'WHISPER') and not _importable("pocketsphinx"):
            problems.append(f"{self.why_missing('pocketsphinx')}: pick the Vosk engine, or type "
                            "commands")
        if engine == 'VOSK':
            if not _importable("vosk"):
                problems.append(f"{self.why_missing('vosk')}: pick the PocketSphinx engine, or "
                                "type commands")
            if not prefs.model_dir and not _default_vosk_model(lang.lower()):
                problems.append("No vosk model: press Download Speech Model (English) or set the "
                                "Model Folder in the add-on preferences")
        if input_devices.items is None:
            input_devices.refresh()
        if input_devices.reason:
            problems.append(input_devices.reason)
        self.problems = problems
        return problems

    @staticmethod
    def _engine_label(chosen: str, engine: str, lang: str) -> str:
        """How the panel names the engine Start Listening runs (``engine``: ``chosen`` with
        Automatic resolved)."""
        if chosen != 'AUTO':
            return ENGINE_LABELS.get(chosen.lower(), chosen.title())
        if engine == 'POCKETSPHINX' and lang == "en":
            return "PocketSphinx (no download)"
        return ENGINE_LABELS.get(engine.lower(), engine.lower())

    @staticmethod
    def why_missing(module: str) -> str:
        """"<module> is not installed", or, when the extension ships that module's wheels but
        none for this Python (pocketsphinx publishes no cp314 wheel), that reason."""
        manifest = Path(__file__).resolve().parents[2] / "blender_manifest.toml"
        try:
            listed = re.findall(rf"/{module}-[^\"/]+\.whl", manifest.read_text(encoding="utf-8"))
        except OSError:
            listed = []
        tag = "cp%d%d" % sys.version_info[:2]
        if listed and not any(re.search(rf"-({tag}|py3|py2\.py3)-", w) for w in listed):
            return (f"{module} is not available: it publishes no wheel for Python "
                    f"{sys.version_info[0]}.{sys.version_info[1]}, the Python of this Blender")
        return f"{module} is not installed"

    def get(self, prefs) -> list[str]:
        """The cached problems, checked again only when engine, language or model folder
        changed (the panel calls this on every redraw)."""
        key = (prefs.engine, prefs.language, prefs.model_dir)
        if self.problems is None or key != self._key:
            self.check(prefs)
            self._key = key
        return self.problems


dependency_check = DependencyCheck()


def _default_vosk_model(lang: str) -> str | None:
    return default_model_path(lang) or speech.default_vosk_model(lang)


def _importable(name: str) -> bool:
    """Whether ``name`` could be imported, without importing it (vosk is slow to import)."""
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):  # ValueError: sys.modules[name] is None
        return False


class VOICEANIM_OT_check_voice_dependencies(Operator):
    """Check again for the speech engine, the model and an input device"""

    bl_idname = "voiceanim.check_voice_dependencies"
    bl_label = "Re-check"
    bl_options = {'REGISTER'}

    def execute(self, context):
        input_devices.refresh()
        problems = dependency_check.check(get_preferences(context))
        for problem in problems:
            self.report({'WARNING'}, problem)
        if not problems:
            self.report({'INFO'}, "Voice input ready")
        return {'FINISHED'}


classes = (
    VOICEANIM_OT_start_listening,
    VOICEANIM_OT_stop_listening,
    VOICEANIM_OT_talk,
    VOICEANIM_OT_send_text_command,
    VOICEANIM_OT_clear_voice_history,
    VOICEANIM_OT_check_voice_dependencies,
)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    """Register the voice operators and the download operators, and the handlers that stop
    listening before a file loads and at exit."""
    model_download.register()  # the download operators belong to this feature
    _register_classes()
    bpy.app.handlers.load_pre.append(_stop_before_load)
    atexit.register(_stop_at_exit)


def unregister():
    """Stop listening and any download, then unregister what :func:`register` registered."""
    controller.stop()
    atexit.unregister(_stop_at_exit)
    if _stop_before_load in bpy.app.handlers.load_pre:
        bpy.app.handlers.load_pre.remove(_stop_before_load)
    _unregister_classes()
    model_download.unregister()
