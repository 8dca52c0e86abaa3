"""Download Speech Model: fetch the vosk model into the extension's user folder.

The download, checksum and safe unpacking are ``voice_anim.voice.download.install_model`` (bpy-free).
Here it runs either in a worker thread, with a persistent ``bpy.app.timers`` function on the
main thread that mirrors its progress into the window manager's progress indicator and the
sidebar and reports the outcome (so the UI never freezes on a 40 MB download), or synchronously
in background mode (``blender -b``, the bpy module, scripts), where no timer would ever fire.

Models go to the extension's user folder (:func:`.model_paths.models_dir`), which survives
extension updates. The worker only touches files and its own fields; every bpy call is
on the main thread. The worker is cancelled and joined on unregister.
"""
from __future__ import annotations

import textwrap
import threading
from pathlib import Path

import bpy
from bpy.props import BoolProperty
from bpy.types import Operator

from ...voice_anim.errors import VoiceAnimError
from ...voice_anim.voice import download, engine_download
from ..preferences import get_preferences
from .model_paths import models_dir, whisper_dir

POLL_INTERVAL = 0.1  # seconds between progress updates on the main thread


def download_source(prefs) -> tuple[str, str | None]:
    """(URL, SHA-256) from the preferences, falling back to the core's defaults."""
    url = prefs.model_url.strip() or download.DEFAULT_MODEL_URL
    sha256 = prefs.model_sha256.strip()
    if not sha256 and url == download.DEFAULT_MODEL_URL:
        sha256 = download.DEFAULT_MODEL_SHA256
    return url, (sha256 or None)


class DownloadJob:
    """One download on a worker thread. Fields are written by the worker, read by the timer."""

    def __init__(self, url: str, sha256: str | None, folder: Path, install=None,
                 what: str = "Speech model"):
        self.what = what    # what is downloaded, for the messages
        # install(progress=, cancel=) -> Path; default: the vosk model at url
        self.install = install or (lambda **kw: download.install_model(self.folder, self.url,
                                                                       self.sha256, **kw))
        self.url = url
        self.sha256 = sha256
        self.folder = folder
        self.cancel = threading.Event()
        self.progress = None  # latest voice_anim.voice.download.Progress
        self.result: Path | None = None
        self.error: Exception | None = None
        self.thread = threading.Thread(target=self._run, name="voice_anim model download",
                                       daemon=True)

    def _run(self):
        try:
            self.result = self.install(progress=self._on_progress, cancel=self.cancel)
        except Exception as err:  # handed to the main thread, which reports it
            self.error = err

    def _on_progress(self, progress):
        self.progress = progress

    @property
    def done(self) -> bool:
        return not self.thread.is_alive()

    def describe(self) -> str:
        return self.progress.describe() if self.progress is not None else "Connecting"

    @property
    def fraction(self) -> float | None:
        return self.progress.fraction if self.progress is not None else None


class DownloadManager:
    """The one running download (if any) and the message of the last one finished."""

    def __init__(self):
        self.job: DownloadJob | None = None
        self.message = ""      # outcome of the last download, for the panel
        self.failed = False
        self._progress_open = False

    @property
    def running(self) -> bool:
        return self.job is not None

    def start(self, url: str, sha256: str | None, folder: Path, install=None,
              what: str = "Speech model") -> DownloadJob:
        if self.job is not None:
            raise RuntimeError("a speech model download is already running")
        self.job = DownloadJob(url, sha256, folder, install, what)
        self.message, self.failed = "", False
        self.job.thread.start()
        if not bpy.app.timers.is_registered(poll_timer):
            bpy.app.timers.register(poll_timer, first_interval=POLL_INTERVAL, persistent=True)
        return self.job

    def poll(self) -> bool:
        """Main thread: mirror progress; on completion report it. True while still running."""
        job = self.job
        if job is None:
            return False
        wm = bpy.context.window_manager
        if not job.done:
            if wm is not None:
                if not self._progress_open:
                    wm.progress_begin(0, 1000)
                    self._progress_open = True
                fraction = job.fraction
                if fraction is not None:
                    wm.progress_update(int(fraction * 1000))
            tag_ui_redraw()
            return True
        self.job = None
        if self._progress_open and wm is not None:
            wm.progress_end()
        self._progress_open = False
        if job.error is not None:
            self.message, self.failed = str(job.error), True
        else:
            self.message, self.failed = f"{job.what} installed in {job.result}", False
        print(f"Voice Anim: {self.message}")
        _notify(self.message, self.failed)
        tag_ui_redraw()
        return False

    def shutdown(self, wait: float = 2.0) -> None:
        """At interpreter exit: stop the worker without touching bpy."""
        job = self.job
        if job is not None:
            job.cancel.set()
            job.thread.join(wait)

    def cancel(self, wait: float = 5.0) -> bool:
        job = self.job
        if job is None:
            return False
        job.cancel.set()
        job.thread.join(wait)
        self.poll()
        return True


