"""Benchmark: Bake Performance (our own NLA evaluation, numpy) vs ``bpy.ops.nla.bake``.

Run:  ./run python bench/bench_bake.py             (the demo scene, 360 frames, 3 repeats)
      ./run python bench/bench_bake.py --quick     (the first 90 frames, 1 repeat)

The scene is the demo's (``demo/script.json`` built by ``scripts/demo_scene.py`` through the
extension installed from its zip into a temporary profile): three 16-bone characters, root
motion plus stride-matched walk/run/idle/dance clip strips with blends. The commands are the
script's typed texts (no recognizer: the bake is what is measured). After Bake Simulation the
file is saved once; every measured bake starts from that same file, re-opened.

Rows, same frame range, same three characters:

* ``nla.bake``: Blender's Bake Action with visual keying (``visual_keying=True``, object and
  pose, all bones, a new action), the baseline: it sets the scene frame and reads the pose back
  for every frame;
* ``Bake Performance``: ``voiceanim.bake_performance`` keying every frame;
* ``Bake Performance (tol 1e-3)`` / ``(tol 1e-2)``: keeping only the keys within 1e-3 / 1e-2
  (metres, radians) of every frame.

Columns: median wall time, keys written, the baseline's time divided by ours, and the largest
difference between the pose each bake plays back and the pose Blender evaluated from the NLA
before the bake (object matrix_world and pose bone matrices in armature space, sampled every
10th frame). Timing never fails the run.
"""
from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

# The isolated Blender profile must be chosen before bpy is first imported.
os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="voice_anim_bench_"))

ROOT = Path(__file__).resolve().parents[1]
ADDON = "bl_ext.user_default.voice_anim"


def install(bpy) -> None:
    from scripts import build

    zips = build.build(Path(tempfile.mkdtemp(prefix="voice_anim_dist_")), ["linux-x64"])
    result = bpy.ops.extensions.package_install_files(filepath=str(zips[0]), repo="user_default",
                                                      enable_on_install=True)
    assert result == {'FINISHED'}, result


def demo_file(bpy, frames: int | None, folder: Path) -> tuple[Path, int, int]:
    """The demo scene after Bake Simulation, saved; its path and bake range."""
    import importlib

    from scripts import demo_scene
    from voice_anim.motion import library
    from voice_anim.scenario import load_script

    script = load_script(ROOT / "demo" / "script.json", clips=library.keywords())
    bpy.ops.wm.read_factory_settings(use_empty=True)
    import addon_utils
    addon_utils.enable(ADDON, default_set=True)
    demo_scene.build_scene(bpy, script, log=lambda *_: None)
    queue = importlib.import_module(f"{ADDON}.operators.command_queue")
    scene = bpy.context.scene
    for cmd in script.commands:
        if cmd.command is not None:
            queue.push_command(scene, cmd.command, source="text", frame=cmd.frame)
    if frames:
        scene.frame_end = min(scene.frame_end, scene.frame_start + frames - 1)
    assert bpy.ops.voiceanim.bake_simulation() == {'FINISHED'}
    path = folder / "demo_baked_run.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path, scene.frame_start, scene.frame_end


def characters(bpy):
    scene_io = __import__(f"{ADDON}.operators.navigation.scene_io", fromlist=["characters"])
    return scene_io.characters(bpy.context.scene)


def poses(bpy, frames) -> dict:
    """Evaluated object and pose bone matrices (armature space) at ``frames``."""
    scene = bpy.context.scene
    out = {}
    for frame in frames:
        scene.frame_set(frame)
        for obj in characters(bpy):
            out[(obj.name, "", frame)] = np.array(obj.matrix_world)
            if obj.type == 'ARMATURE':
                for pbone in obj.pose.bones:
                    out[(obj.name, pbone.name, frame)] = np.array(pbone.matrix)
    return out


def action_keys(bpy, actions) -> int:
    keys = __import__(f"{ADDON}.operators.keys", fromlist=["action_fcurves"])
    return sum(len(fc.keyframe_points) for a in actions for fc in keys.action_fcurves(a))


def run_ours(bpy, start, end, **options):
    t0 = time.perf_counter()
    assert bpy.ops.voiceanim.bake_performance(use_scene_range=False, frame_start=start,
                                              frame_end=end, **options) == {'FINISHED'}
    seconds = time.perf_counter() - t0
    return seconds, action_keys(bpy, [o.voice_anim.nav.performance for o in characters(bpy)])


def run_nla_bake(bpy, start, end):
    before = set(bpy.data.actions.keys())
    objs = characters(bpy)
    for obj in bpy.context.scene.objects:
        obj.select_set(obj in objs)
    bpy.context.view_layer.objects.active = objs[0]
    t0 = time.perf_counter()
    result = bpy.ops.nla.bake(frame_start=start, frame_end=end, step=1, only_selected=False,
                              visual_keying=True, clear_constraints=False, clear_parents=False,
                              use_current_action=False, bake_types={'POSE', 'OBJECT'})
    seconds = time.perf_counter() - t0
    assert result == {'FINISHED'}, result
    return seconds, action_keys(bpy, [a for a in bpy.data.actions if a.name not in before])


def measure(bpy, path: Path, start: int, end: int, repeats: int) -> list[tuple]:
    sample = range(start, end + 1, 10)
    bpy.ops.wm.open_mainfile(filepath=str(path))
    reference = poses(bpy, sample)
    methods = [("nla.bake (visual keying)", lambda: run_nla_bake(bpy, start, end)),
               ("Bake Performance", lambda: run_ours(bpy, start, end, every_frame=True)),
               ("Bake Performance (tol 1e-3)",
                lambda: run_ours(bpy, start, end, every_frame=False, tolerance=1e-3)),
               ("Bake Performance (tol 1e-2)",
                lambda: run_ours(bpy, start, end, every_frame=False, tolerance=1e-2))]
    rows = []
    for name, bake in methods:
        times, key_count, worst = [], 0, 0.0
        for _ in range(repeats):
            bpy.ops.wm.open_mainfile(filepath=str(path))
            seconds, key_count = bake()
            times.append(seconds)
        played = poses(bpy, sample)
        worst = max(float(np.abs(reference[k] - played[k]).max()) for k in reference)
        rows.append((name, statistics.median(times), key_count, worst))
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="90 frames, one repeat")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    import bpy

    install(bpy)
    with tempfile.TemporaryDirectory(prefix="voice_anim_bench_bake_") as folder:
        path, start, end = demo_file(bpy, 90 if args.quick else None, Path(folder))
        bpy.ops.wm.open_mainfile(filepath=str(path))
        count = len(characters(bpy))
        rows = measure(bpy, path, start, end, 1 if args.quick else args.repeats)
    baseline = rows[0][1]
    print(f"\nBake Performance vs nla.bake: demo scene, {count} characters, frames {start}-{end} "
          f"({end - start + 1} frames), bpy {bpy.app.version_string}, median of "
          f"{1 if args.quick else args.repeats}")
    print(f"{'method':<30} {'time s':>9} {'keys':>9} {'speed-up':>9} {'max diff vs NLA':>16}")
    for name, seconds, key_count, worst in rows:
        print(f"{name:<30} {seconds:>9.3f} {key_count:>9} {baseline / seconds:>8.1f}x "
              f"{worst:>16.2e}")
    return 0


if __name__ == "__main__":
    from voice_anim.cli import exit_process

    exit_process(main())  # bpy can hang or crash in its C++ exit handlers; see exit_process
