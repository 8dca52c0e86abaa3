"""``python -m voice_anim bake``: bake a navigation scene headless (needs the bpy module).

    python -m voice_anim bake scene.blend [--out baked.blend] [--frames 1:240]
        [--command "40:add an obstacle" --command '80:{"action": "run"}' ...] [--force]
        [--performance [--simplify 0.001] [--replace-nla]]
        [--export DIR --format fbx|glb|bvh [--overwrite] [--root-bone]] [--no-simulate]

Opens the .blend file, queues the given commands on the scene's command queue (each at its
frame; text goes through the English command grammar, a ``{...}`` argument is taken as the
command dict itself), runs ``bpy.ops.voiceanim.bake_simulation`` over the frame range and saves
the result to ``--out`` (default ``<input stem>.baked.blend`` next to the input). It never
writes over an existing file, the input included, unless ``--force`` is given.

``--performance`` then flattens each character's run into one action
(``bpy.ops.voiceanim.bake_performance``: root motion plus the clips, keyed every frame, or
only the keys that matter within ``--simplify TOL``; ``--replace-nla`` removes the clip tracks
instead of muting them). ``--export DIR --format F`` implies ``--performance`` and writes one
file per character into DIR (the add-on's ``export_performance``); an existing file is refused
unless ``--overwrite``. ``--no-simulate`` keeps the run already in the file (bake and export
what it has). Exports are written before the .blend is saved: a refused export saves nothing.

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
    p.add_argument("--no-simulate", action="store_true",
                   help="keep the run already in the file (no new simulation): bake and export it")
    perf = p.add_argument_group("performance and export")
    perf.add_argument("--performance", action="store_true",
                      help="also bake each character's performance into one action (root "
                           "motion + clips); implied by --export")
    perf.add_argument("--simplify", type=float, metavar="TOL",
                      help="key only what matters: every channel within TOL of the every-frame "
                           "bake (metres / radians; e.g. 0.001); default: key every frame")
    perf.add_argument("--replace-nla", action="store_true",
                      help="remove the clip tracks and the run's root action after baking "
                           "(default: keep them muted)")
    perf.add_argument("--export", metavar="DIR",
                      help="write each character's performance into DIR (made when missing)")
    perf.add_argument("--format", choices=("fbx", "glb", "bvh"), type=str.lower,
                      help="export format (with --export): fbx (Unity, Unreal), glb (Godot, "
                           "three.js), bvh")
    perf.add_argument("--overwrite", action="store_true",
                      help="replace export files that exist already (else refused)")
    perf.add_argument("--root-bone", action="store_true",
                      help="fbx/glb: root motion on an added root bone (else on the hips)")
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


def check_performance_args(args) -> None:
    """The performance and export flags make sense together (before anything is opened)."""
    if args.export and not args.format:
        raise VoiceAnimError(f"--export {args.export}: give the file format too: --format fbx, "
                             f"glb or bvh")
    if args.format and not args.export:
        raise VoiceAnimError(f"--format {args.format}: give the folder to export into: "
                             f"--export DIR")
    for flag, value in (("--overwrite", args.overwrite), ("--root-bone", args.root_bone)):
        if value and not args.export:
            raise VoiceAnimError(f"{flag} only applies with --export DIR --format F")
    if args.simplify is not None and not args.simplify > 0:
        raise VoiceAnimError(f"--simplify {args.simplify}: the tolerance must be above 0, e.g. "
                             f"--simplify 0.001")
    if args.export:
        folder = Path(args.export)
        if folder.exists() and not folder.is_dir():
            raise VoiceAnimError(f"--export {args.export}: exists and is not a folder")
    if args.export or args.simplify is not None or args.replace_nla:
        args.performance = True
    if args.no_simulate and args.command:
        raise VoiceAnimError("--command needs the simulation: drop --no-simulate")
    if args.no_simulate and not args.performance:
        raise VoiceAnimError("--no-simulate with nothing to do: add --performance or --export")


def _run(args) -> int:
    check_performance_args(args)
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
    if args.export:
        _refuse_existing_exports(module, scene, args)
    if not args.no_simulate:
        _call(bpy, scene, source, "bake_simulation", use_scene_range=False, frame_start=start,
              frame_end=end)
        print(scene.voice_anim.nav.last_report)
    if args.performance:
        options = {"every_frame": args.simplify is None, "keep_nla": not args.replace_nla}
        if args.simplify is not None:
            options["tolerance"] = args.simplify
        _call(bpy, scene, source, "bake_performance", use_scene_range=False, frame_start=start,
              frame_end=end, **options)
    if args.export:
        _export(bpy, module, scene, source, args)
    bpy.ops.wm.save_as_mainfile(filepath=str(out), copy=True)
    print(f"saved {out}")
    return 0


def _call(bpy, scene, source: Path, name: str, **kwargs) -> None:
    """Run ``bpy.ops.voiceanim.<name>`` on ``scene``; its error report becomes our error."""
    try:
        with bpy.context.temp_override(scene=scene):
            result = getattr(bpy.ops.voiceanim, name)(**kwargs)
    except RuntimeError as err:   # the operator's own report, e.g. "no characters"
        raise VoiceAnimError(f"{source}: {str(err).removeprefix('Error: ').strip()}") from None
    if result != {'FINISHED'}:
        raise VoiceAnimError(f"{name} of {source} did not finish ({result}); see the messages "
                             f"above")


def _refuse_existing_exports(module: str, scene, args) -> None:
    """Before the (long) bake: an export file that exists is refused without --overwrite."""
    if args.overwrite:
        return
    export = importlib.import_module(module + ".operators.export.performance")
    formats = importlib.import_module(module + ".operators.export.formats")
    scene_io = importlib.import_module(module + ".operators.navigation.scene_io")
    ext = formats.FORMATS[args.format.upper()][0]
    folder = Path(args.export).resolve()
    for path in export.target_paths(scene_io.characters(scene), folder, ext, overwrite=True):
        if path.exists():
            raise VoiceAnimError(f"{path} already exists: pass --overwrite to replace it, or "
                                 f"pick another --export folder")


def _export(bpy, module: str, scene, source: Path, args) -> None:
    export = importlib.import_module(module + ".operators.export.performance")
    scene_io = importlib.import_module(module + ".operators.navigation.scene_io")
    objects = [o for o in scene_io.characters(scene) if o.voice_anim.nav.performance is not None]
    try:
        with bpy.context.temp_override(scene=scene):
            paths = export.export_performance(bpy.context, objects, args.export, args.format,
                                              overwrite=args.overwrite, root_bone=args.root_bone)
    except ValueError as err:   # ExportError: names the character, folder or file
        raise VoiceAnimError(f"{source}: export: {err}") from None
    for path in paths:
        print(f"exported {path}")