downloads = DownloadManager()


def poll_timer():
    """Persistent ``bpy.app.timers`` callback: runs while a download is under way."""
    return POLL_INTERVAL if downloads.poll() else None


def _notify(message: str, failed: bool) -> None:
    wm = bpy.context.window_manager
    if bpy.app.background or wm is None or not wm.windows:
        return  # no UI to pop up in (popup_menu crashes the bpy module)

    def draw(menu, _context):
        for line in _wrap(message):
            menu.layout.label(text=line)

    wm.popup_menu(draw, title="Download failed" if failed else "Download finished",
                  icon='ERROR' if failed else 'CHECKMARK')


def _wrap(text: str, width: int = 80) -> list[str]:
    return textwrap.wrap(text, width) or [""]


def tag_ui_redraw():
    """Redraw the 3D views' sidebars (not the viewports themselves) and the preferences: where
    the voice and download state is shown."""
    wm = bpy.context.window_manager
    if wm is None:
        return
    for window in wm.windows:
        for area in window.screen.areas:
            if area.type == 'PREFERENCES':
                area.tag_redraw()
            elif area.type == 'VIEW_3D':
                for region in area.regions:
                    if region.type == 'UI':
                        region.tag_redraw()


class VOICEANIM_OT_download_model(Operator):
    """Download the small English vosk speech model (about 40 MB), verify its checksum and unpack it into the extension's user folder"""  # noqa: E501 - the tooltip, one line

    bl_idname = "voiceanim.download_model"
    bl_label = "Download Speech Model"
    bl_options = {'REGISTER'}

    force: BoolProperty(name="Download Again", options={'SKIP_SAVE'},
                        description="Download even when the model is already installed (the "
                                    "installed one is kept until the new one is verified)")
    synchronous: BoolProperty(name="Wait", options={'SKIP_SAVE'},
                              description="Download in the foreground and wait (always so in "
                                          "background mode)")

    def execute(self, context):
        if downloads.running:
            self.report({'WARNING'}, "A speech model download is already running: "
                                     + downloads.job.describe())
            return {'CANCELLED'}
        prefs = get_preferences(context)
        url, sha256 = download_source(prefs)
        try:
            folder = models_dir()
            name = download.model_name_from_url(url)
        except (VoiceAnimError, OSError) as err:
            self.report({'ERROR'}, str(err))
            return {'CANCELLED'}
        download.remove_stale_temporaries(folder)
        target = folder / name
        if download.is_vosk_model(target) and not self.force:
            self.report({'INFO'}, f"Speech model already installed: {target}")
            return {'FINISHED'}
        if self.synchronous or bpy.app.background:
            return self._run_here(context, url, sha256, folder)
        downloads.start(url, sha256, folder)
        self.report({'INFO'}, f"Downloading the speech model from {url}")
        return {'FINISHED'}

    def _run_here(self, context, url, sha256, folder):
        wm = context.window_manager
        wm.progress_begin(0, 1000)
        last = [None]

        def progress(p):
            if p.fraction is not None:
                wm.progress_update(int(p.fraction * 1000))
            if p.stage != last[0]:
                last[0] = p.stage
                print(f"Voice Anim: {p.describe()}")

        try:
            path = download.install_model(folder, url, sha256, progress=progress)
        except VoiceAnimError as err:
            downloads.message, downloads.failed = str(err), True
            self.report({'ERROR'}, str(err))
            return {'CANCELLED'}
        finally:
            wm.progress_end()
        downloads.message, downloads.failed = f"Speech model installed in {path}", False
        self.report({'INFO'}, downloads.message)
        return {'FINISHED'}


