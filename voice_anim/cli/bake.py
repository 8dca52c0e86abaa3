"""``python -m voice_anim bake``: bake a navigation scene headless (needs the bpy module).

    python -m voice_anim bake scene.blend [--out baked.blend] [--frames 1:240]
        [--command "40:add an obstacle" --command '80:{"action": "run"}' ...] [--force]

Opens the .blend file, queues the given commands on the scene's command queue (each at its
frame; text goes through the English command grammar, a ``{...}`` argument is taken as the
command dict itself), runs ``bpy.ops.voiceanim.bake_simulation`` over the frame range and saves
the result to ``--out`` (default ``<input stem>.baked.blend`` next to the input). It never
writes over an existing file, the input included, unless ``--force`` is given.

The add-on is used as installed in Blender (``bl_ext.*.voice_anim``) when it is enabled in the
profile; otherwise this source tree is registered for the run. Only this module imports bpy,
and only inside :func:`main`, so ``python -m voice_anim --help`` works without it.
"""
from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path

from ..errors import DependencyMissing, VoiceAnimError
from ..voice.grammar import load_grammar
from . import run_verb
from .addon import SOURCE_MODULE, source_addon


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m voice_anim bake",
                                description="Bake the Voice Anim navigation of a .blend file "
                                            "headless and save the result.")
    p.add_argument("blend", help="input .blend file (read only unless --force and --out = it)")
    p.add_argument("--out", help="output .blend (default: <input stem>.baked.blend)")
    p.add_argument("--frames", help="frame range A:B (default: the scene's range)")
    p.add_argument("--command", action="append", default=[], metavar="FRAME:TEXT",
                   help='queue a command at a frame: "40:add an obstacle" or '
                        '\'80:{"action": "run"}\' (repeatable)')
    p.add_argument("--scene", help="scene name (default: the file's active scene)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.add_argument("--debug", action="store_true", help="show tracebacks of unexpected errors")
    return p


def parse_frames(text: str) -> tuple[int, int]:
    try:
        a, b = text.split(":")
        start, end = int(a), int(b)
    except ValueError:
        raise VoiceAnimError(f"--frames {text!r}: expected A:B, e.g. --frames 1:240") from None
    if end < start or start < 0:
        raise VoiceAnimError(f"--frames {text!r}: need 0 <= A <= B")
    return start, end


def parse_command(text: str, names=()) -> tuple[int, dict]:
    """``"FRAME:TEXT"`` -> (frame, command dict), TEXT being a phrase or a JSON object."""
    frame_text, sep, body = text.partition(":")
    if not sep or not frame_text.strip().lstrip("-").isdigit():
        raise VoiceAnimError(f"--command {text!r}: expected FRAME:TEXT, e.g. "
                             f"--command \"40:add an obstacle\"")
    frame, body = int(frame_text), body.strip()
    if body.startswith("{"):
        try:
            command = json.loads(body)
        except ValueError as err:
            raise VoiceAnimError(f"--command {text!r}: bad JSON: {err}") from None
        if not isinstance(command, dict) or "action" not in command:
            raise VoiceAnimError(f"--command {text!r}: a command dict needs an \"action\" key")
        return frame, command
    command = load_grammar("en").parse(body, names=names, loose=True)
    if command is None:
        raise VoiceAnimError(f"--command {text!r}: {body!r} is not a command; try e.g. "
                             f"\"walk\", \"go to the target\", \"add an obstacle\", "
                             f"\"select character two\", or a JSON dict")
    return frame, command


def _import_bpy():
    try:
        import bpy
    except ImportError as err:
        raise DependencyMissing(
            "bake needs Blender's Python module 'bpy' (pip install bpy==4.5.* into a "
            "Python 3.11 environment, or run ./run build); it could not be imported: "
            f"{err}") from None
    return bpy


def _enable_addon(bpy) -> tuple[str, object | None]:
    """Module name of the enabled add-on (the installed one, else this source tree) and, when
    this call registered the source tree, its module (to unregister: a process that exits with
    it still registered can hang in Blender's shutdown)."""
    for name in bpy.context.preferences.addons.keys():
        if name.startswith("bl_ext.") and name.endswith(".voice_anim"):
            return name, None
    if SOURCE_MODULE in sys.modules:
        return SOURCE_MODULE, None
    module = sys.modules[source_addon()]
    module.register()
    return SOURCE_MODULE, module


def main(argv: list[str] | None = None) -> int:
    """The bake verb: 0 when the baked file was saved; 1 for an error (one line, a traceback
    only with ``--debug``); 130 when Ctrl-C or SIGTERM stopped it (nothing saved)."""
    return run_verb("bake", _run, _parser().parse_args(argv), "interrupted; nothing was saved")


def _run(args) -> int:
    source = Path(args.blend).resolve()
    if not source.is_file():
        raise VoiceAnimError(f"{args.blend}: no such .blend file")
    out = Path(args.out).resolve() if args.out else source.with_name(source.stem + ".baked.blend")
    if out.exists() and not args.force:
        what = "the input file" if out == source else "an existing file"
        raise VoiceAnimError(f"{out} is {what}; pass --force to overwrite it, or pick another "
                             f"--out")
    frames = parse_frames(args.frames) if args.frames else None

    bpy = _import_bpy()
    module, registered = _enable_addon(bpy)
    try:
        return _bake(bpy, module, args, source, out, frames)
    finally:
        if registered is not None:
            registered.unregister()
            sys.modules.pop(SOURCE_MODULE, None)


def _bake(bpy, module: str, args, source: Path, out: Path, frames) -> int:
    bpy.ops.wm.open_mainfile(filepath=str(source), load_ui=False)
    scene = bpy.data.scenes.get(args.scene) if args.scene else bpy.context.scene
    if scene is None:
        raise VoiceAnimError(f"{source}: no scene called {args.scene!r} (scenes: "
                             f"{', '.join(s.name for s in bpy.data.scenes)})")
    if bpy.context.window is not None and bpy.context.window.scene is not scene:
        bpy.context.window.scene = scene
    queue = importlib.import_module(module + ".operators.command_queue")
    names = [o.name for o in scene.objects]
    for text in args.command:
        frame, command = parse_command(text, names)
        queue.push_command(scene, command, source="cli", frame=frame)
        print(f"queued at frame {frame}: {json.dumps(command)}")
    start, end = frames or (scene.frame_start, scene.frame_end)
    try:
        with bpy.context.temp_override(scene=scene):
            result = bpy.ops.voiceanim.bake_simulation(use_scene_range=False, frame_start=start,
                                                       frame_end=end)
    except RuntimeError as err:   # the operator's own report, e.g. "no characters"
        raise VoiceAnimError(f"{source}: {str(err).removeprefix('Error: ').strip()}") from None
    if result != {'FINISHED'}:
        raise VoiceAnimError(f"bake of {source} did not finish ({result}); see the messages above")
    print(scene.voice_anim.nav.last_report)
    bpy.ops.wm.save_as_mainfile(filepath=str(out), copy=True)
    print(f"saved {out}")
    return 0
