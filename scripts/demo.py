"""``./run demo``: the main job, end to end, headless.

    ./run demo [--script FILE.json] [--out DIR] [--renders N] [--debug]

Errors are one line (file and line for a script problem), exit 2 for a bad script, 1 for a
failed run, 130 for Ctrl-C / SIGTERM (the temporary folder is removed); ``--debug`` shows
tracebacks.

1. Reads and checks the script (``demo/script.json`` unless ``--script``): the scene and what
   is said to it at which frame. A bad script stops here with the file and line at fault.
2. Builds the extension zip and installs it into an isolated Blender profile, the way a user
   installs it.
3. Builds the scene: a ground with a ramp, the characters (with the built-in CMU clips), the
   targets and obstacles.
4. Recognizes the script's recordings offline (typed commands go the same way) and queues every
   command at its frame.
5. Bakes the simulation (the stepping code the live modal operator runs).
6. Writes ``demo.blend``, ``preview.gif`` (Workbench), ``contact_sheet.png``, ``paths.png``
   (top view) and ``summary.json``, and prints per character: path length, the frame it
   arrived, the commands it got, its closest approach to other characters and to obstacles.
7. Bakes each character's performance (Bake Performance) and exports it into ``export/``: one
   ``.glb`` (glTF 2.0) and one ``.fbx`` per character, root motion on the hips.

Everything is written into a temporary folder next to ``--out`` and moved into place at the
end: a failed run leaves the previous ``out/`` as it was.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "out"
DEFAULT_SCRIPT = ROOT / "demo" / "script.json"
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))


def log(msg: str) -> None:
    print(f"[demo] {msg}", flush=True)


# out/ is shared with other tools: ./run test-blender keeps its screenshots in out/blender-window/.
# A demo run replaces its own files and carries these over.
OTHER_TOOLS_OUTPUTS = ("blender-window",)


def _replace_dir(new: Path, old: Path) -> None:
    """Move ``new`` to ``old``'s place; the previous ``old`` goes only once ``new`` is there
    (what other tools keep in it, :data:`OTHER_TOOLS_OUTPUTS`, moves into ``new`` first)."""
    if old.exists():
        for name in OTHER_TOOLS_OUTPUTS:
            if (old / name).exists() and not (new / name).exists():
                (old / name).rename(new / name)
        parked = old.with_name(f".{old.name}.old-{os.getpid()}")
        old.rename(parked)
        new.rename(old)
        shutil.rmtree(parked, ignore_errors=True)
    else:
        new.rename(old)


def _summary_lines(summary: dict) -> list[str]:
    from voice_anim.navigation.report import describe
    lines = [line for r in summary["characters"] for line in describe(r)]
    radius = summary["radius"]
    seps = [r["closest_character"] for r in summary["characters"] if r["closest_character"] is not None]
    obst = [r["closest_obstacle"] for r in summary["characters"] if r["closest_obstacle"] is not None]
    if seps:
        ok = min(seps) >= 2 * radius - 1e-3
        lines.append(f"closest two characters came: {min(seps):.2f} m apart (discs of radius "
                     f"{radius:.2f} m: {'no collision' if ok else 'COLLISION'})")
    if obst:
        ok = min(obst) >= radius - 1e-3
        lines.append(f"closest to an obstacle: {min(obst):.2f} m from its edge "
                     f"({'clear' if ok else 'INSIDE THE DISC'})")
    heard = [c for c in summary["commands"] if "recognized" in c]
    if heard:
        got = sum(c['recognized'] for c in heard)
        lines.append(f"recognized {got} of {len(heard)} recordings"
                     + ("; the others were typed" if got < len(heard) else ""))
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--script", default=str(DEFAULT_SCRIPT),
                        help="scene and command script (JSON; format in voice_anim/script.py "
                             "and the README)")
    parser.add_argument("--out", default=str(OUT), help="output folder (replaced at the end)")
    parser.add_argument("--renders", type=int, default=75,
                        help="preview frames to render (0: no renders)")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of unexpected errors")
    args = parser.parse_args(argv)

    # The add-on's core from the checkout (sys.path above); imported once the arguments parse.
    from voice_anim.errors import one_line, stop_signals

    try:
        with stop_signals():
            return _main(args)
    except KeyboardInterrupt:
        print(f"demo: interrupted; nothing written, {Path(args.out).resolve()} is as it was",
              file=sys.stderr)
        return 130
    except Exception as err:  # the boundary: one line, a traceback only with --debug
        if args.debug:
            traceback.print_exc()
        print(f"demo: error: {one_line(err)}\ndemo: nothing written; "
              f"{Path(args.out).resolve()} is as it was", file=sys.stderr)
        return 1


def _main(args) -> int:
    """Check the script, run it in a temporary folder, move the results into place."""
    from voice_anim.errors import VoiceAnimError
    from voice_anim.motion import library
    from voice_anim.scenario import load_script

    t0 = time.perf_counter()
    try:
        script = load_script(args.script, clips=library.keywords())
    except VoiceAnimError as err:
        print(f"demo: {err}", file=sys.stderr)
        return 2
    log(f"script {script.path}: {len(script.characters)} characters, {len(script.commands)} "
        f"commands over {script.frames} frames")

    out = Path(args.out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    work.chmod(0o755)   # mkdtemp makes it private; out/ is an ordinary folder
    try:
        summary = _run(script, work, args.renders, t0)
        shutil.rmtree(work / "profile", ignore_errors=True)
        shutil.rmtree(work / "frames", ignore_errors=True)
        _replace_dir(work, out)
    except BaseException as err:
        shutil.rmtree(work, ignore_errors=True)
        # the installed add-on's errors are its own classes (bl_ext...errors), not this tree's
        if any(k.__name__ == "VoiceAnimError" for k in type(err).__mro__):
            print(f"demo: {' '.join(str(err).split())}\ndemo: nothing written; {out} is as it "
                  "was", file=sys.stderr)
            return 1
        raise
    log("summary:")
    for line in _summary_lines(summary):
        log("  " + line)
    for name in summary["outputs"] + ["summary.json"]:
        log(f"  wrote {out / name}")
    log(f"done in {time.perf_counter() - t0:.1f} s")
    return 0


def _run(script, work: Path, renders: int, t0: float) -> dict:
    profile = work / "profile"
    os.environ["BLENDER_USER_RESOURCES"] = str(profile)
    # build, bpy, addon_utils and demo_scene load only now: bpy reads BLENDER_USER_RESOURCES
    # when it starts, so the isolated profile must be set first.
    import build

    zips = build.build(ROOT / "dist", ["linux-x64"])
    log(f"built {zips[0].relative_to(ROOT)} ({zips[0].stat().st_size / 1e6:.1f} MB)")

    import bpy

    result = bpy.ops.extensions.package_install_files(filepath=str(zips[0]), repo="user_default",
                                                      enable_on_install=True)
    if result != {'FINISHED'}:
        raise RuntimeError(f"installing {zips[0]} failed: {result}")
    log("installed into an isolated Blender profile")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    import addon_utils
    addon_utils.enable("bl_ext.user_default.voice_anim", default_set=True)

    import demo_scene

    summary = demo_scene.run(bpy, script, work, renders=renders, log=log)
    summary["exports"] = export_performances(bpy, work / "export")
    summary["outputs"] += [f"export/{f}" for e in summary["exports"] for f in e["files"]]
    bpy.ops.wm.save_as_mainfile(filepath=str(work / "demo.blend"), check_existing=False)
    summary["seconds"] = round(time.perf_counter() - t0, 1)
    (work / "summary.json").write_text(json.dumps(summary, indent=1, default=str) + "\n",
                                       encoding="utf-8")
    return summary


def export_performances(bpy, folder: Path) -> list[dict]:
    """Bake every character's performance and export it as .glb and .fbx into ``folder``
    through the installed add-on (the same function as the sidebar's Export and the bake CLI's
    ``--export``); per character the files written."""
    import importlib

    export = importlib.import_module("bl_ext.user_default.voice_anim.operators.export.performance")
    result = bpy.ops.voiceanim.bake_performance()
    if result != {'FINISHED'}:
        raise RuntimeError(f"Bake Performance did not finish: {result}")
    characters = export.characters_to_export(bpy.context, 'SCENE')
    files = {obj.name: [] for obj in characters}
    for fmt in ("GLB", "FBX"):
        for obj, path in zip(characters, export.export_performance(bpy.context, characters, folder, fmt),
                             strict=True):
            files[obj.name].append(path.name)
    log(f"baked and exported {len(characters)} performances: " +
        ", ".join(f"export/{name}" for names in files.values() for name in names))
    return [{"character": name, "files": names} for name, names in files.items()]


if __name__ == "__main__":
    from voice_anim.cli import exit_process

    exit_process(main())  # bpy can hang or crash in its C++ exit handlers; see exit_process
