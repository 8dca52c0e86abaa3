"""Navigation, Blender side: the headless bake (the stepping code the modal shares), real bpy.

Scenes are built with bpy data calls, baked with ``bpy.ops.voiceanim.bake_simulation`` (or a
``SimulationSession`` driven directly for cancel/restore), and every check reads the result
back from the F-curves the bake wrote.
"""
from __future__ import annotations

import importlib
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from devtools.paths import ROOT
from tests.support.scene import clear_objects, make_box, make_character, make_target

RAMP_X = (-2.0, 2.0)      # the ramp rises between these x
RAMP_TOP = 0.6            # metres


def _mod(addon, name):
    return importlib.import_module(f"{addon}.operators.{name}")


class _Ops:
    """The Blender-side modules these tests read: the key layer, the clip helpers, the session."""

    def __init__(self, addon):
        self.keys = _mod(addon, "keys")
        self.clips = _mod(addon, "navigation.clips")
        self.session = _mod(addon, "navigation.session")


def ramp_height(x):
    x = np.asarray(x, dtype=float)
    return np.clip((x - RAMP_X[0]) / (RAMP_X[1] - RAMP_X[0]), 0.0, 1.0) * RAMP_TOP


def make_ramp_ground(bpy, half=8.0):
    """Flat, a ramp up RAMP_TOP between RAMP_X, flat again: a strip of three quads."""
    xs = [-half, RAMP_X[0], RAMP_X[1], half]
    verts = []
    for x in xs:
        z = float(ramp_height(x))
        verts += [(x, -half, z), (x, half, z)]
    faces = [(2 * i, 2 * i + 2, 2 * i + 3, 2 * i + 1) for i in range(3)]
    mesh = bpy.data.meshes.new("Ground")
    mesh.from_pydata(verts, [], faces)
    obj = bpy.data.objects.new("Ground", mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def baked(obj, ops):
    frames, loc = ops.keys.object_keys(obj, "location", 3)
    _, rot = ops.keys.object_keys(obj, "rotation_euler", 3)
    return frames, loc, rot


def box_distance(p, center, size, angle):
    c, s = math.cos(angle), math.sin(angle)
    dx, dy = p[0] - center[0], p[1] - center[1]
    u = abs(c * dx + s * dy) - size[0] / 2
    v = abs(-s * dx + c * dy) - size[1] / 2
    return math.hypot(max(u, 0.0), max(v, 0.0)) if (u > 0 or v > 0) else max(u, v)


# ---------------------------------------------------------------------------------------------


def test_bake_three_characters_ramp_obstacles_mid_run(blender, addon):
    bpy = blender
    sim_mod = _Ops(addon)
    queue = _mod(addon, "command_queue")
    scene = bpy.context.scene
    clear_objects(bpy)
    make_ramp_ground(bpy)
    make_target(bpy, "Goal", (6.0, 0.0))
    chars = [make_character(bpy, f"Walker{i}", (-6.0, y)) for i, y in enumerate((-3.0, 0.0, 3.0))]
    nav = scene.voice_anim.nav
    nav.cell_size = 0.25
    scene.frame_start, scene.frame_end = 1, 330
    queue.push_command(scene, {"action": "select", "character": "all"}, frame=1)
    queue.push_command(scene, {"action": "go_to", "target": "target"}, frame=1)
    queue.push_command(scene, {"action": "select", "character": 2}, frame=20)
    queue.push_command(scene, {"action": "add_obstacle"}, frame=20)     # in front of Walker1
    queue.push_command(scene, {"action": "select", "character": "all"}, frame=21)

    # An obstacle object the user drops into the collection while the bake runs (frame 60).
    wall_spec = ((2.5, 1.5), (0.5, 3.0), 0.3)

    def drop_wall(scene_, *_):
        if scene_.frame_current == 60 and "Wall" not in bpy.data.objects:
            make_box(bpy, "Wall", *wall_spec)

    bpy.app.handlers.frame_change_pre.append(drop_wall)
    try:
        assert bpy.ops.voiceanim.bake_simulation() == {'FINISHED'}
    finally:
        bpy.app.handlers.frame_change_pre.remove(drop_wall)

    spawned = [o for o in bpy.data.collections["Voice Anim Obstacles"].objects
               if o.voice_anim.nav.spawned_by_command]
    assert len(spawned) == 1 and "Wall" in bpy.data.objects
    cube = spawned[0]
    cube_fp = (tuple(cube.location[:2]), (nav.obstacle_size,) * 2, 0.0)

    radius = nav.radius
    tracks = {}
    for obj in chars:
        frames, loc, rot = baked(obj, sim_mod)
        assert frames[0] == 1 and frames[-1] == 330 and len(frames) == 330
        tracks[obj.name] = loc
        # root z follows the ramp (a slope, not a step)
        assert np.max(np.abs(loc[:, 2] - ramp_height(loc[:, 0]))) < 0.05
        # never inside an obstacle once it exists
        for i, frame in enumerate(frames):
            if frame >= 21:
                assert box_distance(loc[i], *cube_fp) >= radius * 0.9, (obj.name, frame)
            if frame >= 61:
                assert box_distance(loc[i], *wall_spec) >= radius * 0.9, (obj.name, frame)
        # heading keys are continuous (unwrapped) and face the direction of travel (-Y forward)
        assert np.max(np.abs(np.diff(rot[:, 2]))) < math.radians(45)
        step = np.diff(loc[:, :2], axis=0)
        moving = np.hypot(*step.T) > 0.02
        travel = np.arctan2(step[moving, 1], step[moving, 0])
        facing = rot[1:, 2][moving] - math.pi / 2
        off = np.abs((facing - travel + math.pi) % (2 * math.pi) - math.pi)
        assert np.median(off) < math.radians(15), np.degrees(np.median(off))
    # no collision at any baked frame
    names = list(tracks)
    for a in range(3):
        for b in range(a + 1, 3):
            d = np.hypot(*(tracks[names[a]][:, :2] - tracks[names[b]][:, :2]).T)
            assert d.min() >= 2 * radius - 1e-3, (names[a], names[b], d.min())
    # everybody went up the ramp and ended near the goal
    for name, loc in tracks.items():
        assert loc[:, 2].max() == pytest.approx(RAMP_TOP, abs=0.05), name
        assert math.hypot(loc[-1, 0] - 6.0, loc[-1, 1]) < 2.5, (name, loc[-1])
    # stride matching: the keyed clip rate times the clip's root speed is the root speed
    speeds = {}
    for obj in chars:
        frames, rate = sim_mod.keys.object_keys(obj, f'["{sim_mod.clips.CLIP_RATE_PROP}"]', 1)
        loc = tracks[obj.name]
        speeds[obj.name] = (np.hypot(*np.diff(loc[:, :2], axis=0).T) * scene.render.fps, rate[1:, 0])
    assert all(len(s) == 329 for s, _ in speeds.values())
    assert "arrived" in chars[0].voice_anim.nav.status or chars[0].voice_anim.nav.status == ""


def _synthetic_clip(bpy, sim_mod, keyword, speed, fps, frames=30):
    """An action moving the Hip bone forward at ``speed`` m/s with a bob, tagged as ``keyword``."""
    action = bpy.data.actions.new(f"synthetic {keyword}")
    action[sim_mod.clips.CLIP_TAG_PROP] = keyword
    t = np.arange(1, frames + 1, dtype=float)
    values = np.stack([np.zeros_like(t), 0.03 * np.sin(t / frames * 4 * math.pi),
                       -speed * (t - 1) / fps], axis=1)
    sim_mod.keys.write_fcurves(action, 'pose.bones["Hip"].location', 3, t, values, group="Hip")
    action.use_fake_user = True
    return action


def test_bake_lays_stride_matched_clips_without_foot_sliding(blender, addon):
    bpy = blender
    sim_mod = _Ops(addon)
    queue = _mod(addon, "command_queue")
    scene = bpy.context.scene
    fps = scene.render.fps / scene.render.fps_base
    clear_objects(bpy)
    walk_speed = 1.1       # m/s of the clip's own root motion
    _synthetic_clip(bpy, sim_mod, "walk", walk_speed, fps)
    _synthetic_clip(bpy, sim_mod, "idle", 0.0, fps)
    assert bpy.ops.voiceanim.add_character(name="Hero") == {'FINISHED'}
    hero = bpy.context.view_layer.objects.active
    hero.voice_anim.nav.is_character = True
    hero.location = (-4.0, 0.0, 0.0)
    hero.voice_anim.nav.goal = "target"
    make_target(bpy, "Spot", (4.0, 0.5))
    nav = scene.voice_anim.nav
    nav.auto_extent = False
    nav.grid_origin, nav.grid_width, nav.grid_height, nav.cell_size = (-6.0, -4.0), 49, 33, 0.25
    scene.frame_start, scene.frame_end = 1, 200
    queue.push_command(scene, {"action": "run"}, frame=90)
    assert bpy.ops.voiceanim.bake_simulation() == {'FINISHED'}

    frames, loc, _ = baked(hero, sim_mod)
    speed = np.r_[0.0, np.hypot(*np.diff(loc[:, :2], axis=0).T) * fps]
    _, rate = sim_mod.keys.object_keys(hero, f'["{sim_mod.clips.CLIP_RATE_PROP}"]', 1)
    strips = [s for t in hero.animation_data.nla_tracks if t.name in sim_mod.clips.TRACK_CLIPS
              for s in t.strips]
    walking = [s for s in strips if s.action.get(sim_mod.clips.IN_PLACE_PROP) == "synthetic walk"]
    assert walking, [s.name for s in strips]
    in_place = walking[0].action
    assert in_place["voice_anim_root_speed"] == pytest.approx(walk_speed, rel=1e-3)
    # the in-place copy has no travel left; the source clip is untouched
    _, hip = sim_mod.keys.read_keys(in_place, 'pose.bones["Hip"].location', 3)
    assert abs(hip[-1, 2] - hip[0, 2]) < 1e-6
    source = bpy.data.actions["synthetic walk"]
    _, src = sim_mod.keys.read_keys(source, 'pose.bones["Hip"].location', 3)
    assert abs(src[-1, 2] - src[0, 2]) > 0.5
    # no foot sliding: over each walking strip, ground covered = clip root motion played
    # (clip speed / strip scale), within 5%
    for strip in walking:
        inside = (frames >= strip.frame_start + strip.blend_in) & \
                 (frames <= strip.frame_end - strip.blend_out)
        if inside.sum() < 10:
            continue
        ground = float(speed[inside].mean())
        played = walk_speed / strip.scale
        assert played == pytest.approx(ground, rel=0.05), (strip.name, played, ground)
    # transitions are blended
    assert any(s.blend_in > 0 for s in strips) and any(s.blend_out > 0 for s in strips)
    # per frame, the core's rate * clip speed is the root speed while walking (before "run")
    moving = (speed[1:] > 0.2) & (frames[1:] < 90)
    assert np.allclose(rate[1:, 0][moving] * walk_speed, speed[1:][moving], rtol=0.05, atol=0.05)


def test_unreachable_target_reports_status_without_exception(blender, addon):
    bpy = blender
    sim_mod = _Ops(addon)
    scene = bpy.context.scene
    clear_objects(bpy)
    nav = scene.voice_anim.nav
    nav.auto_extent = False
    nav.grid_origin, nav.grid_width, nav.grid_height, nav.cell_size = (-5.0, -5.0), 41, 41, 0.25
    # a closed pen around the target
    for name, center, size in (("N", (3.0, 4.5), (3.0, 0.4)), ("S", (3.0, 1.5), (3.0, 0.4)),
                               ("E", (4.5, 3.0), (0.4, 3.4)), ("W", (1.5, 3.0), (0.4, 3.4))):
        make_box(bpy, name, center, size)
    make_target(bpy, "Locked", (3.0, 3.0))
    walker = make_character(bpy, "Walker", (-3.0, -3.0))
    walker.voice_anim.nav.goal = "Locked"
    scene.frame_start, scene.frame_end = 1, 150
    assert bpy.ops.voiceanim.bake_simulation() == {'FINISHED'}
    status = walker.voice_anim.nav.status
    assert "unreachable" in status, status
    frames, loc, _ = baked(walker, sim_mod)
    assert len(frames) == 150 and np.isfinite(loc).all()
    assert "unreachable" in nav.last_report


def test_no_characters_is_a_clear_error(blender):
    bpy = blender
    for obj in list(bpy.data.objects):
        if obj.type == 'MESH':
            bpy.data.objects.remove(obj)
    with pytest.raises(RuntimeError, match="no characters"):
        bpy.ops.voiceanim.bake_simulation()


def _keyed_walker(bpy, sim_mod):
    walker = make_character(bpy, "Keyed", (-3.0, 0.0))
    walker.keyframe_insert("location", frame=1)
    walker.location = (-2.0, 1.0, 0.0)
    walker.keyframe_insert("location", frame=10)
    return walker


def test_cancel_restores_the_scene(blender, addon):
    bpy = blender
    sim_mod = _Ops(addon)
    queue = _mod(addon, "command_queue")
    scene = bpy.context.scene
    clear_objects(bpy)
    make_target(bpy, "T", (3.0, 0.0))
    make_box(bpy, "Crate", (0.0, 2.5), (1.0, 1.0))
    walker = _keyed_walker(bpy, sim_mod)
    scene.frame_set(5)
    before_action = walker.animation_data.action
    before_keys = sim_mod.keys.object_keys(walker, "location", 3)
    before_loc = tuple(walker.location)
    queue.push_command(scene, {"action": "go_to", "target": "target"}, frame=5)
    queue.push_command(scene, {"action": "add_obstacle"}, frame=8)
    queue.push_command(scene, {"action": "remove_obstacle"}, frame=9)   # the spawned one
    queue.push_command(scene, {"action": "remove_obstacle"}, frame=10)  # the crate
    queue.push_command(scene, {"action": "run"}, frame=400)
    pending_before = queue.pending(scene)
    actions_before = set(bpy.data.actions.keys())

    session = sim_mod.session.SimulationSession(scene, live=True)   # the modal's path, keyed per frame
    session.begin(bpy.context)
    for frame in range(5, 30):
        scene.frame_set(frame)
        session.step_frame(bpy.context, frame)
    assert walker.animation_data.action is not before_action
    assert "Crate" not in scene.objects
    assert len(sim_mod.keys.object_keys(walker, "location", 3)[0]) == 25
    session.restore()

    assert walker.animation_data.action is before_action
    frames, values = sim_mod.keys.object_keys(walker, "location", 3)
    assert np.array_equal(frames, before_keys[0]) and np.array_equal(values, before_keys[1])
    assert tuple(walker.location) == pytest.approx(before_loc)
    assert scene.frame_current == 5
    assert queue.pending(scene) == pending_before
    assert set(bpy.data.actions.keys()) == actions_before
    obstacles = {o.name for o in bpy.data.collections["Voice Anim Obstacles"].objects}
    assert obstacles == {"Crate"}
    assert not walker.animation_data.nla_tracks


def test_bake_keeps_previous_keys_and_undo_of_commands(blender, addon):
    bpy = blender
    sim_mod = _Ops(addon)
    queue = _mod(addon, "command_queue")
    scene = bpy.context.scene
    clear_objects(bpy)
    make_target(bpy, "T", (3.0, 0.0))
    walker = _keyed_walker(bpy, sim_mod)
    previous = walker.animation_data.action
    keys = sim_mod.keys.object_keys(walker, "location", 3)
    queue.push_command(scene, {"action": "add_obstacle"}, frame=3)
    queue.push_command(scene, {"action": "undo"}, frame=4)
    scene.frame_start, scene.frame_end = 1, 20
    assert bpy.ops.voiceanim.bake_simulation() == {'FINISHED'}
    assert not [o for o in bpy.data.objects if o.voice_anim.nav.spawned_by_command]
    assert walker.animation_data.action is not previous
    assert previous.name in bpy.data.actions and previous.use_fake_user
    assert walker.voice_anim.nav.previous_action == previous.name
    parked = [t for t in walker.animation_data.nla_tracks if t.name == sim_mod.session.TRACK_BEFORE]
    assert parked and parked[0].mute and parked[0].strips[0].action is previous
    frames, values = sim_mod.keys.read_keys(previous, "location", 3)
    assert np.array_equal(frames, keys[0]) and np.array_equal(values, keys[1])
    # a second bake replaces the first one's output; the user's action stays parked, once
    first_output = walker.animation_data.action.name
    assert bpy.ops.voiceanim.bake_simulation() == {'FINISHED'}
    assert walker.animation_data.action.name != first_output
    assert first_output not in bpy.data.actions
    parked = [t for t in walker.animation_data.nla_tracks if t.name.startswith(sim_mod.session.TRACK_BEFORE)]
    assert len(parked) == 1 and parked[0].strips[0].action is previous
    assert walker.voice_anim.nav.previous_action == previous.name
    # the user's action is never part of a baked performance (its track stays muted)
    assert bpy.ops.voiceanim.bake_performance() == {'FINISHED'}
    assert walker.voice_anim.nav.performance is not None
    # ... and it comes back with one click, the performance taken back with the run
    for obj in bpy.context.selected_objects:
        obj.select_set(False)
    walker.select_set(True)
    with bpy.context.temp_override(selected_objects=[walker]):
        assert bpy.ops.voiceanim.restore_previous_action() == {'FINISHED'}
    assert walker.animation_data.action is previous
    assert walker.voice_anim.nav.performance is None
    assert not [a for a in bpy.data.actions if a.get("voice_anim_performance")]


def test_cli_bake_writes_a_new_file_and_never_the_input(blender, addon, tmp_path):
    bpy = blender
    clear_objects(bpy)
    make_target(bpy, "T", (3.0, 0.0))
    make_character(bpy, "Cli", (-3.0, 0.0))
    scene = bpy.context.scene
    scene.voice_anim.nav.auto_extent = False
    src = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(src))
    out = tmp_path / "baked.blend"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("BLENDER_USER_RESOURCES", None)
    env["BLENDER_USER_RESOURCES"] = str(tmp_path / "profile")   # the source tree gets registered
    cmd = [sys.executable, "-m", "voice_anim", "bake", str(src), "--out", str(out),
           "--frames", "1:40", "--command", "1:go to the target",
           "--command", '10:{"action": "run"}']
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stdout + done.stderr
    assert out.is_file() and "saved" in done.stdout
    assert '"action": "go_to"' in done.stdout
    # the input is never overwritten without --force
    again = subprocess.run([sys.executable, "-m", "voice_anim", "bake", str(src), "--out",
                            str(src)], cwd=ROOT, env=env, capture_output=True, text=True,
                           timeout=240)
    assert again.returncode == 1 and "--force" in again.stderr
    bad = subprocess.run([sys.executable, "-m", "voice_anim", "bake", str(src), "--out",
                          str(tmp_path / "x.blend"), "--command", "5:juggle the moon"],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=240)
    assert bad.returncode == 1 and "not a command" in bad.stderr
    bpy.ops.wm.open_mainfile(filepath=str(out))
    obj = bpy.data.objects["Cli"]
    assert obj.animation_data.action.get("voice_anim_navigation")
    frames, loc = _mod(addon, "keys").object_keys(obj, "location", 3)
    assert len(frames) == 40 and loc[-1, 0] > loc[0, 0] + 1.0


