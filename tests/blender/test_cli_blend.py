"""The headless batch CLI with the real bpy module: ``retarget --format blend``, the path that
hands the results to the add-on's exporter (the bpy-free formats are in tests/core/), and
``bake --performance / --export`` (Bake Performance, then the add-on's export_performance)."""
import importlib
import os
import subprocess
import sys

from devtools.paths import MOCAP, ROOT


def test_blend_format_through_the_addon_exporter(tmp_path):
    """--format blend from the repository (pip bpy): the CLI loads the add-on package by path
    and hands the results to operators/batch.py."""
    r = subprocess.run([sys.executable, "-m", "voice_anim", "retarget", "--quiet", "--format", "blend",
                        "--out", str(tmp_path), str(MOCAP / "cmu" / "09_01.bvh")],
                       cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    out = tmp_path / "09_01.blend"
    assert out.exists() and out.stat().st_size > 10_000
    assert out.read_bytes()[:7] == b"BLENDER" or out.read_bytes()[:4] == b"\x28\xb5\x2f\xfd"  # zstd-compressed


# --- bake --performance / --export --------------------------------------------------------------


def _bake_cli(args, env, timeout=300):
    return subprocess.run([sys.executable, "-m", "voice_anim", "bake", *map(str, args)], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=timeout)


def _walk_scene_file(bpy, tmp_path):
    """A rig character and an empty heading for a target, saved as a .blend (nothing baked)."""
    from tests.support.scene import clear_objects, make_character, make_target

    clear_objects(bpy)
    make_target(bpy, "Target", (3.0, 0.0))
    bpy.context.scene.cursor.location = (-3.0, 0.0, 0.0)
    assert bpy.ops.voiceanim.add_character(name="Hero") == {'FINISHED'}
    bpy.context.view_layer.objects.active.voice_anim.nav.goal = "Target"
    make_character(bpy, "Marker", (-3.0, -2.0)).voice_anim.nav.goal = "Target"
    nav = bpy.context.scene.voice_anim.nav
    nav.auto_extent = False
    nav.grid_origin, nav.grid_width, nav.grid_height, nav.cell_size = (-5.0, -4.0), 41, 33, 0.25
    src = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(src))
    env = dict(os.environ, PYTHONPATH=str(ROOT), BLENDER_USER_RESOURCES=str(tmp_path / "profile"))
    return src, env


def test_bake_performance_and_export_from_the_cli(blender, addon, tmp_path):
    """--export implies --performance: one file per character, the performances in the saved
    .blend; a second export into the same folder is refused without --overwrite and writes
    nothing (not even the .blend)."""
    bpy = blender
    src, env = _walk_scene_file(bpy, tmp_path)
    out, folder = tmp_path / "baked.blend", tmp_path / "export"
    done = _bake_cli([src, "--out", out, "--frames", "1:30", "--export", folder, "--format", "bvh",
                      "--simplify", "0.001"], env)
    assert done.returncode == 0, done.stdout + done.stderr
    files = sorted(p.name for p in folder.iterdir())
    assert files == ["Hero.bvh", "Marker.bvh"], files
    assert "baked the performance of 2 character(s), frames 1-30" in done.stdout
    stamps = {p: p.stat().st_mtime_ns for p in folder.iterdir()}

    again = _bake_cli([src, "--out", tmp_path / "again.blend", "--frames", "1:30", "--export",
                       folder, "--format", "bvh"], env)
    assert again.returncode == 1 and "already exists" in again.stderr and "--overwrite" in again.stderr
    assert {p: p.stat().st_mtime_ns for p in folder.iterdir()} == stamps
    assert not (tmp_path / "again.blend").exists()
    forced = _bake_cli([src, "--out", tmp_path / "again.blend", "--frames", "1:30", "--export",
                        folder, "--format", "bvh", "--overwrite"], env)
    assert forced.returncode == 0, forced.stderr

    bpy.ops.wm.open_mainfile(filepath=str(out))
    keys = importlib.import_module(f"{addon}.operators.keys")
    for name in ("Hero", "Marker"):
        obj = bpy.data.objects[name]
        action = obj.voice_anim.nav.performance
        assert action is not None and obj.animation_data.action == action
        assert tuple(action.frame_range) == (1.0, 30.0)
        keyed = max(len(fc.keyframe_points) for fc in keys.action_fcurves(action))
        assert 2 <= keyed <= 30        # --simplify: only the keys that matter
    assert all(t.mute for t in bpy.data.objects["Hero"].animation_data.nla_tracks)


def test_cli_export_bad_input_is_a_clear_error(blender, addon, tmp_path):
    bpy = blender
    src, env = _walk_scene_file(bpy, tmp_path)
    cases = [
        (["--format", "fbx"], "give the folder to export into"),
        (["--export", tmp_path / "e"], "--format fbx, glb or bvh"),
        (["--export", src, "--format", "glb"], "is not a folder"),
        (["--no-simulate", "--export", tmp_path / "none", "--format", "glb"],
         "no character has a run to bake"),            # nothing baked in the file
        (["--simplify", "0", "--performance"], "must be above 0"),
        (["--overwrite"], "only applies with --export"),
    ]
    for extra, message in cases:
        done = _bake_cli([src, "--out", tmp_path / "x.blend", *extra], env)
        assert done.returncode == 1 and message in done.stderr, (extra, done.stderr[-600:])
        assert "Traceback" not in done.stderr
    assert not (tmp_path / "x.blend").exists() and not (tmp_path / "none").exists()
    # a folder that cannot be made (inside a file: even root cannot), and a read-only one
    # (only when not root, who writes anyway): a clear error, nothing saved
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    unwritable = [src / "export"] + ([locked] if os.geteuid() != 0 else [])
    for folder in unwritable:
        done = _bake_cli([src, "--out", tmp_path / "x.blend", "--frames", "1:10", "--export",
                          folder, "--format", "bvh"], env)
        assert done.returncode == 1 and f"cannot write into {folder}" in done.stderr, \
            done.stderr[-600:]
        assert not (tmp_path / "x.blend").exists()
    locked.chmod(0o700)
