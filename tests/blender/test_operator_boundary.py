"""Every operator has one error boundary: an error is one line, the operator cancels, the
scene is not left half-changed, and only a bug prints a traceback (to the console)."""
from __future__ import annotations

import importlib
import os
import subprocess
import sys

import pytest

from devtools.paths import ROOT


def _scene_setup(addon):
    return importlib.import_module(f"{addon}.operators.navigation.scene_setup")


def test_every_operator_is_guarded(blender, addon):
    classes = [getattr(blender.types, n) for n in dir(blender.types) if n.startswith("VOICEANIM_OT_")]
    assert len(classes) >= 20
    for cls in classes:
        for name in ("execute", "invoke", "modal"):
            fn = getattr(cls, name, None)
            if fn is not None:
                assert getattr(fn, "_voice_anim_guarded", False), f"{cls.__name__}.{name}"


def test_a_bug_is_one_line_and_cancels(blender, addon, monkeypatch, capfd):
    module = _scene_setup(addon)

    def broken(*args, **kwargs):
        raise ZeroDivisionError("simulated bug")

    monkeypatch.setattr(module.scene_io, "targets_collection", broken)
    before = len(blender.data.objects)
    with pytest.raises(RuntimeError) as info:
        blender.ops.voiceanim.add_target(name="Target")
    message = str(info.value)
    assert "Add Target failed (ZeroDivisionError: simulated bug)" in message
    assert "bug in Voice Anim" in message and "\n" not in message.strip()
    assert "Traceback" in capfd.readouterr().err          # the details went to the console
    assert len(blender.data.objects) <= before + 1        # the empty made before the failure
    # is the only trace, and undo takes it back (bpy.ops.ed.undo needs a window: not here)


def test_our_errors_are_reported_as_they_are(blender, addon, monkeypatch, capfd):
    module = _scene_setup(addon)
    errors = importlib.import_module(f"{addon}.voice_anim.errors")

    def refuse(*args, **kwargs):
        raise errors.PlannerError("the targets collection is linked from a library: make it local")

    monkeypatch.setattr(module.scene_io, "targets_collection", refuse)
    with pytest.raises(RuntimeError, match="Add Target: the targets collection is linked"):
        blender.ops.voiceanim.add_target(name="Target")
    assert "Traceback" not in capfd.readouterr().err


def test_bake_cli_reports_a_broken_blend_in_one_line(tmp_path):
    """The bake verb's boundary: a file that is not a .blend is one line and exit 1, with no
    traceback and no output file; --debug adds the traceback."""
    broken = tmp_path / "broken.blend"
    broken.write_bytes(b"BLENDER-v402" + bytes(range(256)) * 8)
    env = dict(os.environ, PYTHONPATH=str(ROOT), BLENDER_USER_RESOURCES=str(tmp_path / "profile"))
    cmd = [sys.executable, "-m", "voice_anim", "bake", str(broken), "--out", str(tmp_path / "o.blend")]
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=240)
    assert done.returncode == 1, done.stderr
    assert "voice_anim bake: error:" in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "o.blend").exists()
    debug = subprocess.run(cmd + ["--debug"], cwd=ROOT, env=env, capture_output=True, text=True,
                           timeout=240)
    assert debug.returncode == 1 and "Traceback" in debug.stderr