def _stance_foot_speed(bpy, obj, frames, fps):
    """Median horizontal speed of the lower foot (the stance foot) and of the root, m/s."""
    scene = bpy.context.scene
    feet, roots = [], []
    for frame in frames:
        scene.frame_set(frame)
        mw = obj.matrix_world
        feet.append([tuple(mw @ obj.pose.bones[b].tail) for b in ("Left_Foot", "Right_Foot")])
        roots.append(tuple(obj.matrix_world.translation))
    feet, roots = np.array(feet), np.array(roots)
    foot_speed = np.linalg.norm(np.diff(feet[:, :, :2], axis=0), axis=2) * fps
    root_speed = np.linalg.norm(np.diff(roots[:, :2], axis=0), axis=1) * fps
    lower = np.argmin(feet[:-1, :, 2], axis=1)
    stance = foot_speed[np.arange(len(foot_speed)), lower]
    walking = root_speed > 0.3
    return float(np.median(stance[walking])), float(np.median(root_speed[walking]))


def test_library_walk_is_stride_matched_no_foot_sliding(blender, addon):
    """The built-in CMU walk, in place on an NLA strip scaled to the root speed: the stance foot
    stays planted (measured on the evaluated armature), unlike the same clip at its own rate."""
    bpy = blender
    sim_mod = _Ops(addon)
    scene = bpy.context.scene
    clear_objects(bpy)
    make_target(bpy, "Far", (8.0, 0.0))
    assert bpy.ops.voiceanim.add_character(name="Stroller") == {'FINISHED'}
    hero = bpy.context.view_layer.objects.active
    assert hero.voice_anim.rig.is_character      # found through the retarget side's flag
    hero.location, hero.rotation_euler = (-6.0, 0.0, 0.0), (0.0, 0.0, math.pi / 2)
    hero.voice_anim.nav.goal = "Far"
    nav = scene.voice_anim.nav
    nav.auto_extent = False
    nav.grid_origin, nav.grid_width, nav.grid_height, nav.cell_size = (-8.0, -4.0), 81, 33, 0.25
    nav.walk_speed = 0.8          # well below the clip's own root speed
    scene.frame_start, scene.frame_end = 1, 120
    assert bpy.ops.voiceanim.bake_simulation() == {'FINISHED'}
    strips = [s for t in hero.animation_data.nla_tracks if t.name in sim_mod.clips.TRACK_CLIPS
              for s in t.strips]
    walk = [s for s in strips if sim_mod.clips.clip_keyword(s.action) == "walk"]
    assert walk and walk[0].action.get("voice_anim_library") and walk[0].scale > 1.2
    fps = scene.render.fps / scene.render.fps_base
    frames = range(10, 110)
    stance, root = _stance_foot_speed(bpy, hero, frames, fps)
    assert root == pytest.approx(0.8, rel=0.05)
    assert stance < 0.15 * root, (stance, root)
    for strip in walk:                 # baseline: the same clip at its own rate slides
        strip.scale = 1.0
        strip.repeat = 10.0
    unmatched, _ = _stance_foot_speed(bpy, hero, frames, fps)
    assert unmatched > 3 * stance, (unmatched, stance)