class VOICEANIM_OT_cancel_model_download(Operator):
    """Cancel the running speech model download (nothing is installed)"""

    bl_idname = "voiceanim.cancel_model_download"
    bl_label = "Cancel Download"
    bl_options = {'REGISTER'}

    @classmethod
    def poll(cls, context):
        return downloads.running

    def execute(self, context):
        downloads.cancel()
        self.report({'INFO'}, "Speech model download cancelled")
        return {'FINISHED'}


class VOICEANIM_OT_download_whisper(Operator):
    """Download the Whisper engine (ctranslate2 for this platform and Python, and the tiny.en model: 72 to 113 MB), verify the checksums and unpack it into the extension's user folder"""  # noqa: E501 - the tooltip, one line

    bl_idname = "voiceanim.download_whisper"
    bl_label = "Download Whisper Engine"
    bl_options = {'REGISTER'}

    force: BoolProperty(name="Download Again", options={'SKIP_SAVE'},
                        description="Download even when the engine is already installed")
    synchronous: BoolProperty(name="Wait", options={'SKIP_SAVE'},
                              description="Download in the foreground and wait (always so in "
                                          "background mode)")

    def execute(self, context):
        if downloads.running:
            self.report({'WARNING'}, "A download is already running: " + downloads.job.describe())
            return {'CANCELLED'}
        prefs = get_preferences(context)
        try:
            folder = whisper_dir()
            wheels = whisper_wheels(prefs)
        except (VoiceAnimError, OSError) as err:
            self.report({'ERROR'}, str(err))
            return {'CANCELLED'}
        download.remove_stale_temporaries(folder)
        if engine_download.is_engine(folder) and not self.force:
            self.report({'INFO'}, f"Whisper engine already installed: {folder}")
            return {'FINISHED'}

        def install(progress=None, cancel=None):
            return engine_download.install_engine(folder, wheels, progress=progress, cancel=cancel)

        if self.synchronous or bpy.app.background:
            try:
                path = install()
            except VoiceAnimError as err:
                downloads.message, downloads.failed = str(err), True
                self.report({'ERROR'}, str(err))
                return {'CANCELLED'}
            downloads.message, downloads.failed = f"Whisper engine installed in {path}", False
            self.report({'INFO'}, downloads.message)
            return {'FINISHED'}
        downloads.start(wheels[0][1], None, folder, install, "Whisper engine")
        self.report({'INFO'}, "Downloading the Whisper engine")
        return {'FINISHED'}


def whisper_wheels(prefs) -> list:
    """The wheels Download Whisper Engine fetches: the pinned ones for this Blender, or, with
    the preferences' Whisper mirror set (e.g. a test server), the same files from there."""
    wheels = engine_download.engine_wheels()
    mirror = prefs.whisper_mirror.strip().rstrip("/")
    if mirror:
        wheels = [(name, f"{mirror}/{name}", sha, size) for name, _url, sha, size in wheels]
    return wheels


classes = (VOICEANIM_OT_download_model, VOICEANIM_OT_cancel_model_download, VOICEANIM_OT_download_whisper)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    """Register the download and cancel operators."""
    _register_classes()


def unregister():
    """Cancel and join a running download, remove its timer, unregister the operators."""
    downloads.cancel()
    if bpy.app.timers.is_registered(poll_timer):
        bpy.app.timers.unregister(poll_timer)
    _unregister_classes()
