"""The listening controller with the recognizer in its own process (the real bpy module).

* the child is a separate process running the installed extension's core;
* a child killed while listening shows in the sidebar status, is restarted, and hears again;
* no child process is left after Stop Listening, unregister, a file load, or Python's exit.
"""
from __future__ import annotations

import importlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from devtools import audio
from devtools.paths import ROOT

pytestmark = pytest.mark.skipif(not audio.have_espeak(), reason="espeak-ng is not installed")


def listening_module(addon: str):
    return importlib.import_module(f"{addon}.operators.voice.listening")


def alive(pid: int) -> bool:
    """Whether ``pid`` exists and is no zombie (a /proc read, no psutil)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def gone(pid: int) -> bool:
    return not Path(f"/proc/{pid}").exists()


def walk_wav(tmp_path: Path, repeat: int = 12) -> Path:
    utt = audio.synth("walk", "en-us", 165, pad=(0.3, 1.2))
    x, rate = audio.read_wav(utt.path)
    lead = np.random.default_rng(2).normal(0, 20, rate)
    out = tmp_path / "walk_many.wav"
    audio.write_wav(out, np.concatenate([lead] + [x] * repeat))
    return out


def start(bpy, addon, wav: Path, realtime: bool = True):
    settings = bpy.context.scene.voice_anim.voice
    settings.source = 'WAV_FILE'
    settings.wav_path = str(wav)
    settings.wav_realtime = realtime
    bpy.context.preferences.addons[addon].preferences.engine = 'POCKETSPHINX'
    assert bpy.ops.voiceanim.start_listening() == {'FINISHED'}
    voice = listening_module(addon)
    return voice, voice.controller.session.listener


def drain_until(voice, predicate, timeout: float = 30.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        voice.drain_timer()
        if predicate():
            return True
        time.sleep(0.02)
    return False


def test_the_recognizer_runs_in_a_child_process(blender, addon, tmp_path):
    bpy = blender
    voice, listener = start(bpy, addon, walk_wav(tmp_path, repeat=1), realtime=False)
    pid = listener.pid
    try:
        assert pid is not None and pid != os.getpid() and alive(pid)
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        assert cmdline[1:4] == [b"-m", b"voice_anim", b"listen"]
        # the installed extension's core, not the source tree
        cwd = os.readlink(f"/proc/{pid}/cwd")
        assert Path(cwd) != ROOT and (Path(cwd) / "blender_manifest.toml").is_file()
        assert drain_until(voice, lambda: not voice.controller.listening, 60)
        items = bpy.context.scene.voice_anim.commands.items
        assert [i.source for i in items] and all(i.source == "voice" for i in items)
    finally:
        bpy.ops.voiceanim.stop_listening()
    assert gone(pid)


def test_killed_child_shows_in_the_sidebar_and_is_restarted(blender, addon, tmp_path, capfd):
    bpy = blender
    scene = bpy.context.scene
    settings = scene.voice_anim.voice
    voice, listener = start(bpy, addon, walk_wav(tmp_path))
    first = listener.pid
    try:
        assert drain_until(voice, lambda: listener.level > 0.01, 15), "speech under way"
        os.kill(first, signal.SIGKILL)
        assert drain_until(voice, lambda: settings.status.startswith("recognizer stopped"), 5)
        assert settings.status == "recognizer stopped: killed by SIGKILL; restarting in 0.5 s"
        assert voice.controller.listening and settings.listening
        with pytest.raises(ChildProcessError):
            os.waitpid(first, os.WNOHANG)  # reaped by the supervisor: no zombie
        assert gone(first)
        scene.voice_anim.commands.items.clear()
        assert drain_until(voice, lambda: settings.status == "" and listener.pid not in
                           (None, first), 30), settings.status
        assert drain_until(voice, lambda: len(scene.voice_anim.commands.items) > 0, 30)
        assert listener.restarts == 1
    finally:
        bpy.ops.voiceanim.stop_listening()
    assert all(gone(p) for p in listener.pids)
    assert "Traceback" not in capfd.readouterr().err


def test_no_child_left_after_unregister_or_a_file_load(blender, addon, tmp_path):
    import addon_utils

    bpy = blender
    blend = tmp_path / "empty.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend), copy=True)
    quiet = tmp_path / "quiet.wav"
    audio.write_wav(quiet, np.random.default_rng(0).normal(0, 30, 30 * 16000))
    _voice, listener = start(bpy, addon, quiet)
    pid = listener.pid
    try:
        addon_utils.disable(addon, default_set=True)
        assert gone(pid), "the child survived unregister"
    finally:
        addon_utils.enable(addon, default_set=True)
    _voice, listener = start(bpy, addon, quiet)
    pid = listener.pid
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    assert gone(pid), "the child survived a file load"


_EXIT_SCRIPT = r"""
import sys
import bpy, addon_utils
addon_utils.enable({addon!r}, default_set=True)
settings = bpy.context.scene.voice_anim.voice
settings.source = 'WAV_FILE'
settings.wav_path = {wav!r}
settings.wav_realtime = True
assert bpy.ops.voiceanim.start_listening() == {{'FINISHED'}}
listening = sys.modules[{addon!r} + ".operators.voice.listening"]
print("CHILD", listening.controller.session.listener.pid, flush=True)
sys.exit(0)  # quit while listening
"""


def test_exit_while_listening_leaves_no_child(addon, tmp_path):
    wav = tmp_path / "quiet.wav"
    audio.write_wav(wav, np.random.default_rng(0).normal(0, 30, 60 * 16000))
    code = _EXIT_SCRIPT.format(addon=addon, wav=str(wav))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=dict(os.environ), cwd=str(ROOT), timeout=90)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    pid = int(next(line for line in proc.stdout.splitlines() if line.startswith("CHILD")).split()[1])
    assert gone(pid), "the recognizer child outlived Blender"