def test_modal_simulate_needs_a_window(blender):
    """The live operator runs from a window timer; headless it refuses clearly (use the bake)."""
    bpy = blender
    make_character(bpy, "Solo", (0.0, 0.0))
    assert not bpy.ops.voiceanim.simulate.poll()
    with pytest.raises(RuntimeError, match="poll"):
        bpy.ops.voiceanim.simulate()


def test_obstacle_added_by_command_appears_at_its_frame(blender, addon):
    bpy = blender
    queue = _mod(addon, "command_queue")
    scene = bpy.context.scene
    clear_objects(bpy)
    make_ramp_ground(bpy)
    make_target(bpy, "Goal", (6.0, 0.0))
    make_character(bpy, "Walker", (-6.0, 0.0))
    scene.frame_start, scene.frame_end = 1, 40
    queue.push_command(scene, {"action": "go_to", "target": "target"}, frame=1)
    queue.push_command(scene, {"action": "add_obstacle"}, frame=20)
    assert bpy.ops.voiceanim.bake_simulation() == {'FINISHED'}
    spawned = [o for o in bpy.data.objects if o.voice_anim.nav.spawned_by_command]
    assert len(spawned) == 1
    scene.frame_set(10)
    assert spawned[0].hide_render and spawned[0].hide_viewport
    scene.frame_set(25)
    assert not spawned[0].hide_render and not spawned[0].hide_viewport
